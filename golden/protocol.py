"""The frame protocol on the byte stream between host and device (DESIGN §7, ``docs/protocol.md``).

Host → device: packets of a 20-byte header, a payload and a 6-byte trailer. Device → host:
records of an 8-byte header, a payload and a CRC. Every integer is little-endian. The golden
device (:mod:`lanner.golden.top`), the host (:mod:`lanner.host.session`) and the gateware top all
follow this module; it is the one definition of the wire format.
"""

import binascii
import enum
import struct

from .centroid import Moments
from .kalman import Params, Prediction
from .roi import Window
from .system import Config, Record
from .threshold import Polarity

__all__ = ["MAGIC", "END", "HEADER", "TRAILER", "PacketType", "PixelFormat", "RecordType",
           "Error", "NO_HORIZON", "crc16", "packet", "config_packet", "frame_packet",
           "reset_packet", "encode_config", "decode_config", "encode_record", "decode_record",
           "record", "RECORD_HEADER", "ERROR_PAYLOAD", "CONFIG", "RESULT"]

MAGIC = b"LNR\x01"          # starts every host → device packet (protocol version 1)
END = b"LNRE"               # starts every trailer
NO_HORIZON = -32768         # header horizon field: no attitude data, the sky limit is estimated

# magic, type, format, seq, width, height, horizon, length, crc
HEADER = struct.Struct("<4sBBHHHhIH")
TRAILER = struct.Struct("<4sH")             # END, CRC-16 of the payload
RECORD_HEADER = struct.Struct("<4sHH")      # record magic, seq, payload length; then payload, CRC
ERROR_PAYLOAD = struct.Struct("<BI")        # error record: code, detail


class PacketType(enum.IntEnum):
    CONFIG = 1
    FRAME = 2
    RESET = 3


class PixelFormat(enum.IntEnum):
    GRAY8 = 0
    BGR24 = 1

    @property
    def bytes_per_pixel(self):
        return 1 if self is PixelFormat.GRAY8 else 3


class RecordType(bytes, enum.Enum):
    RESULT = b"LNRR"        # one per accepted frame
    ACK = b"LNRA"           # a configuration or reset was applied
    ERROR = b"LNRX"         # a packet was rejected or bytes were skipped


class Error(enum.IntEnum):
    """Error record codes."""
    RESYNC = 1              # bytes skipped while hunting for a magic (detail: how many)
    HEADER_CRC = 2
    BAD_TYPE = 3
    BAD_LENGTH = 4          # length does not match the type, format and size
    OVERSIZE = 5            # frame empty or beyond the build's maximum (detail: width << 16 | height)
    BAD_FORMAT = 6
    BAD_TRAILER = 7         # trailer magic or payload CRC wrong: the packet left no trace
    BAD_CONFIG = 8          # configuration values out of range: not applied


def crc16(data, crc=0xFFFF):
    """CRC-16/CCITT-FALSE (polynomial 0x1021, initial 0xFFFF, no reflection, no final xor)."""
    return binascii.crc_hqx(bytes(data), crc)


def packet(kind, payload=b"", seq=0, width=0, height=0, horizon=NO_HORIZON,
           pixel_format=PixelFormat.GRAY8):
    """One host → device packet: header, payload, trailer."""
    head = HEADER.pack(MAGIC, kind, pixel_format, seq & 0xFFFF, width, height, horizon,
                       len(payload), 0)[:-2]
    return head + struct.pack("<H", crc16(head)) + payload + TRAILER.pack(END, crc16(payload))


CONFIG = struct.Struct("<BhBBhBBBHBBBBIIIIIB")     # the fields of Config, in order


def encode_config(config):
    """The configuration payload."""
    k = config.kalman
    try:
        return CONFIG.pack(config.k_g, config.c_g, config.polarity, config.k_r, config.c_r,
                           config.margin, config.max_passes, config.blob_max, config.blob_min,
                           config.sky_margin, config.sky_density, config.confirm_n,
                           config.confirm_m, k.q, k.q_wing, k.r, k.r_wing, k.v_var, k.miss_limit)
    except struct.error as error:
        raise ValueError(f"configuration does not fit the protocol's fields: {error}") from None


def decode_config(payload):
    """The :class:`~lanner.golden.system.Config` of a configuration payload."""
    (k_g, c_g, polarity, k_r, c_r, margin, max_passes, blob_max, blob_min, sky_margin,
     sky_density, confirm_n, confirm_m, q, q_wing, r, r_wing, v_var, miss_limit) = \
        CONFIG.unpack(payload)
    return Config(k_g, c_g, Polarity(polarity), k_r, c_r, margin, max_passes, blob_max, blob_min,
                  sky_margin, sky_density, confirm_n, confirm_m,
                  Params(q, q_wing, r, r_wing, v_var, miss_limit))


def config_packet(config, seq=0):
    return packet(PacketType.CONFIG, encode_config(config), seq)


def frame_packet(pixels, seq=0, horizon=None):
    """A frame packet from a 2-D gray or H×W×3 BGR uint8 array."""
    pixel_format = PixelFormat.BGR24 if pixels.ndim == 3 else PixelFormat.GRAY8
    return packet(PacketType.FRAME, pixels.tobytes(), seq, pixels.shape[1], pixels.shape[0],
                  NO_HORIZON if horizon is None else horizon, pixel_format)


def reset_packet(seq=0):
    return packet(PacketType.RESET, b"", seq)


MOMENTS = "IQQHHHH"
RESULT = struct.Struct("<IBB" + MOMENTS + MOMENTS + "H" + "HHHH" + "B" + MOMENTS + "BB" + "iii"
                       + "iiiIIIBBB")


def encode_record(r):
    """The result payload of a :class:`~lanner.golden.system.Record`."""
    p = r.prediction
    return RESULT.pack(r.frame & 0xFFFFFFFF, r.status, r.flags, *r.global_moments, *r.blob, r.sky,
                       *r.roi, r.passes, *r.silhouette, r.measured, r.detected, r.x, r.y, r.wing,
                       p.x, p.y, p.wing, p.var_x, p.var_y, p.var_wing, p.status, p.misses,
                       p.saturated)


def decode_record(payload):
    """The :class:`~lanner.golden.system.Record` of a result payload."""
    v = RESULT.unpack(payload)
    return Record(v[0], v[1], v[2], Moments(*v[3:10]), Moments(*v[10:17]), v[17],
                  Window(*v[18:22]), v[22], Moments(*v[23:30]), bool(v[30]), bool(v[31]),
                  v[32], v[33], v[34], Prediction(*v[35:44]))


def record(kind, seq, payload=b""):
    """One device → host record: header, payload, CRC-16 of both."""
    body = RECORD_HEADER.pack(kind.value, seq & 0xFFFF, len(payload)) + payload
    return body + struct.pack("<H", crc16(body))
