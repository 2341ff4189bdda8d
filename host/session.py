"""The host side of the frame protocol: configure, stream frames, collect their records.

:class:`Session` speaks :mod:`lanner.golden.protocol` over any
:class:`~lanner.host.transport.Transport`, numbers its packets, keeps a few frames in flight and
checks every record (magic, length, CRC, sequence number). An error record about one of its
packets, a corrupt record or a silent device is a :class:`ProtocolError` with one line to show.
"""

import itertools
import struct

from ..golden.protocol import (ERROR_PAYLOAD, RECORD_HEADER, Error, RecordType, config_packet, crc16,
                               decode_record, frame_packet, reset_packet)
from ..golden.system import Config

__all__ = ["Session", "ProtocolError"]


class ProtocolError(Exception):
    """The device rejected a packet, or its records cannot be trusted.

    Members
    -------
    rejected : Error or None
        Why the device rejected the packet, when it did.
    """

    def __init__(self, message, rejected=None):
        super().__init__(message)
        self.rejected = rejected


def _error(code):
    """The :class:`Error` of an error record's code, or None for a code this host does not know."""
    try:
        return Error(code)
    except ValueError:
        return None


def _explain(code, detail):
    """An error record in words."""
    error = _error(code)
    if error is None:
        return f"unknown error {code} (detail {detail})"
    name = error.name.lower()
    if error == Error.OVERSIZE:
        return (f"{name}: a {detail >> 16}x{detail & 0xFFFF} frame is empty or larger than this "
                f"device's build takes")
    return f"{name} (detail {detail})"


class Session:
    """Frames to records through a transport.

    Parameters
    ----------
    transport : Transport
    timeout : float
        Seconds to wait for a record before giving up.
    in_flight : int
        Frames sent before the first of them must be answered (keeps the device busy).
    """

    def __init__(self, transport, timeout=10.0, in_flight=2):
        if in_flight < 1:
            raise ValueError(f"in_flight must be a positive integer, not {in_flight}")
        self.transport, self.timeout, self.in_flight = transport, timeout, in_flight
        self.seq = 0
        self.received = bytearray()
        self.skipped_errors = []        # device errors not about our packets (e.g. resync)

    def _send(self, make):
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        self.transport.write(make(seq))
        return seq

    def _next_record(self):
        """(RecordType, seq, payload) of the next record, reading as needed."""
        while True:
            if len(self.received) >= RECORD_HEADER.size:
                kind, seq, length = RECORD_HEADER.unpack_from(self.received)
                total = RECORD_HEADER.size + length + 2
                if len(self.received) >= total:
                    body = bytes(self.received[:total - 2])
                    (crc,) = struct.unpack_from("<H", self.received, total - 2)
                    del self.received[:total]
                    try:
                        kind = RecordType(kind)
                    except ValueError:
                        raise ProtocolError(f"device sent an unknown record {kind!r}") from None
                    if crc16(body) != crc:
                        raise ProtocolError(f"record for packet {seq} failed its CRC")
                    return kind, seq, body[RECORD_HEADER.size:]
            data = self.transport.read(self.timeout)
            if not data:
                raise ProtocolError(f"no record from the device within {self.timeout:g} s")
            self.received += data

    def _await(self, seq, expected, what=None):
        """The payload of the record answering packet ``seq`` (``what`` names the packet in
        errors; by default by its number)."""
        what = what or f"packet {seq}"
        while True:
            kind, got, payload = self._next_record()
            if kind == RecordType.ERROR:
                code, detail = ERROR_PAYLOAD.unpack(payload)
                if got == seq:
                    raise ProtocolError(f"device rejected {what}: {_explain(code, detail)}",
                                        _error(code))
                self.skipped_errors.append((Error(code), got, detail))
                continue
            if got != seq or kind != expected:
                raise ProtocolError(f"expected a {expected.name.lower()} for {what}, "
                                    f"got a {kind.name.lower()} for packet {got}")
            return payload

    def configure(self, config=Config()):
        """Send a configuration (restarts the device's system) and wait for its ACK."""
        self._await(self._send(lambda seq: config_packet(config, seq)), RecordType.ACK)

    def reset(self):
        self._await(self._send(reset_packet), RecordType.ACK)

    def run(self, frames, horizons=None):
        """Yield the :class:`~lanner.golden.system.Record` of each frame, in order; errors name
        the frame by its number in ``frames``, from 0."""
        horizons = iter(horizons) if horizons is not None else None
        frames, waiting = iter(frames), []

        def result(seq, n):
            return decode_record(self._await(seq, RecordType.RESULT, f"frame {n}"))

        for n in itertools.count():
            try:
                frame = next(frames)
            except StopIteration:
                break
            except Exception:
                # The source failed (e.g. a corrupt video): the frames sent are still answered.
                for sent in waiting:
                    yield result(*sent)
                raise
            horizon = next(horizons) if horizons is not None else None
            waiting.append((self._send(lambda seq: frame_packet(frame, seq, horizon)), n))
            if len(waiting) >= self.in_flight:
                yield result(*waiting.pop(0))
        for sent in waiting:
            yield result(*sent)
