"""The host side of the frame protocol: ask the device what it is, configure it, stream frames,
collect their records.

:class:`Session` speaks :mod:`lanner.golden.protocol` over any
:class:`~lanner.host.transport.Transport`: it reads the device's INFO (its protocol version and
:class:`~lanner.golden.build.Build`) before it configures, numbers its packets, keeps a few frames
in flight and checks every record (magic, length, CRC, sequence number). An error record about one
of its packets, a corrupt record or a silent device is a :class:`ProtocolError` with one line to
show; a device of another protocol version a :class:`VersionError`; a configuration the device's
build cannot run a :class:`ConfigError`, raised before it is sent.
"""

import itertools

from ..golden.build import check_config
from ..golden.protocol import (ERROR_PAYLOAD, VERSION, Error, RecordError, RecordType,
                               config_packet, decode_info, decode_record, frame_packet,
                               info_packet, reset_packet, split_records)

__all__ = ["Session", "ProtocolError", "VersionError", "ConfigError"]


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


class VersionError(ProtocolError):
    """The device speaks another version of the protocol."""


class ConfigError(ValueError):
    """A configuration the device's build cannot run: the field, its value and the limit."""


class _Silence(ProtocolError):
    pass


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


def _other_version(version):
    return VersionError(f"the device speaks lanner protocol version {version}, this host "
                        f"version {VERSION}: flash a bitstream of this version (or install the "
                        f"lanner of the device's)")


class Session:
    """Frames to records through a transport.

    Parameters
    ----------
    transport : Transport
    timeout : float
        Seconds to wait for a record before giving up.
    in_flight : int
        Frames sent before the first of them must be answered (keeps the device busy).

    Members
    -------
    build : Build or None
        The device's build, once :meth:`info` has read it.
    skipped_errors : list
        Device errors not about this session's packets (e.g. resync): (Error, seq, detail).
    """

    def __init__(self, transport, timeout=10.0, in_flight=2):
        if in_flight < 1:
            raise ValueError(f"in_flight must be a positive integer, not {in_flight}")
        self.transport, self.timeout, self.in_flight = transport, timeout, in_flight
        self.seq = 0
        self.build = None
        self.received = b""
        self.records = []
        self.skipped_errors = []

    def _send(self, make):
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        self.transport.write(make(seq))
        return seq

    def _next_record(self):
        """(RecordType, seq, payload) of the next record, reading as needed."""
        while not self.records:
            try:
                self.records, self.received = split_records(self.received)
            except RecordError as error:
                raise ProtocolError(str(error)) from None
            if self.records:
                break
            data = self.transport.read(self.timeout)
            if not data:
                raise _Silence(f"no record from the device within {self.timeout:g} s")
            self.received += data
        return self.records.pop(0)

    def _await(self, seq, expected, what=None):
        """The payload of the record answering packet ``seq`` (``what`` names the packet in
        errors; by default by its number)."""
        what = what or f"packet {seq}"
        while True:
            kind, got, payload = self._next_record()
            if kind == RecordType.ERROR:
                code, detail = ERROR_PAYLOAD.unpack(payload)
                if code == Error.BAD_VERSION:
                    raise _other_version(detail)
                if got == seq:
                    raise ProtocolError(f"device rejected {what}: {_explain(code, detail)}",
                                        _error(code))
                self.skipped_errors.append((_error(code), got, detail))
                continue
            if got != seq or kind != expected:
                raise ProtocolError(f"expected a {expected.name.lower()} for {what}, "
                                    f"got a {kind.name.lower()} for packet {got}")
            return payload

    def info(self):
        """The device's :class:`~lanner.golden.build.Build`, from its INFO record (asked for
        once); :class:`VersionError` for a device of another protocol version."""
        if self.build is None:
            try:
                payload = self._await(self._send(info_packet), RecordType.INFO)
            except _Silence as silence:
                raise ProtocolError(f"{silence}, not even the INFO it was asked for (a lanner "
                                    f"device of protocol version 1 answers none; this host "
                                    f"speaks version {VERSION})") from None
            try:
                version, build = decode_info(payload)
            except ValueError as error:
                raise ProtocolError(f"the device's INFO record is not valid: {error}") from None
            if build is None:
                raise _other_version(version)
            self.build = build
        return self.build

    def configure(self, config=None):
        """Send a configuration (restarts the device's system) and wait for its ACK.

        ``config`` None: the device build's default. One the build cannot run is a
        :class:`ConfigError`, and nothing is sent.
        """
        build = self.info()
        if config is None:
            config = build.config
        try:
            check_config(config, build)
        except ValueError as error:
            raise ConfigError(f"the configuration does not fit the device's build: {error}") \
                from None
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
