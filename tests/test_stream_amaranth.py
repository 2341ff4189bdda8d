"""The stream plumbing of the top in Amaranth's simulator: the pipeline register keeps every
beat in order under random gaps on both sides and runs at one beat per cycle."""

import random

import pytest
from amaranth.sim import Simulator

from lanner.rtl.stream import Register, pixel_layout
from lanner.sim.amaranth_stream import run_stream_kernel

LAYOUT = pixel_layout(8)


def beats(count, seed):
    rng = random.Random(seed)
    return [{"data": [rng.randrange(256)], "sof": rng.random() < 0.1, "eol": rng.random() < 0.2,
             "eof": 0} for _ in range(count)]


@pytest.mark.parametrize("seed, gaps", [(1, (0.0, 0.0)), (2, (0.5, 0.0)), (3, (0.0, 0.5)),
                                        (4, (0.3, 0.6))])
def test_register_keeps_every_beat(seed, gaps):
    sent = beats(200, seed)
    got = run_stream_kernel(lambda: Register(LAYOUT), sent, in_layout=LAYOUT, out_layout=LAYOUT,
                            count=len(sent), seed=seed, gaps=gaps)
    assert got == sent


def test_register_takes_a_beat_per_cycle():
    dut = Register(LAYOUT)
    cycles = []

    async def bench(ctx):
        ctx.set(dut.i.valid, 1)
        ctx.set(dut.o.ready, 1)
        moved = 0
        for cycle in range(100):
            _, _, taken = await ctx.tick().sample(dut.i.ready)
            moved += taken
        cycles.append(moved)

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert cycles[0] >= 98
