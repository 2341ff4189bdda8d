"""The USB device's data path in Amaranth's simulator: host bytes cross from LUNA's ``usb``
domain through the AsyncFIFOs into a small top in a clock of another frequency, and its records
come back equal to the golden device's, under random gaps on both sides."""

import random

import numpy as np
import pytest

from lanner.golden.build import Build
from lanner.golden.protocol import frame_packet, info_packet, reset_packet
from lanner.golden.top import Device
from lanner.rtl.top import Top
from lanner.rtl.usb import UsbBridge
from lanner.sim.amaranth_stream import receive, run_simulation, send

BUILD = Build(max_width=16, max_height=8, max_roi=8, max_window=3)


def stream_bytes(seed):
    rng = np.random.default_rng(seed)
    frames = []
    for n in range(2):
        frame = rng.integers(150, 170, (8, 16), dtype=np.uint8)
        frame[3:5, 5 + n:8 + n] = 40                       # a dark target
        frames.append(frame_packet(frame, n))
    return info_packet(9) + b"".join(frames) + reset_packet(2)


def simulate(dut, usb_mhz, sync_mhz, host_out, host_in):
    """Run the bridge with its two clocks until ``host_in`` is done."""
    run_simulation(dut, host_in, background=[host_out],
                   clocks={"usb": 1e-6 / usb_mhz, "sync": 1e-6 / sync_mhz})


@pytest.mark.parametrize("seed, usb_mhz, sync_mhz", [(1, 60, 47), (2, 60, 75)])
def test_bridge_crosses_clocks(seed, usb_mhz, sync_mhz):
    data = stream_bytes(seed)
    expected = Device(BUILD).feed(data)
    dut = UsbBridge(Top(BUILD), rx_depth=64, rx_more=24, tx_depth=16)
    rng = random.Random(seed)
    got = []

    async def host_out(ctx):
        await send(ctx, dut.rx, 8, list(data), rng, 0.3, domain="usb")

    async def host_in(ctx):
        got.extend(await receive(ctx, dut.tx, 8, len(expected), random.Random(seed + 1), 0.3,
                                 idle_limit=20_000, domain="usb"))
        assert ctx.get(dut.idle)

    simulate(dut, usb_mhz, sync_mhz, host_out, host_in)
    assert bytes(got) == expected


@pytest.mark.parametrize("seed, usb_mhz, sync_mhz", [(3, 60, 47), (4, 60, 240)])
def test_bridge_restart_drops_what_is_in_flight(seed, usb_mhz, sync_mhz):
    # Half a session in flight (a frame cut short in rx, a record stuck in tx), then a restart:
    # the next session's records are those of a device fresh from power-on. The INFO record
    # fills tx and stops the top, so what follows it must fit in rx: 54 bytes of a frame.
    abandoned, data = stream_bytes(seed)[:80], stream_bytes(seed + 10)
    expected = Device(BUILD).feed(data)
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
        got.extend(await receive(ctx, dut.tx, 8, len(expected), random.Random(seed + 1), 0.3,
                                 idle_limit=20_000, domain="usb"))

    simulate(dut, usb_mhz, sync_mhz, host_out, host_in)
    assert restarted and bytes(got) == expected
