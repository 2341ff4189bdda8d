"""The frame protocol on the byte stream between host and device (``docs/protocol.md``).

Host → device: packets of a 20-byte header, a payload and a 6-byte trailer. Device → host:
records of an 8-byte header, a payload and a CRC. Every integer is little-endian. The golden
device (:mod:`lanner.golden.top`), the host (:mod:`lanner.host.session`) and the gateware top all
follow this module; it is the one definition of the wire format, its payloads made from the field
tables of :mod:`lanner.golden.fields`.

What never changes between protocol versions, so that a host and a device of different versions
can tell: every packet starts with :data:`MAGIC_PREFIX` and a version byte; a device answers a
packet of another version with an ERROR record ``BAD_VERSION`` whose detail is its own version;
the record framing (:data:`RECORD_HEADER`, CRC) and the ERROR payload stay as they are.
"""

import binascii
import enum
import struct

from . import fields
from .build import Build, config_from_values, config_values
from .centroid import Moments
from .kalman import Prediction
from .roi import Window
from .system import Record

__all__ = ["VERSION", "MAGIC_PREFIX", "MAGIC", "END", "HEADER", "TRAILER", "PacketType",
           "PixelFormat", "RecordType", "Error", "NO_HORIZON", "NO_SEQ", "crc16", "packet",
           "config_packet", "frame_packet", "reset_packet", "info_packet", "encode_config",
           "decode_config", "encode_record", "decode_record", "encode_info", "decode_info",
           "record", "split_records", "RecordError", "RECORD_HEADER", "ERROR_PAYLOAD", "CONFIG",
           "RESULT", "INFO"]

VERSION = 5                 # of this protocol: in the magic and in the INFO record
MAGIC_PREFIX = b"LNR"       # every packet of every version starts with it and its version byte
MAGIC = MAGIC_PREFIX + bytes([VERSION])     # starts every host → device packet
END = b"END\x00"            # starts every trailer (not with the prefix: it is no packet's magic)
NO_HORIZON = -32768         # header horizon field: no attitude data, the sky limit is estimated
NO_SEQ = 0xFFFF             # the seq of an error record not about one packet

# magic, type, format, seq, width, height, horizon, length, crc
HEADER = struct.Struct("<4sBBHHHhIH")
TRAILER = struct.Struct("<4sH")             # END, CRC-16 of the payload
RECORD_HEADER = struct.Struct("<4sHH")      # record magic, seq, payload length; then payload, CRC
ERROR_PAYLOAD = struct.Struct("<BI")        # error record: code, detail


class PacketType(enum.IntEnum):
    CONFIG = 1
    FRAME = 2
    RESET = 3
    INFO = 4                # asks for the INFO record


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
    INFO = b"LNRI"          # the device's protocol version and build, asked for by INFO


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
    BAD_VERSION = 9         # a packet of another protocol version (detail: the device's)


def crc16(data, crc=0xFFFF):
    """CRC-16/CCITT-FALSE (polynomial 0x1021, initial 0xFFFF, no reflection, no final xor)."""
    return binascii.crc_hqx(bytes(data), crc)


def packet(kind, payload=b"", seq=0, width=0, height=0, horizon=NO_HORIZON,
           pixel_format=PixelFormat.GRAY8):
    """One host → device packet: header, payload, trailer."""
    head = HEADER.pack(MAGIC, kind, pixel_format, seq & 0xFFFF, width, height, horizon,
                       len(payload), 0)[:-2]
    return head + struct.pack("<H", crc16(head)) + payload + TRAILER.pack(END, crc16(payload))


CONFIG = struct.Struct(fields.struct_format(fields.CONFIG_FIELDS))
RESULT = struct.Struct(fields.struct_format(fields.RESULT_FIELDS))
# The INFO payload: the version, the build's sizes, its default configuration.
INFO = struct.Struct("<B" + fields.struct_format(fields.BUILD_FIELDS)[1:] + CONFIG.format[1:])


def encode_config(config):
    """The configuration payload of a :class:`~lanner.golden.system.Config`."""
    values = config_values(config)
    try:
        return CONFIG.pack(*(values[field.name] for field in fields.CONFIG_FIELDS))
    except struct.error as error:
        raise ValueError(f"configuration does not fit the protocol's fields: {error}") from None


def decode_config(payload, build=None):
    """The :class:`~lanner.golden.system.Config` of a configuration payload.

    Raises
    ------
    ValueError
        A value out of its field's range, windows beyond ``build``'s (any window up to 255
        without a build).
    """
    values = dict(zip((field.name for field in fields.CONFIG_FIELDS), CONFIG.unpack(payload)))
    fields.check(fields.CONFIG_FIELDS, values,
                 {"max_window": 255, "contrast": 3, "weights": 1} if build is None else build.sizes())
    return config_from_values(values)


def config_packet(config, seq=0):
    return packet(PacketType.CONFIG, encode_config(config), seq)


def frame_packet(pixels, seq=0, horizon=None):
    """A frame packet from a 2-D gray or H×W×3 BGR uint8 array."""
    pixel_format = PixelFormat.BGR24 if pixels.ndim == 3 else PixelFormat.GRAY8
    return packet(PacketType.FRAME, pixels.tobytes(), seq, pixels.shape[1], pixels.shape[0],
                  NO_HORIZON if horizon is None else horizon, pixel_format)


def reset_packet(seq=0):
    return packet(PacketType.RESET, b"", seq)


def info_packet(seq=0):
    return packet(PacketType.INFO, b"", seq)


# The nested tuples of a Record, by the group names of RESULT_FIELDS.
_GROUPS = {"global_moments": Moments, "blob": Moments, "roi": Window, "silhouette": Moments,
           "prediction": Prediction}


def _flat(record):
    """A Record's values in RESULT_FIELDS' order."""
    values = []
    for field in fields.RESULT_FIELDS:
        group, _, member = field.name.partition(".")
        value = getattr(record, group)
        values.append(int(getattr(value, member) if member else value))
    return values


def encode_record(r):
    """The result payload of a :class:`~lanner.golden.system.Record`."""
    values = _flat(r)
    values[0] &= 0xFFFFFFFF                 # the frame counter wraps
    return RESULT.pack(*values)


def decode_record(payload):
    """The :class:`~lanner.golden.system.Record` of a result payload."""
    groups = {}
    for field, value in zip(fields.RESULT_FIELDS, RESULT.unpack(payload)):
        group, _, member = field.name.partition(".")
        value = bool(value) if field.wire == "bool" else value
        if member:
            groups.setdefault(group, {})[member] = value
        else:
            groups[group] = value
    return Record(**{name: _GROUPS[name](**value) if name in _GROUPS else value
                     for name, value in groups.items()})


def encode_info(build):
    """The INFO payload of a :class:`~lanner.golden.build.Build`: this protocol's version, the
    build's sizes, its default configuration."""
    config = config_values(build.config)
    return INFO.pack(VERSION, *build.sizes().values(),
                     *(config[field.name] for field in fields.CONFIG_FIELDS))


def decode_info(payload):
    """(version, :class:`~lanner.golden.build.Build`) of an INFO payload; the build is None when
    the version is not this protocol's (its layout may differ).

    Raises
    ------
    ValueError
        A payload of this version that is not a valid build.
    """
    if not payload:
        raise ValueError("the INFO record is empty")
    version = payload[0]
    if version != VERSION:
        return version, None
    if len(payload) != INFO.size:
        raise ValueError(f"the INFO record has {len(payload)} bytes, not {INFO.size}")
    names = [field.name for field in fields.BUILD_FIELDS]
    sizes = dict(zip(names, INFO.unpack(payload)[1:1 + len(names)]))
    return version, Build(**sizes, config=decode_config(payload[INFO.size - CONFIG.size:]))


class RecordError(ValueError):
    """Device bytes that are not a record: an unknown magic or a failed CRC."""


def split_records(data):
    """The whole records at the start of ``data`` and the bytes after them (a record not yet
    complete, or a bad one after good ones: it raises on the next call).

    Returns
    -------
    (list of (RecordType, int, bytes), bytes)
        Each record's type, sequence number and payload; the rest of ``data``.

    Raises
    ------
    RecordError
        The first record has an unknown magic or a wrong CRC (the stream cannot be trusted from
        there on).
    """
    data = bytes(data)
    found, offset = [], 0
    while len(data) - offset >= RECORD_HEADER.size:
        magic, seq, length = RECORD_HEADER.unpack_from(data, offset)
        end = offset + RECORD_HEADER.size + length
        try:
            kind = RecordType(magic)
        except ValueError:
            problem = f"the device sent an unknown record {magic!r}"
        else:
            if len(data) < end + 2:
                break
            crc_ok = struct.unpack_from("<H", data, end)[0] == crc16(data[offset:end])
            problem = None if crc_ok else f"record for packet {seq} failed its CRC"
        if problem:
            if found:
                break
            raise RecordError(problem)
        found.append((kind, seq, data[offset + RECORD_HEADER.size:end]))
        offset = end + 2
    return found, data[offset:]


def record(kind, seq, payload=b""):
    """One device → host record: header, payload, CRC-16 of both."""
    body = RECORD_HEADER.pack(kind.value, seq & 0xFFFF, len(payload)) + payload
    return body + struct.pack("<H", crc16(body))
