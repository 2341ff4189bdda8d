"""The device on its byte streams: protocol decoder → per-frame system → record encoder.

The twin of the gateware top (DESIGN §5, §7; ``docs/protocol.md``). :class:`Device` takes host
bytes in any chunks and returns the record bytes they cause. Its rules, which the gateware must
follow byte for byte:

* The decoder hunts for :data:`~lanner.golden.protocol.MAGIC`; bytes skipped on the way give one
  ``RESYNC`` error record (detail: how many) when the next magic is found.
* A header with a wrong CRC gives ``HEADER_CRC``; the hunt restarts at the byte after the magic's
  first byte. A header that passes its CRC but is unusable (type, format, size, length) gives its
  error and the decoder skips its payload and trailer, which the valid length field delimits.
* A packet whose trailer (end magic, CRC-16 of the payload) is wrong gives ``BAD_TRAILER`` and
  leaves no trace: the system state is as if the packet had never come (the gateware commits a
  frame's state changes only after its trailer). The hunt restarts at the trailer's first byte.
* A configuration packet replaces the configuration and restarts the system (frame counter 0);
  invalid values give ``BAD_CONFIG`` and change nothing. A reset restarts the system. Both are
  answered by an ``ACK`` record; every accepted frame by one ``RESULT`` record.
"""

import numpy as np

from . import _check
from .kalman import NOISE_MAX
from .protocol import (CONFIG, END, ERROR_PAYLOAD, HEADER, MAGIC, TRAILER, Error, NO_HORIZON,
                       PacketType, PixelFormat, RecordType, crc16, decode_config, encode_record,
                       record)
from .roi import MAX_ROI
from .system import Config, System

__all__ = ["Device", "MAX_WIDTH", "MAX_HEIGHT", "power_on_config"]

MAX_WIDTH = 2304
MAX_HEIGHT = 2304
NO_SEQ = 0xFFFF                     # errors not tied to a packet


def power_on_config(max_window):
    """The configuration a device starts with: the defaults, windows cut to the build's."""
    defaults = Config()
    return defaults._replace(k_g=min(defaults.k_g, max_window), k_r=min(defaults.k_r, max_window))


class Device:
    """The golden device.

    Parameters
    ----------
    max_width, max_height, max_roi : int
        Build parameters: the largest frame and ROI.
    max_window : int
        Build parameter: the largest threshold window (``k_g`` and ``k_r`` up to it).
    """

    def __init__(self, max_width=MAX_WIDTH, max_height=MAX_HEIGHT, max_roi=MAX_ROI,
                 max_window=15):
        self.max_width = _check.positive(max_width, "max_width")
        self.max_height = _check.positive(max_height, "max_height")
        self.max_roi = _check.positive(max_roi, "max_roi")
        self.max_window = _check.window_size(max_window, "max_window")
        self.config = power_on_config(self.max_window)
        self.system = System(self.config, max_roi)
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
        start = buf.find(MAGIC)
        if start < 0:
            # Keep a possible partial magic at the end.
            keep = max(len(buf) - (len(MAGIC) - 1), 0)
            self.skipped += keep
            self._discard(keep)
            return None
        if start:
            self.skipped += start
            self._discard(start)
        if len(buf) < HEADER.size:
            return None
        if self.skipped:
            self._error(out, Error.RESYNC, detail=self.skipped)
            self.skipped = 0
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
            if not (0 < width <= self.max_width and 0 < height <= self.max_height):
                return Error.OVERSIZE
            if length != width * height * PixelFormat(fmt).bytes_per_pixel:
                return Error.BAD_LENGTH
        elif kind == PacketType.CONFIG:
            if length != CONFIG.size:
                return Error.BAD_LENGTH
        elif length != 0:
            return Error.BAD_LENGTH
        return None

    def _validate(self, config):
        for name in ("k_g", "k_r"):
            k = getattr(config, name)
            if k < 3 or k % 2 == 0 or k > self.max_window:
                raise ValueError(f"{name} must be odd, 3 to {self.max_window}, not {k}")
        if config.polarity not in (1, 2, 3):
            raise ValueError("polarity must be dark (1), bright (2) or both (3)")
        for name in ("c_g", "c_r"):
            if not -256 <= getattr(config, name) <= 255:
                raise ValueError(f"{name} must fit 9 signed bits")
        if not 1 <= config.max_passes <= 255 or not 1 <= config.confirm_m <= 8:
            raise ValueError("max_passes or confirm_m out of range")
        k = config.kalman
        if max(k.q, k.q_wing, k.r, k.r_wing, k.v_var) > NOISE_MAX:
            raise ValueError("Kalman noise values must fit the filter's 24-bit inputs")

    def _apply(self, out, kind, fmt, seq, width, height, horizon, payload):
        if kind == PacketType.FRAME:
            shape = (height, width) if fmt == PixelFormat.GRAY8 else (height, width, 3)
            pixels = np.frombuffer(payload, np.uint8).reshape(shape)    # the system converts BGR
            result = self.system.step(pixels, None if horizon == NO_HORIZON else horizon)
            out += record(RecordType.RESULT, seq, encode_record(result))
            return
        if kind == PacketType.CONFIG:
            try:
                config = decode_config(payload)
                self._validate(config)
                system = System(config, self.max_roi)
            except ValueError:
                self._error(out, Error.BAD_CONFIG, seq)
                return
            self.config, self.system = config, system
        else:
            self.system = System(self.config, self.max_roi)
        out += record(RecordType.ACK, seq)
