"""Unsigned restoring division, one quotient bit per cycle: the divider of the per-frame
controller (:class:`lanner.rtl.system.System`).

Its twin is Python's ``//`` (``lanner.sim.testbench.divider.quotient``: all ones for a zero
denominator). The controller rounds half up as ``golden.system._round_div`` does, by what it
divides: ``(2·a + b) // (2·b)`` (``docs/top.md``).
"""

from amaranth.hdl import *
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from .window import check_positive

__all__ = ["Divider"]


class Divider(wiring.Component):
    """Unsigned restoring division, one quotient bit per cycle.

    Parameters
    ----------
    numerator_bits, denominator_bits : int
        Widths of the operands.

    Members
    -------
    start : ``In(1)``
        Pulse: divide ``numerator`` by ``denominator`` (sampled now).
    numerator : ``In(numerator_bits)``
    denominator : ``In(denominator_bits)``
    busy : ``Out(1)``
    quotient : ``Out(numerator_bits)``
        Valid once ``busy`` falls.
    """

    def __init__(self, numerator_bits, denominator_bits):
        self._n = check_positive(numerator_bits, "numerator_bits")
        self._d = check_positive(denominator_bits, "denominator_bits")
        super().__init__({
            "start": In(1), "numerator": In(self._n), "denominator": In(self._d),
            "busy": Out(1), "quotient": Out(self._n),
        })

    def elaborate(self, platform):
        m = Module()
        remainder = Signal(self._d + 1)
        divisor = Signal(self._d)
        left = Signal(range(self._n + 1))
        shifted = Cat(self.quotient[-1], remainder)
        fits = shifted >= divisor
        m.d.comb += self.busy.eq(left != 0)
        with m.If(self.start):
            m.d.sync += [remainder.eq(0), divisor.eq(self.denominator),
                         self.quotient.eq(self.numerator), left.eq(self._n)]
        with m.Elif(self.busy):
            m.d.sync += [remainder.eq(Mux(fits, shifted - divisor, shifted)),
                         self.quotient.eq(Cat(fits, self.quotient[:-1])), left.eq(left - 1)]
        return m
