"""The USB device's data path in Amaranth's simulator: host bytes cross from LUNA's ``usb``
domain through the AsyncFIFOs into a small top in a clock of another frequency, and its records
come back equal to the golden device's, under random gaps on both sides."""

import random

import numpy as np
import pytest

from lanner.golden.build import Build
from lanner.golden.protocol import (decode_record, encode_record, frame_packet, info_packet,
                                    record, reset_packet, split_records)
from lanner.golden.top import Device
from lanner.rtl.top import Top
from lanner.rtl.usb import UsbBridge
from lanner.sim.amaranth_stream import receive, run_simulation, send, waveform_on_failure
from lanner.sim.fast import check_device_bytes
from mismatch import fails_at

BUILD = Build(max_width=16, max_height=8, max_roi=8, max_window=3)


def stream_bytes(seed, count=2):
    """INFO, ``count`` frames with a target, RESET."""
    rng = np.random.default_rng(seed)
    frames = []
    for n in range(count):
        frame = rng.integers(150, 170, (8, 16), dtype=np.uint8)
        frame[3:5, 5 + n:8 + n] = 40                       # a dark target
        frames.append(frame_packet(frame, n))
    return info_packet(9) + b"".join(frames) + reset_packet(2)


def simulate(dut, usb_mhz, sync_mhz, host_out, host_in, vcd):
    """Run the bridge with its two clocks until ``host_in`` is done."""
    run_simulation(dut, host_in, background=[host_out],
                   clocks={"usb": 1e-6 / usb_mhz, "sync": 1e-6 / sync_mhz}, vcd=vcd)


def check(expected, run, tmp_path):
    """``run(vcd)``'s record bytes against ``expected``, record by record; a waveform on a
    mismatch."""
    waveform_on_failure(run, tmp_path / "bridge.vcd",
                        check=lambda got: check_device_bytes(expected, got))


def crossing(data, seed, usb_mhz, sync_mhz):
    """``run(vcd)``: ``data`` through a bridge and back, the records' bytes."""
    count = len(Device(BUILD).feed(data))

    def run(vcd):
        dut = UsbBridge(Top(BUILD), rx_depth=64, rx_more=24, tx_depth=16)
        rng = random.Random(seed)
        got = []

        async def host_out(ctx):
            await send(ctx, dut.rx, 8, list(data), rng, 0.3, domain="usb")

        async def host_in(ctx):
            got.extend(await receive(ctx, dut.tx, 8, count, random.Random(seed + 1), 0.3,
                                     idle_limit=20_000, domain="usb"))
            assert ctx.get(dut.idle), "the bridge is not idle after the last record"

        simulate(dut, usb_mhz, sync_mhz, host_out, host_in, vcd)
        return bytes(got)
    return run


@pytest.mark.parametrize("seed, usb_mhz, sync_mhz", [(1, 60, 47), (2, 60, 75)])
def test_bridge_crosses_clocks(seed, usb_mhz, sync_mhz, tmp_path):
    data = stream_bytes(seed)
    check(Device(BUILD).feed(data), crossing(data, seed, usb_mhz, sync_mhz), tmp_path)


def test_bridge_wrong_expectation_fails(tmp_path):
    data = stream_bytes(1, count=1)
    records, _ = split_records(Device(BUILD).feed(data))
    kind, seq, payload = records[1]
    result = decode_record(payload)
    records[1] = kind, seq, encode_record(result._replace(sky=result.sky + 1))
    wrong = b"".join(record(*r) for r in records)
    with fails_at(r"record 1 \(packet 0\), frame 0, field sky: expected \d+, got \d+",
                  tmp_path / "bridge.vcd"):
        check(wrong, crossing(data, 1, 60, 47), tmp_path)


@pytest.mark.parametrize("seed, usb_mhz, sync_mhz", [(3, 60, 47), (4, 60, 240)])
def test_bridge_restart_drops_what_is_in_flight(seed, usb_mhz, sync_mhz, tmp_path):
    # Half a session in flight (a frame cut short in rx, a record stuck in tx), then a restart:
    # the next session's records are those of a device fresh from power-on. The INFO record
    # fills tx and stops the top, so what follows it must fit in rx: 54 bytes of a frame.
    abandoned, data = stream_bytes(seed)[:80], stream_bytes(seed + 10)
    expected = Device(BUILD).feed(data)

    def run(vcd):
        dut = UsbBridge(Top(BUILD), rx_depth=64, tx_depth=16)
        rng = random.Random(seed)
        restarted, got = [], []

        async def host_out(ctx):
            await send(ctx, dut.rx, 8, list(abandoned), rng, 0.3, domain="usb")
            await ctx.tick("usb").repeat(2000)
            ctx.set(dut.restart, 1)
            await ctx.tick("usb")
            ctx.set(dut.restart, 0)
            restarted.append(True)
            await send(ctx, dut.rx, 8, list(data), rng, 0.3, domain="usb")

        async def host_in(ctx):
            await ctx.tick("usb").until(dut.restart)
            got.extend(await receive(ctx, dut.tx, 8, len(expected), random.Random(seed + 1),
                                     0.3, idle_limit=20_000, domain="usb"))

        simulate(dut, usb_mhz, sync_mhz, host_out, host_in, vcd)
        assert restarted, "the host never restarted the bridge"
        return bytes(got)

    check(expected, run, tmp_path)
