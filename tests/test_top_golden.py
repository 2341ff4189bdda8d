"""The golden device on its byte streams: protocol rules, errors and resynchronisation."""

import struct

import cv2
import numpy as np
import pytest

from lanner.golden.build import Build
from lanner.golden.protocol import (CONFIG, ERROR_PAYLOAD, HEADER, INFO, MAGIC, NO_SEQ, VERSION,
                                    Error, NO_HORIZON, PacketType, RecordError, RecordType,
                                    config_packet, crc16, decode_config, decode_info,
                                    decode_record, encode_config, encode_info, encode_record,
                                    frame_packet, info_packet, packet, record, reset_packet,
                                    split_records)
from lanner.golden.kalman import Params
from lanner.golden.system import Config, run
from lanner.golden.top import Device
from lanner.host.session import ProtocolError, Session, VersionError
from lanner.host.transport import DeviceTransport, GoldenTransport, TransportError, open_transport
from synthetic import colour, moving_target


def records(data):
    """(type, seq, payload) of every record in a device output, checking each CRC."""
    found, rest = split_records(data)
    assert not rest
    return found


def errors(data):
    return [(Error(struct.unpack("<BI", p)[0]), seq) for kind, seq, p in records(data)
            if kind == RecordType.ERROR]


def results(data):
    return [decode_record(p) for kind, _, p in records(data) if kind == RecordType.RESULT]


def test_crc16_is_ccitt_false():
    def bitwise(data, crc=0xFFFF):
        for byte in data:
            crc ^= byte << 8
            for _ in range(8):
                crc = ((crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1) & 0xFFFF
        return crc
    assert crc16(b"123456789") == 0x29B1 == bitwise(b"123456789")
    rng = np.random.default_rng(0)
    for _ in range(20):
        data = rng.integers(0, 256, rng.integers(0, 64)).astype(np.uint8).tobytes()
        assert crc16(data) == bitwise(data)


def test_config_and_record_round_trip():
    config = Config(k_g=11, c_g=-7, k_r=5, c_r=9, blob_min=40, confirm_n=2)
    assert decode_config(encode_config(config)) == config and CONFIG.size == len(encode_config(config))
    frames, _ = moving_target(frames=5)
    for record in run(frames):
        assert decode_record(encode_record(record)) == record


def test_device_records_equal_the_golden_system():
    frames, _ = moving_target(frames=8)
    device = Device()
    out = device.feed(config_packet(Config(), 0))
    assert records(out) == [(RecordType.ACK, 0, b"")]
    out = b"".join(device.feed(frame_packet(f, n + 1)) for n, f in enumerate(frames))
    assert results(out) == run(frames)
    assert [seq for _, seq, _ in records(out)] == list(range(1, 9))


def test_chunking_does_not_matter():
    frames, _ = moving_target(frames=4)
    stream = config_packet(Config()) + b"".join(frame_packet(f, n) for n, f in enumerate(frames))
    whole = Device().feed(stream)
    rng = np.random.default_rng(1)
    device, pieces, at = Device(), [], 0
    while at < len(stream):
        step = int(rng.integers(1, 5000))
        pieces.append(device.feed(stream[at:at + step]))
        at += step
    assert b"".join(pieces) == whole


def test_bgr_frames_and_the_horizon_field():
    bgr = colour(moving_target(frames=4)[0])        # channels that differ: OpenCV's gray
    device = Device()
    out = b"".join(device.feed(frame_packet(f, n, horizon=40)) for n, f in enumerate(bgr))
    assert results(out) == run([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in bgr],
                               horizons=[40] * 4)
    assert all(r.sky == 32 for r in results(out))


def test_garbage_before_a_packet_is_reported_once():
    frames, _ = moving_target(frames=1)
    out = Device().feed(b"\x00noise" + MAGIC[:2] + frame_packet(frames[0], 5))
    assert errors(out) == [(Error.RESYNC, 0xFFFF)] and len(results(out)) == 1
    assert struct.unpack("<BI", records(out)[0][2])[1] == 8


def test_corrupt_header_then_recovery():
    frames, _ = moving_target(frames=3)
    bad = bytearray(frame_packet(frames[0], 0))
    bad[9] ^= 0x40                                      # a bit of the width
    device = Device()
    out = device.feed(bytes(bad) + frame_packet(frames[1], 1) + frame_packet(frames[2], 2))
    assert (Error.HEADER_CRC, 0xFFFF) in errors(out)
    assert (Error.RESYNC, 0xFFFF) in errors(out)         # the rejected frame's bytes, skipped
    assert results(out) == run(frames[1:])              # as if frame 0 never came


def test_truncated_frame_leaves_no_trace():
    frames, _ = moving_target(frames=4)
    short = frame_packet(frames[1], 1)[:-500]           # its trailer and last pixels lost
    out = Device().feed(frame_packet(frames[0], 0) + short + frame_packet(frames[2], 2)
                        + frame_packet(frames[3], 3))
    assert (Error.BAD_TRAILER, 1) in errors(out)
    # The truncated frame swallowed frame 2's header: frame 2 is lost too (a resync reports
    # it), frame 3 is processed as the system's second frame.
    assert results(out) == run([frames[0], frames[3]])


def test_wrong_payload_crc_is_rejected_without_trace():
    frames, _ = moving_target(frames=3)
    bad = bytearray(frame_packet(frames[1], 1))
    bad[HEADER.size + 100] ^= 0xFF                      # one pixel
    out = Device().feed(frame_packet(frames[0], 0) + bytes(bad) + frame_packet(frames[2], 2))
    assert errors(out)[0] == (Error.BAD_TRAILER, 1)
    assert results(out) == run([frames[0], frames[2]])


@pytest.mark.parametrize("make, error", [
    (lambda: packet(PacketType.FRAME, b"\x00" * 12, width=4000, height=3), Error.OVERSIZE),
    (lambda: packet(PacketType.FRAME, b"", width=0, height=5), Error.OVERSIZE),
    (lambda: packet(PacketType.FRAME, b"\x00" * 11, width=4, height=3), Error.BAD_LENGTH),
    (lambda: packet(PacketType.FRAME, b"\x00" * 12, width=4, height=3, pixel_format=7),
     Error.BAD_FORMAT),
    (lambda: packet(9, b"\x00" * 3), Error.BAD_TYPE),
    (lambda: packet(PacketType.CONFIG, b"\x00" * 3), Error.BAD_LENGTH),
    (lambda: packet(PacketType.RESET, b"\x00"), Error.BAD_LENGTH),
    (lambda: config_packet(Config(k_g=4)), Error.BAD_CONFIG),
    (lambda: config_packet(Config(k_g=31)), Error.BAD_CONFIG),    # beyond the build's window
    (lambda: config_packet(Config(polarity=0)), Error.BAD_CONFIG),
    (lambda: config_packet(Config(polarity=4)), Error.BAD_CONFIG),
    (lambda: config_packet(Config(kalman=Params(r=1 << 24))), Error.BAD_CONFIG),
])
def test_rejected_packets_are_skipped(make, error):
    frames, _ = moving_target(frames=2)
    device = Device()
    out = device.feed(frame_packet(frames[0], 0) + make() + frame_packet(frames[1], 2))
    assert [e for e, _ in errors(out)] == [error]
    assert results(out) == run(frames)


def test_oversize_payload_is_dropped_as_it_streams():
    device = Device(Build(max_width=64, max_height=64))
    huge = packet(PacketType.FRAME, b"\x00" * (200 * 200), width=200, height=200)
    for at in range(0, len(huge), 4096):
        device.feed(huge[at:at + 4096])
        assert len(device.buffer) < 4096 + HEADER.size
    frames, _ = moving_target(frames=1, shape=(40, 60), start=(20.0, 20.0))
    assert len(results(device.feed(frame_packet(frames[0], 1)))) == 1


def test_reset_restarts_the_system():
    frames, _ = moving_target(frames=6)
    device = Device()
    first = results(b"".join(device.feed(frame_packet(f, n)) for n, f in enumerate(frames[:3])))
    assert records(device.feed(reset_packet(9))) == [(RecordType.ACK, 9, b"")]
    again = results(b"".join(device.feed(frame_packet(f, n)) for n, f in enumerate(frames[:3])))
    assert again == first and again[0].frame == 0


def test_session_over_the_golden_transport():
    frames, _ = moving_target(frames=7)
    with open_transport("golden") as transport:
        session = Session(transport, in_flight=3)
        session.configure(Config())
        assert list(session.run(frames)) == run(frames)


def test_session_reports_rejections_and_silence():
    transport = GoldenTransport(Build(max_width=32))
    session = Session(transport, timeout=0.1)
    frames, _ = moving_target(frames=1)
    with pytest.raises(ProtocolError, match="rejected frame 0: oversize"):
        list(session.run(frames))

    class Silent(GoldenTransport):
        def read(self, timeout):
            return b""
    with pytest.raises(ProtocolError, match="no record from the device within 0.1 s"):
        Session(Silent(), timeout=0.1).configure()

    class Corrupting(GoldenTransport):
        def read(self, timeout):
            data = bytearray(super().read(timeout))
            data[-1] ^= 1
            return bytes(data)
    with pytest.raises(ProtocolError, match="failed its CRC"):
        Session(Corrupting()).configure()
    with pytest.raises(TransportError, match="no tape backend"):
        open_transport("tape")


def test_header_layout_is_fixed():
    head = frame_packet(np.zeros((3, 5), np.uint8), seq=258)[:HEADER.size]
    assert head[:4] == MAGIC and HEADER.size == 20
    assert HEADER.unpack(head)[1:8] == (PacketType.FRAME, 0, 258, 5, 3, NO_HORIZON, 15)


@pytest.mark.parametrize("sizes, message", [
    (dict(max_width=0), "max_width must be an integer from 1 to 65535, not 0"),
    (dict(max_height=70_000), "max_height must be an integer from 1 to 65535, not 70000"),
    (dict(max_roi=2.5), "max_roi must be an integer, not 2.5"),
    (dict(max_window=8), "max_window must be an odd integer from 3 to 255, not 8"),
    (dict(max_window=7, config=Config()),
     r"k_g must be an odd integer from 3 to 7 \(max_window 7\), not 15"),
    (dict(config=Config(confirm_n=5)),
     r"confirm_n must be an integer from 1 to 4 \(confirm_m 4\), not 5"),
    (dict(config=Config(c_g=-300)), "c_g must be an integer from -256 to 255, not -300"),
    (dict(config={"k_g": 7}), "config must be a Config"),
])
def test_a_build_is_checked_once(sizes, message):
    with pytest.raises(ValueError, match=message):
        Build(**sizes)


def test_a_build_without_a_configuration_starts_from_the_defaults_cut_to_its_window():
    assert Build(max_window=9).config == Config(k_g=9, k_r=7)
    assert Build(max_window=5).config == Config(k_g=5, k_r=5)
    assert Build().config == Config() and Build(max_window=9) == Build(max_window=9)


def test_info_says_the_version_and_the_build_and_changes_nothing():
    build = Build(max_width=640, max_height=480, max_roi=48, max_window=9,
                  config=Config(k_g=9, c_g=12, polarity=1, kalman=Params(q=7)))
    frames, _ = moving_target(frames=4, shape=(40, 60), start=(20.0, 20.0))
    device = Device(build)
    plain = results(b"".join(device.feed(frame_packet(f, n)) for n, f in enumerate(frames[:2])))
    out = device.feed(info_packet(9))
    assert records(out) == [(RecordType.INFO, 9, encode_info(build))]
    payload = records(out)[0][2]
    assert len(payload) == INFO.size and payload[0] == VERSION
    assert decode_info(payload) == (VERSION, build)
    assert decode_info(bytes([VERSION + 1]) + payload[1:]) == (VERSION + 1, None)
    later = results(b"".join(device.feed(frame_packet(f, n)) for n, f in enumerate(frames[2:])))
    assert plain + later == run(frames, build.config, build.max_roi)


def test_a_packet_of_another_version_is_answered_with_this_version():
    frames, _ = moving_target(frames=2)
    for version in (0, 1, VERSION + 1, ord("L")):
        other = bytearray(frame_packet(frames[0], 1))
        other[len(MAGIC) - 1] = version
        out = Device().feed(b"xy" + bytes(other) + frame_packet(frames[1], 2))
        assert errors(out) == [(Error.RESYNC, NO_SEQ), (Error.BAD_VERSION, NO_SEQ),
                               (Error.RESYNC, NO_SEQ)]
        details = [ERROR_PAYLOAD.unpack(p)[1] for kind, _, p in records(out)
                   if kind == RecordType.ERROR]
        # 2 bytes before it; its magic; the rest of it, skipped as garbage.
        assert details == [2, VERSION, len(other) - len(MAGIC)]
        assert results(out) == run(frames[1:])


def test_split_records_checks_every_crc_and_keeps_what_came_before():
    good = record(RecordType.ACK, 1) + record(RecordType.ERROR, 2, ERROR_PAYLOAD.pack(3, 4))
    assert split_records(good + good[:5]) == (
        [(RecordType.ACK, 1, b""), (RecordType.ERROR, 2, ERROR_PAYLOAD.pack(3, 4))], good[:5])
    bad = bytearray(good)
    bad[-1] ^= 1
    found, rest = split_records(bytes(bad))
    assert found == [(RecordType.ACK, 1, b"")]        # the bad one raises on the next call
    with pytest.raises(RecordError, match="record for packet 2 failed its CRC"):
        split_records(rest)
    with pytest.raises(RecordError, match="unknown record b'LNRQ'"):
        split_records(b"LNRQ" + bytes(6))


class _OtherVersionDevice:
    """A device of protocol version 4: every packet of this host's version is another's to it."""

    def feed(self, data):
        return record(RecordType.ERROR, NO_SEQ, ERROR_PAYLOAD.pack(Error.BAD_VERSION, VERSION + 1)) \
            if data.startswith(MAGIC[:3]) else b""


class _OtherInfoDevice(Device):
    """A device that answers INFO as one of version 4 would (its INFO laid out otherwise)."""

    def feed(self, data):
        out = super().feed(data)
        found = records(out)
        if found and found[0][0] == RecordType.INFO:
            return record(RecordType.INFO, found[0][1], bytes([VERSION + 1, 1, 2, 3]))
        return out


@pytest.mark.parametrize("device", [_OtherVersionDevice, _OtherInfoDevice])
def test_a_device_of_another_version_is_named_with_both_versions(device):
    session = Session(DeviceTransport(device()), timeout=0.1)
    with pytest.raises(VersionError, match=f"the device speaks lanner protocol version {VERSION + 1}, this "
                                           f"host version {VERSION}"):
        session.configure()


def test_a_silent_device_may_be_of_version_1():
    with pytest.raises(ProtocolError, match="no record from the device within 0.1 s, not even "
                                            "the INFO it was asked for .*version 1"):
        Session(DeviceTransport(type("Old", (), {"feed": lambda self, data: b""})()),
                timeout=0.1).configure()
