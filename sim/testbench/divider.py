"""cocotb testbench of the controller's restoring divider (:mod:`lanner.rtl.divider`) against
Python's integer division.

Configuration: ``numerator_bits``, ``denominator_bits``, ``seeds``, ``count`` (divisions per
seed), ``flip`` (a division whose quotient to expect off by one, for the must-fail test).
"""

import random

import cocotb
from cocotb.triggers import FallingEdge, RisingEdge

from lanner.sim.cocotb_stream import config, reset, start_clock

__all__ = ["WIDTHS", "divisions", "quotient"]

#: (numerator bits, denominator bits) the tests build: a small divider, one of the top's size.
WIDTHS = [(8, 4), (37, 20)]


def divisions(rng, numerator_bits, denominator_bits, count):
    """``count`` (numerator, denominator) pairs: random widths, the extremes, and a zero
    denominator now and then."""
    top_n, top_d = (1 << numerator_bits) - 1, (1 << denominator_bits) - 1
    pairs = [(0, 1), (top_n, 1), (top_n, top_d), (top_d - 1, top_d), (top_n, 0), (0, 0)]
    while len(pairs) < count:
        n = rng.randrange(1 << rng.randint(0, numerator_bits))
        d = rng.randrange(1 << rng.randint(0, denominator_bits))
        pairs.append((n, d))
    return pairs


def quotient(numerator, denominator, numerator_bits):
    """The divider's quotient: the integer quotient, all ones for a zero denominator."""
    return numerator // denominator if denominator else (1 << numerator_bits) - 1


@cocotb.test()
async def random_divisions(dut):
    """Each division started after a random pause or at once, on the cycle ``busy`` falls (as
    the top's controller chains them); its quotient read then, after exactly one cycle a bit."""
    cfg = config()
    start_clock(dut)
    bits = cfg["numerator_bits"], cfg["denominator_bits"]
    for seed in cfg["seeds"]:
        rng = random.Random(seed)
        dut.start.value = 0
        await reset(dut)
        for n, (num, den) in enumerate(divisions(rng, *bits, cfg["count"])):
            for _ in range(rng.choice([0, 0, 1, 3])):
                await RisingEdge(dut.clk)
            dut.numerator.value, dut.denominator.value, dut.start.value = num, den, 1
            await RisingEdge(dut.clk)
            dut.start.value = 0
            for cycle in range(bits[0] + 2):
                await FallingEdge(dut.clk)
                if not dut.busy.value:
                    break
            assert cycle == bits[0], f"division {n}: busy for {cycle} cycles, not {bits[0]}"
            expected = quotient(num, den, bits[0]) + (n == cfg.get("flip"))
            got = int(dut.quotient.value)
            assert got == expected, (f"seed {seed}, division {n} ({num} / {den}): expected "
                                     f"{expected}, got {got}")
