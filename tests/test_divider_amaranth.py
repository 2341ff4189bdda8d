# amaranth: UnusedElaboratable=no
"""The controller's restoring divider against Python's integer division in Amaranth's simulator: random
widths, the extremes, a zero denominator."""

import random

import pytest

from lanner.rtl.divider import Divider
from lanner.sim.amaranth_stream import run_simulation
from lanner.sim.testbench.divider import WIDTHS, divisions, quotient


@pytest.mark.parametrize("numerator_bits, denominator_bits", WIDTHS)
def test_divider_amaranth(numerator_bits, denominator_bits):
    dut = Divider(numerator_bits, denominator_bits)
    pairs = divisions(random.Random(1), numerator_bits, denominator_bits, 200)
    got = []

    async def bench(ctx):
        for num, den in pairs:
            ctx.set(dut.numerator, num)
            ctx.set(dut.denominator, den)
            ctx.set(dut.start, 1)
            await ctx.tick()
            ctx.set(dut.start, 0)
            await ctx.tick().until(~dut.busy)
            got.append(ctx.get(dut.quotient))

    run_simulation(dut, bench)
    for n, ((num, den), have) in enumerate(zip(pairs, got)):
        want = quotient(num, den, numerator_bits)
        assert have == want, f"division {n} ({num} / {den}): expected {want}, got {have}"


def test_divider_rejects_bad_widths():
    with pytest.raises(ValueError, match="numerator_bits must be a positive integer, not 0"):
        Divider(0, 4)
