"""The device on its byte streams: protocol decoder → per-frame system → record encoder.

The twin of the gateware top (``docs/system.md``, ``docs/protocol.md``). :class:`Device` takes
host bytes in any chunks and returns the record bytes they cause. Its rules, which the gateware
must follow byte for byte:

* The decoder hunts for :data:`~lanner.golden.protocol.MAGIC_PREFIX` and a version byte; bytes
  skipped on the way give one ``RESYNC`` error record (detail: how many) when the next magic is
  found. A magic of another version gives ``BAD_VERSION`` (detail: this device's version), and
  the hunt goes on after it.
* A header with a wrong CRC gives ``HEADER_CRC``; the hunt restarts at the byte after the magic's
  first byte. A header that passes its CRC but is unusable (type, format, size, length) gives its
  error and the decoder skips its payload and trailer, which the valid length field delimits.
* A packet whose trailer (end magic, CRC-16 of the payload) is wrong gives ``BAD_TRAILER`` and
  leaves no trace: the system state is as if the packet had never come (the gateware commits a
  frame's state changes only after its trailer). The hunt restarts at the trailer's first byte.
* A configuration packet replaces the configuration and restarts the system (frame counter 0);
  invalid values give ``BAD_CONFIG`` and change nothing. A reset restarts the system. Both are
  answered by an ``ACK`` record; every accepted frame by one ``RESULT`` record; an INFO packet
  by the ``INFO`` record of the device's build, which changes nothing.
"""

import numpy as np

from .build import DEFAULT_BUILD, Build
from .protocol import (CONFIG, END, ERROR_PAYLOAD, HEADER, MAGIC, MAGIC_PREFIX, NO_SEQ, TRAILER,
                       VERSION, Error, NO_HORIZON, PacketType, PixelFormat, RecordType, crc16,
                       decode_config, encode_info, encode_record, record)
from .system import System

__all__ = ["Device"]


class Device:
    """The golden device.

    Parameters
    ----------
    build : Build
        What its bitstream would fix: the largest frame, ROI and window, and the configuration
        it starts with.

    Members
    -------
    build : Build
    config : Config
        The configuration in use.
    """

    def __init__(self, build=DEFAULT_BUILD):
        if not isinstance(build, Build):
            raise ValueError(f"build must be a Build, not {build!r}")
        self.build = build
        self.config = build.config
        self.system = System(self.config, build.max_roi)
        self.buffer = bytearray()
        self.skipped = 0            # bytes dropped while hunting, not yet reported
        self.pending_skip = 0       # bytes of a rejected packet still to drop

    def feed(self, data):
        """Consume host bytes; return the record bytes they complete."""
        self.buffer += data
        out = bytearray()
        while True:
            step = self._step(out)
            if step is None:
                return bytes(out)

    def _error(self, out, code, seq=NO_SEQ, detail=0):
        out += record(RecordType.ERROR, seq, ERROR_PAYLOAD.pack(code, detail))

    def _discard(self, n):
        del self.buffer[:n]

    def _step(self, out):
        """Handle the packet at the start of the buffer; None when more bytes are needed."""
        buf = self.buffer
        if self.pending_skip:
            take = min(self.pending_skip, len(buf))
            self._discard(take)
            self.pending_skip -= take
            if self.pending_skip:
                return None
        start = buf.find(MAGIC_PREFIX)
        if start < 0:
            # Keep a possible partial magic at the end.
            keep = max(len(buf) - (len(MAGIC_PREFIX) - 1), 0)
            self.skipped += keep
            self._discard(keep)
            return None
        if start:
            self.skipped += start
            self._discard(start)
        if len(buf) < len(MAGIC):
            return None
        other_version = buf[:len(MAGIC)] != MAGIC
        if len(buf) < HEADER.size and not other_version:
            return None
        if self.skipped:
            self._error(out, Error.RESYNC, detail=self.skipped)
            self.skipped = 0
        if other_version:
            # Its header may be laid out otherwise: hunt on after its magic.
            self._error(out, Error.BAD_VERSION, detail=VERSION)
            self._discard(len(MAGIC))
            return True
        _, kind, fmt, seq, width, height, horizon, length, crc = HEADER.unpack_from(buf)
        if crc16(buf[:HEADER.size - 2]) != crc:
            self._error(out, Error.HEADER_CRC)
            self._discard(1)
            return True
        total = HEADER.size + length + TRAILER.size
        problem = self._check_header(kind, fmt, width, height, length)
        if problem is not None:
            self._error(out, problem, seq, (width << 16 | height) if problem == Error.OVERSIZE else 0)
            # Drop the announced payload and trailer, also as they arrive, without buffering them.
            self.pending_skip = total
            return True
        if len(buf) < total:
            return None
        payload = bytes(buf[HEADER.size:HEADER.size + length])
        end, payload_crc = TRAILER.unpack_from(buf, HEADER.size + length)
        if end != END or crc16(payload) != payload_crc:
            self._error(out, Error.BAD_TRAILER, seq)
            self._discard(HEADER.size + length)
            return True
        self._discard(total)
        self._apply(out, kind, fmt, seq, width, height, horizon, payload)
        return True

    def _check_header(self, kind, fmt, width, height, length):
        if kind not in PacketType.__members__.values():
            return Error.BAD_TYPE
        if kind == PacketType.FRAME:
            if fmt not in PixelFormat.__members__.values():
                return Error.BAD_FORMAT
            if not (0 < width <= self.build.max_width and 0 < height <= self.build.max_height):
                return Error.OVERSIZE
            if length != width * height * PixelFormat(fmt).bytes_per_pixel:
                return Error.BAD_LENGTH
        elif kind == PacketType.CONFIG:
            if length != CONFIG.size:
                return Error.BAD_LENGTH
        elif length != 0:
            return Error.BAD_LENGTH
        return None

    def _apply(self, out, kind, fmt, seq, width, height, horizon, payload):
        if kind == PacketType.FRAME:
            shape = (height, width) if fmt == PixelFormat.GRAY8 else (height, width, 3)
            pixels = np.frombuffer(payload, np.uint8).reshape(shape)    # the system converts BGR
            result = self.system.step(pixels, None if horizon == NO_HORIZON else horizon)
            out += record(RecordType.RESULT, seq, encode_record(result))
            return
        if kind == PacketType.INFO:
            out += record(RecordType.INFO, seq, encode_info(self.build))
            return
        if kind == PacketType.CONFIG:
            try:
                config = decode_config(payload, self.build)
            except ValueError:
                self._error(out, Error.BAD_CONFIG, seq)
                return
            self.config = config
        self.system = System(self.config, self.build.max_roi)
        out += record(RecordType.ACK, seq)
