# amaranth: UnusedElaboratable=no
"""The serial link of the 85F comparison build in Amaranth's simulator: bytes through a
transmitter and a receiver wired together, under random gaps; a bad stop bit; parameters."""

import random

import pytest
from amaranth.hdl import Module
from amaranth.lib import fifo, wiring
from amaranth.sim import Simulator

from lanner.rtl.uart import UartRx, UartTx
from lanner.sim.amaranth_stream import receive, send


def loopback(divisor, payload, seed, gaps):
    m = Module()
    m.submodules.tx = tx = UartTx(divisor)
    m.submodules.rx = rx = UartRx(divisor)
    # The receiver cannot wait, so a FIFO takes its bytes, as on the board.
    m.submodules.queue = queue = fifo.SyncFIFOBuffered(width=8, depth=len(payload) + 1)
    m.d.comb += rx.rx.eq(tx.tx)
    wiring.connect(m, rx.o, queue.w_stream)
    rng = random.Random(seed)
    got = []

    async def sender(ctx):
        await send(ctx, tx.i, 8, payload, rng, gaps[0])

    async def receiver(ctx):
        got.extend(await receive(ctx, queue.r_stream, 8, len(payload), rng, gaps[1],
                                 idle_limit=40 * divisor))
        assert not ctx.get(rx.overrun) and not ctx.get(rx.framing)

    sim = Simulator(m)
    sim.add_clock(1e-6)
    sim.add_testbench(sender)
    sim.add_testbench(receiver)
    sim.run()
    return got


@pytest.mark.parametrize("divisor", [4, 25])
@pytest.mark.parametrize("seed", [1, 2])
def test_bytes_cross_the_line(divisor, seed):
    payload = [0x00, 0xFF, 0x55, 0xAA, 0x01, 0x80] + random.Random(seed).choices(range(256), k=20)
    assert loopback(divisor, payload, seed, (0.5, 0.3)) == payload


def test_bad_stop_bit_drops_the_byte():
    divisor = 4
    dut = UartRx(divisor)
    # Start bit, 0xA5 LSB first, a low stop bit; then a good frame of 0x3C.
    bad = [0] + [(0xA5 >> n) & 1 for n in range(8)] + [0]
    good = [1, 1] + [0] + [(0x3C >> n) & 1 for n in range(8)] + [1, 1]
    seen = []

    async def line(ctx):
        ctx.set(dut.o.ready, 1)
        for bit in [1, 1] + bad + good:
            ctx.set(dut.rx, bit)
            for _ in range(divisor):
                await ctx.tick()
                if ctx.get(dut.o.valid):
                    seen.append(ctx.get(dut.o.payload))
        for _ in range(4 * divisor):
            await ctx.tick()
        assert ctx.get(dut.framing)

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(line)
    sim.run()
    assert seen == [0x3C]


@pytest.mark.parametrize("divisor", [0, 3, 2.5])
def test_divisor_checked(divisor):
    with pytest.raises((TypeError, ValueError), match="divisor must be"):
        UartTx(divisor)
