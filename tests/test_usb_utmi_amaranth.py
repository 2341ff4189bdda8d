"""Each board's USB device in Amaranth's simulator, driven at its UTMI bus by a high-speed host
(``lanner.sim.usb_host``): LUNA's device with lanner's descriptors and bulk endpoints, the
stream adapters, the bridge and its FIFOs, and a small build of the top. Enumeration as a host
does it, bulk sessions against the golden device, flow control, data toggles and faults."""

import struct

import numpy as np
import pytest
import usb.control
import usb.core
import usb.util

from lanner.bitstream.boards import TARGETS
from lanner.golden.build import Build
from lanner.golden.protocol import config_packet, frame_packet, info_packet
from lanner.golden.top import Device
from lanner.rtl.top import Top
from lanner.rtl.usb import PID, RX_DEPTH, RX_MORE, UTMI, VID, descriptors
from lanner.sim.fast import check_device_bytes
from lanner.sim.usb_backend import SimulatedBackend, descriptor_fields
from lanner.sim.usb_host import (CONFIGURATION, DEVICE, DEVICE_QUALIFIER, STRING,
                                 DescriptorMismatch, UsbError, USBPacketID, data, enumerate_device,
                                 parse, simulate, token)

# The top's build for every case here: small frames keep Amaranth's simulator fast.
BUILD = Build(max_width=16, max_height=8, max_roi=8, max_window=3)
USB_BOARDS = [name for name, target in TARGETS.items() if target.usb is not None]


def design(board, **kwargs):
    """The board's USB device around the small top, on a UTMI bus; ``(design, bus)``."""
    bus = UTMI.create(path=("utmi",))
    return TARGETS[board].usb_device(bus, Top(BUILD), **kwargs), bus


def run(board, scenario, tmp_path=None, **kwargs):
    dut, bus = design(board)
    return simulate(dut, bus, scenario, waveform=tmp_path and tmp_path / "usb.vcd", **kwargs)


def frames(seed, count):
    """Small BGR frames with a dark target moving across a bright sky."""
    rng = np.random.default_rng(seed)
    shots = []
    for n in range(count):
        frame = rng.integers(150, 170, (8, 16, 3), dtype=np.uint8)
        frame[3:5, 5 + n:8 + n] = 40
        shots.append(frame)
    return shots


def session(seed, count=3, seq=0):
    """What the host's session sends: INFO, the build's configuration and ``count`` frame
    packets, numbered from ``seq``."""
    return info_packet(seq) + config_packet(BUILD.config, seq + 1) + b"".join(
        frame_packet(frame, seq + 2 + n) for n, frame in enumerate(frames(seed, count)))


def bulk_endpoints(enumeration):
    """``(OUT address, IN address, max packet)`` of the device's bulk pair."""
    out_ep = next(a for a in enumeration.endpoints if not a & 0x80)
    in_ep = next(a for a in enumeration.endpoints if a & 0x80)
    return out_ep, in_ep, enumeration.endpoints[out_ep]


def same_records(expected):
    """The check of the record bytes a scenario reads from bulk IN: ``expected``'s, or a
    :class:`~lanner.sim.frames.FrameMismatch` naming the first record, frame and field that
    differ."""
    return lambda got: check_device_bytes(expected, got)


# --- packets -------------------------------------------------------------------------------------

def crc(bits, width, poly, value):
    """A reflected CRC over ``bits`` (least significant first), bit by bit: the oracle."""
    for bit in bits:
        value = (value >> 1) ^ (poly if (value ^ bit) & 1 else 0)
    return value ^ ((1 << width) - 1)


@pytest.mark.parametrize("pid, address, endpoint", [
    (USBPacketID.SETUP, 0, 0), (USBPacketID.IN, 5, 1), (USBPacketID.OUT, 127, 15),
    (USBPacketID.PING, 5, 1)])
def test_token_crc5(pid, address, endpoint):
    packet = token(pid, address, endpoint)
    field = address | endpoint << 7
    assert packet[0] == pid | (pid ^ 0xF) << 4
    assert int.from_bytes(packet[1:], "little") == \
        field | crc([field >> n & 1 for n in range(11)], 5, 0x14, 0x1F) << 11
    assert token(USBPacketID.SETUP, 0, 0) == bytes([0x2D, 0x00, 0x10])     # as on the wire


@pytest.mark.parametrize("payload", [b"", b"123456789", bytes(range(256)) * 2])
def test_data_crc16_and_parse(payload):
    packet = data(USBPacketID.DATA1, payload)
    bits = [byte >> n & 1 for byte in payload for n in range(8)]
    assert packet == bytes([0x4B]) + payload + crc(bits, 16, 0xA001, 0xFFFF).to_bytes(2, "little")
    assert parse(packet, "test") == (USBPacketID.DATA1, payload)
    with pytest.raises(UsbError, match="test: DATA1 packet of .* fails its CRC16"):
        parse(packet[:-1] + bytes([packet[-1] ^ 1]), "test")
    assert data(USBPacketID.DATA0, b"123456789")[-2:] == bytes([0xC8, 0xB4])   # CRC-16/USB check


# --- enumeration ---------------------------------------------------------------------------------

def check_against_pyusb(enumeration):
    """The gateware's descriptors are what pyusb reads from the simulated backend of the pyusb
    tests (``tests/test_usb.py``), field by field and string by string."""
    device = usb.core.find(idVendor=VID, idProduct=PID, backend=SimulatedBackend(Device(BUILD)))
    served = {(reply.kind, reply.number): reply.data for reply in enumeration.replies}  # the last
    parts = [served[DEVICE, 0]]
    configuration, offset = served[CONFIGURATION, 0], 0
    while offset < len(configuration):
        parts.append(configuration[offset:offset + configuration[offset]])
        offset += configuration[offset]
    # pyusb's objects in the order their descriptors come in the configuration.
    seen = [device, device[0]]
    for interface in device[0]:
        seen += [interface, *interface]
    assert len(parts) == len(seen)
    for part, pyusb in zip(parts, seen):
        fields = descriptor_fields(part)
        assert fields == {name: getattr(pyusb, name) for name in fields}
    languages = served[STRING, 0]
    assert struct.unpack(f"<{len(languages) // 2 - 1}H", languages[2:]) == \
        tuple(usb.util.get_langids(device))
    for number in (device.iManufacturer, device.iProduct, device.iSerialNumber):
        assert served[STRING, number][2:].decode("utf-16-le") == usb.util.get_string(device, number)
    assert served[DEVICE_QUALIFIER, 0] == bytes(usb.control.get_descriptor(device, 10,
                                                                             DEVICE_QUALIFIER, 0))


@pytest.mark.parametrize("board", USB_BOARDS)
def test_enumeration_serves_the_descriptors(board, tmp_path):
    enumeration = run(board, lambda host: enumerate_device(host, expect=descriptors()), tmp_path)
    assert [reply.request for reply in enumeration.replies] == [
        "GET_DESCRIPTOR(device, 8 bytes)", "GET_DESCRIPTOR(device, 18 bytes)",
        "GET_DESCRIPTOR(configuration, 9 bytes)", "GET_DESCRIPTOR(configuration, 32 bytes)",
        "GET_DESCRIPTOR(string 0, 255 bytes)", "GET_DESCRIPTOR(string 1, 255 bytes)",
        "GET_DESCRIPTOR(string 2, 255 bytes)", "GET_DESCRIPTOR(string 3, 255 bytes)",
        "GET_DESCRIPTOR(device qualifier, 10 bytes)"]
    check_against_pyusb(enumeration)
    assert enumeration.configuration == 1
    assert enumeration.endpoints == {0x01: 512, 0x81: 512}


def test_a_wrong_descriptor_byte_is_named():
    # The gateware serves a collection with bDeviceClass changed: the host's check names the
    # first request that returns it and the byte.
    collection = descriptors()
    raw = bytearray(collection.get_descriptor_bytes(DEVICE))
    raw[4] = 0xEF
    collection.add_descriptor(bytes(raw), descriptor_type=DEVICE)
    dut, bus = design("cynthion", collection=collection)
    with pytest.raises(DescriptorMismatch, match=r"^GET_DESCRIPTOR\(device, 8 bytes\): byte 4: "
                                                 r"expected 0x00, got 0xef$"):
        simulate(dut, bus, lambda host: enumerate_device(host, expect=descriptors()))


# --- bulk ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("board", USB_BOARDS)
def test_bulk_session_gives_the_golden_records(board, tmp_path):
    data = session(seed=1)
    assert len(data) > 512 and len(data) % 512          # full packets, the last one short
    expected = Device(BUILD).feed(data)

    async def scenario(host):
        out_ep, in_ep, max_packet = bulk_endpoints(await enumerate_device(host))
        return await host.exchange(out_ep, data, in_ep, len(expected), max_packet)

    run(board, scenario, tmp_path, check=same_records(expected))


def packets(data, size):
    return [data[n:n + size] for n in range(0, len(data), size)]


async def first_in_packet(host, in_ep, *, ack=True):
    """Ask IN ``in_ep`` until it sends data: ``(pid, payload)``."""
    while True:
        pid, payload = await host.in_(in_ep & 0x7F, ack=ack)
        if pid in (USBPacketID.DATA0, USBPacketID.DATA1):
            return pid, payload
        assert pid == USBPacketID.NAK, f"IN 0x{in_ep:02x}: {pid}"
        await host.idle(64)


@pytest.mark.parametrize("board", USB_BOARDS)
def test_toggles_survive_lost_acks_and_clear_halt(board, tmp_path):
    data = session(seed=2, count=4)
    expected = Device(BUILD).feed(data)

    async def scenario(host):
        out_ep, in_ep, size = bulk_endpoints(await enumerate_device(host))
        first, *rest = packets(data, size)
        # The device's ACK of the first OUT packet is lost: the host sends it again, DATA0
        # again, and the device must acknowledge the repeat and drop it.
        for _ in range(2):
            assert await host.out(out_ep, first, 0) == USBPacketID.ACK
        host.toggles[out_ep] = 1
        # The host's ACK of the first IN packet is lost: the device sends the same again.
        pid, payload = await first_in_packet(host, in_ep, ack=False)
        assert pid == USBPacketID.DATA0
        assert await host.in_(in_ep & 0x7F) == (pid, payload)
        host.toggles[in_ep] = 1
        # Both toggles at DATA1; CLEAR_FEATURE(ENDPOINT_HALT) restarts them at DATA0.
        await host.clear_halt(out_ep)
        await host.clear_halt(in_ep)
        got = payload + await host.exchange(out_ep, b"".join(rest), in_ep,
                                            len(expected) - len(payload), size)
        assert host.duplicates == 0
        return got

    run(board, scenario, tmp_path, check=same_records(expected))


@pytest.mark.parametrize("board", USB_BOARDS)
def test_corrupted_packets_are_ignored_and_setup_aborts_a_data_stage(board, tmp_path):
    data = session(seed=3)
    expected = Device(BUILD).feed(data)
    product = descriptors().get_descriptor_bytes(STRING, 2)
    device = descriptors().get_descriptor_bytes(DEVICE)

    async def scenario(host):
        out_ep, in_ep, size = bulk_endpoints(await enumerate_device(host))
        first, *rest = packets(data, size)
        # A token or a data packet failing its CRC gets no answer, and its data is not taken.
        for corrupt in ("token", "data"):
            assert await host.out(out_ep, first, 0, corrupt=corrupt) is None
            assert await host.setup(bytes(8), corrupt=corrupt) is None
        assert await host.in_(in_ep & 0x7F, corrupt="token") == (None, b"")
        assert await host.out(out_ep, first, 0) == USBPacketID.ACK
        host.toggles[out_ep] = 1
        # A SETUP in the middle of a data stage starts the new request.
        assert await host.setup(struct.pack("<BBHHH", 0x80, 6, STRING << 8 | 2, 0x0409, 255)) \
            == USBPacketID.ACK
        pid, payload = await host.in_(0)
        assert (pid, payload) == (USBPacketID.DATA1, product[:64])
        assert await host.get_descriptor(DEVICE, 0, 18) == device
        return await host.exchange(out_ep, b"".join(rest), in_ep, len(expected), size)

    run(board, scenario, tmp_path, check=same_records(expected))


@pytest.mark.parametrize("board", USB_BOARDS)
# The bus reset's case is slow (a reset and a second enumeration); it starts the data path over
# by the same signal as SET_CONFIGURATION, and the slow case at LUNA's timing resets between
# sessions too.
@pytest.mark.parametrize("how", ["set_configuration",
                                 pytest.param("bus_reset", marks=pytest.mark.slow)])
def test_a_new_session_after_an_abandoned_one(board, how, tmp_path):
    # A host abandons a session halfway (a killed `lanner run`, a reset port), with both toggles
    # at DATA1, records unread and a frame cut short. The next session, after SET_CONFIGURATION
    # (libusb sets it when a program opens the device) or a bus reset and a new enumeration, gets
    # the records of a device fresh from power-on.
    abandoned = session(seed=4, count=2)
    data = session(seed=5, count=2, seq=7)
    expected = Device(BUILD).feed(data)

    async def scenario(host):
        enumeration = await enumerate_device(host)
        out_ep, in_ep, size = bulk_endpoints(enumeration)
        assert await host.exchange(out_ep, abandoned[:size], in_ep, 1, size)
        if how == "bus_reset":
            await enumerate_device(host)
        else:
            await host.set_configuration(enumeration.configuration, enumeration.endpoints)
        return await host.exchange(out_ep, data, in_ep, len(expected), size)

    run(board, scenario, tmp_path, check=same_records(expected))


# The boards' own buffers with -m slow: the Cynthion's (the ECPIX-5's 128 KB would take ten
# minutes of simulation to fill; it NAKs by the same logic as at 1 KB).
@pytest.mark.parametrize("board, rx_depth", [(board, 1024) for board in USB_BOARDS] + [
    pytest.param("cynthion", None, marks=pytest.mark.slow)])
def test_a_full_out_buffer_naks_until_the_host_reads(board, rx_depth, tmp_path):
    # The host writes and does not read: the records back up into the IN endpoint, the top
    # stops taking bytes, the OUT buffers fill and the endpoint NAKs; the host PINGs, then reads,
    # and every packet arrives once, in order (the board's own 16 KB buffer with -m slow).
    usb = {"rx_depth": RX_DEPTH, "rx_more": RX_MORE, **TARGETS[board].usb}
    depth = rx_depth or usb["rx_depth"] + usb["rx_more"]
    frame_bytes = len(frame_packet(frames(0, 1)[0], 0))
    data = session(seed=6, count=(depth + 2 * 512 + 1500) // frame_bytes + 3)
    expected = Device(BUILD).feed(data)

    async def scenario(host):
        out_ep, in_ep, size = bulk_endpoints(await enumerate_device(host))
        waiting = packets(data, size)
        while await host.send_packet(out_ep, waiting[0]):
            waiting.pop(0)
            assert waiting, "the device took the whole session without a NAK"
        for _ in range(3):
            await host.idle(1000)
            assert not await host.send_packet(out_ep, waiting[0])       # PING: still full
        got = await host.exchange(out_ep, b"".join(waiting), in_ep, len(expected), size)
        assert host.out_naks >= 4 and host.duplicates == 0
        return got

    kwargs = {} if rx_depth is None else {"rx_depth": rx_depth, "rx_more": 0}
    dut, bus = design(board, **kwargs)
    simulate(dut, bus, scenario, waveform=tmp_path / "usb.vcd", check=same_records(expected))


@pytest.mark.slow
@pytest.mark.parametrize("board", ["cynthion"])    # one device definition: the board's PHY aside
def test_at_luna_s_own_reset_timing(board, tmp_path):
    # LUNA's reset timers at full length (a 2 ms chirp, 3 ms of idle before a high-speed reset
    # is seen) and the hub's 40 µs chirps: enumeration, a session, a bus reset and another.
    first, second = session(seed=7), session(seed=8, seq=5)
    expected = Device(BUILD).feed(first), Device(BUILD).feed(second)

    async def scenario(host):
        out_ep, in_ep, size = bulk_endpoints(await enumerate_device(host, expect=descriptors()))
        got = [await host.exchange(out_ep, first, in_ep, len(expected[0]), size)]
        await enumerate_device(host)
        got.append(await host.exchange(out_ep, second, in_ep, len(expected[1]), size))
        return got

    def check(got):
        for want, have in zip(expected, got):
            check_device_bytes(want, have)

    run(board, scenario, tmp_path, reset_scale=1, check=check)
