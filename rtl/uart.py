"""An 8N1 serial link for boards without a high-speed USB PHY (the ECP5 85F comparison build).

:class:`UartRx` and :class:`UartTx` carry bytes between a pin and ``amaranth.lib.stream``; one
bit lasts ``divisor`` clock cycles. The receive pin is asynchronous: it passes an
``FFSynchronizer`` first. A serial line cannot wait: the caller puts a FIFO behind the
receiver, and the receiver flags the bytes it had to drop.
"""

from amaranth.hdl import *
from amaranth.lib import stream, wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out

from .window import check_positive

__all__ = ["UartRx", "UartTx"]


def _check_divisor(divisor):
    check_positive(divisor, "divisor")
    if divisor < 4:
        raise ValueError(f"divisor must be at least 4 clock cycles per bit, not {divisor}")
    return divisor


class UartRx(wiring.Component):
    """Serial bytes in, sampled in the middle of each bit.

    Members
    -------
    rx : ``In(1)``
        The line (idle high), asynchronous.
    o : ``Out(stream.Signature(8))``
        Received bytes, each held until taken.
    overrun : ``Out(1)``
        Sticky: a byte came while the previous one was not taken, and replaced it.
    framing : ``Out(1)``
        Sticky: a stop bit was low (the byte is dropped).
    """

    def __init__(self, divisor):
        self._divisor = _check_divisor(divisor)
        super().__init__({"rx": In(1, init=1), "o": Out(stream.Signature(8)),
                          "overrun": Out(1), "framing": Out(1)})

    def elaborate(self, platform):
        m = Module()
        line = Signal(init=1)
        m.submodules.sync_rx = FFSynchronizer(self.rx, line, init=1)
        timer = Signal(range(self._divisor))
        bits = Signal(range(10))
        shift = Signal(8)
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.FSM():
            with m.State("IDLE"):
                with m.If(~line):
                    m.d.sync += [timer.eq(self._divisor // 2), bits.eq(0)]
                    m.next = "BIT"
            with m.State("BIT"):
                with m.If(timer != 0):
                    m.d.sync += timer.eq(timer - 1)
                with m.Else():
                    m.d.sync += [timer.eq(self._divisor - 1), bits.eq(bits + 1)]
                    with m.If(bits == 0):
                        with m.If(line):        # a glitch, not a start bit
                            m.next = "IDLE"
                    with m.Elif(bits < 9):
                        m.d.sync += shift.eq(Cat(shift[1:], line))
                    with m.Else():
                        with m.If(~line):
                            m.d.sync += self.framing.eq(1)
                        with m.Else():
                            m.d.sync += [self.o.payload.eq(shift), self.o.valid.eq(1)]
                            with m.If(self.o.valid & ~self.o.ready):
                                m.d.sync += self.overrun.eq(1)
                        m.next = "IDLE"
        return m


class UartTx(wiring.Component):
    """Bytes out on a serial line: start bit, 8 data bits (LSB first), stop bit.

    Members
    -------
    i : ``In(stream.Signature(8))``
    tx : ``Out(1)``
        The line (idle high).
    """

    def __init__(self, divisor):
        self._divisor = _check_divisor(divisor)
        super().__init__({"i": In(stream.Signature(8)), "tx": Out(1, init=1)})

    def elaborate(self, platform):
        m = Module()
        timer = Signal(range(self._divisor))
        shift = Signal(10, init=1)          # stop, data, start: shifted out from bit 0
        left = Signal(range(11))
        m.d.comb += [self.tx.eq(shift[0]), self.i.ready.eq(left == 0)]
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [shift.eq(Cat(C(0, 1), self.i.payload, C(1, 1))), left.eq(10),
                         timer.eq(self._divisor - 1)]
        with m.Elif(left != 0):
            with m.If(timer != 0):
                m.d.sync += timer.eq(timer - 1)
            with m.Else():
                m.d.sync += [shift.eq(Cat(shift[1:], C(1, 1))), left.eq(left - 1),
                             timer.eq(self._divisor - 1)]
        return m
