"""N-of-M track confirmation, the twin of :class:`lanner.golden.confirm.Confirmation`.

The history of measurements (``MAX_M`` bits) and whether the track is confirmed, in two
registers; a frame's verdict is worked out from them and the frame's inputs, and its changes
are taken only when the frame is over (``step``), so a frame that is dropped leaves no trace
(``docs/top.md``).
"""

from amaranth.hdl import *
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from ..golden.confirm import MAX_M

__all__ = ["Confirmation"]


class Confirmation(wiring.Component):
    """A track is confirmed once ``n`` of the last ``m`` frames (this one included) had a
    measurement, and stays confirmed until the filter loses it.

    ``n`` and ``m`` have the width of their configuration fields; the decoder accepts only
    ``1 <= n <= m <= MAX_M`` (``docs/protocol.md``). Reset (``ResetInserter``) restarts it.

    Members
    -------
    n : ``In(8)``
    m : ``In(8)``
    measured : ``In(1)``
        The frame had a measurement.
    tracking : ``In(1)``
        The filter holds a track after the frame (tracking or coasting).
    detected : ``Out(1)``
        The frame is a detection: measured, of a confirmed track.
    step : ``In(1)``
        Pulse: the frame is over, its history and confirmation stand.
    """

    def __init__(self):
        super().__init__({
            "n": In(8), "m": In(8), "measured": In(1), "tracking": In(1),
            "detected": Out(1), "step": In(1),
        })

    def elaborate(self, platform):
        m = Module()
        history = Signal(MAX_M)
        confirmed = Signal()
        mask = (C(1, MAX_M + 1) << self.m) - 1
        new_history = ((history << 1) | self.measured) & mask
        ones = sum(new_history[n] for n in range(MAX_M))
        new_confirmed = self.tracking & (confirmed | (ones >= self.n))
        m.d.comb += self.detected.eq(self.measured & new_confirmed)
        with m.If(self.step):
            m.d.sync += [confirmed.eq(new_confirmed), history.eq(new_history)]
        return m
