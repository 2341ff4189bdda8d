"""Comparisons with a constant as logic agree with Amaranth's comparison operators everywhere."""

import pytest
from amaranth.hdl import Module, Signal, signed, unsigned
from lanner.rtl.compare import at_least, at_most, greater_than, less_than
from lanner.sim.amaranth_stream import run_simulation


@pytest.mark.parametrize("shape", [unsigned(5), signed(5), unsigned(1), signed(2)])
def test_compare_with_constants_matches_the_operators(shape):
    value = Signal(shape)
    low, high = (-(1 << (shape.width - 1)), 1 << (shape.width - 1)) if shape.signed \
        else (0, 1 << shape.width)
    constants = range(low - 2, high + 2)
    checks = [(f(value, n), op, n) for n in constants for f, op in (
        (less_than, lambda v, n: v < n), (at_most, lambda v, n: v <= n),
        (greater_than, lambda v, n: v > n), (at_least, lambda v, n: v >= n))]
    wrong = []

    async def bench(ctx):
        for v in range(low, high):
            ctx.set(value, v)
            for expression, op, n in checks:
                if ctx.get(expression) != op(v, n):
                    wrong.append((v, n))

    run_simulation(Module(), bench, clocks={})      # expressions only: no design of their own
    assert wrong == []


@pytest.mark.parametrize("constant", [1.0, True, Signal(4)])
def test_constant_must_be_an_integer(constant):
    with pytest.raises(TypeError, match="Constant must be an integer, not"):
        less_than(Signal(4), constant)
