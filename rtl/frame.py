"""Where each beat sits in its frame, and the malformed-frame rules of ``docs/malformed.md``.

Every kernel that consumes a frame stream tracks the position of its beats and checks the frame
geometry with one :class:`FramePosition`, so that all of them treat malformed input the same way.

Inside the gateware top every stream is well-formed by construction (the packet decoder makes
the markers of each frame from its checked header, every later stage makes its own from those):
there the kernels are built ``well_formed=True`` and their positions leave the checks out
(``docs/malformed.md``).
"""

from amaranth.hdl import *
from amaranth.lib import enum, wiring
from amaranth.lib.wiring import In, Out

__all__ = ["FramePosition", "follow"]


class _Phase(enum.Enum, shape=2):
    IDLE = 0     # between frames, in sync: a beat without `sof` is an error
    RUN = 1      # inside a frame
    DISCARD = 2  # after an error: drop beats until the next `sof`


class FramePosition(wiring.Component):
    """Position and validity of the beats of a frame stream.

    The owner shows it each transferred beat (``beat`` with the beat's markers) and reads, in the
    same cycle, where the beat is and whether it belongs to a well-formed frame. A ``sof`` always
    starts a new frame; any other malformed beat abandons the frame until the next ``sof``.

    Parameters
    ----------
    max_beats : int
        Longest line accepted, in beats.
    max_lines : int or None
        Most lines accepted per frame, or None for no limit.
    well_formed : bool
        The stream is well-formed by construction: no checks, every beat is ``ok``, ``error``
        never pulses.

    Members
    -------
    beat : ``In(1)``
        A beat is transferred this cycle.
    sof, eol, eof : ``In(1)``
        Its markers.
    x : ``Out(range(max_beats))``
        Its column, in beats.
    y : ``Out(range(max_lines))``
        Its line (only with ``max_lines``).
    first_line : ``Out(1)``
        It is on the first line (the width is not known yet).
    last_x : ``Out(range(max_beats))``
        Column of the last beat of each line, from the first ``eol`` on.
    ok : ``Out(1)``
        It belongs to a well-formed frame so far: use it.
    done : ``Out(1)``
        It ends a well-formed frame (``ok`` and ``eof``).
    error : ``Out(1)``
        Registered pulse, one cycle per malformed event.
    """

    def __init__(self, *, max_beats, max_lines=None, well_formed=False):
        self._max_beats = max_beats
        self._max_lines = max_lines
        self._well_formed = bool(well_formed)
        members = {
            "beat": In(1), "sof": In(1), "eol": In(1), "eof": In(1),
            "x": Out(range(max_beats)),
            "first_line": Out(1),
            "last_x": Out(range(max_beats)),
            "ok": Out(1), "done": Out(1), "error": Out(1),
        }
        if max_lines is not None:
            members["y"] = Out(range(max_lines))
        super().__init__(members)

    def elaborate(self, platform):
        m = Module()
        x = Signal.like(self.x)
        first_line = Signal()
        restart = self.beat & self.sof
        cur_first = restart | first_line
        m.d.comb += [
            self.x.eq(Mux(restart, 0, x)),
            self.first_line.eq(cur_first),
        ]
        if self._max_lines is not None:
            y = Signal.like(self.y)
            m.d.comb += self.y.eq(Mux(restart, 0, y))
        if self._well_formed:
            m.d.comb += self.ok.eq(self.beat)
        else:
            self._check(m, restart, cur_first)
        m.d.comb += self.done.eq(self.ok & self.eof)

        with m.If(self.ok):
            with m.If(self.eol):
                m.d.sync += [x.eq(0), first_line.eq(0)]
                with m.If(cur_first):
                    m.d.sync += self.last_x.eq(self.x)
                if self._max_lines is not None:
                    m.d.sync += y.eq(self.y + 1)
            with m.Else():
                m.d.sync += [x.eq(self.x + 1), first_line.eq(cur_first)]
                if self._max_lines is not None:
                    m.d.sync += y.eq(self.y)
        return m

    def _check(self, m, restart, cur_first):
        """Drive ``ok`` and ``error`` by the rules of ``docs/malformed.md``."""
        phase = Signal(_Phase)
        real = restart | (self.beat & (phase == _Phase.RUN))
        stray = self.beat & ~self.sof & (phase == _Phase.IDLE)
        bad = Mux(cur_first,
                  (self.x == self._max_beats - 1) & ~self.eol,      # first line too long
                  self.eol != (self.x == self.last_x))              # early or late `eol`
        bad |= self.eof & ~self.eol
        if self._max_lines is not None:
            bad |= self.eol & ~self.eof & (self.y == self._max_lines - 1)   # frame too tall
        m.d.comb += self.ok.eq(real & ~bad)
        m.d.sync += self.error.eq((real & bad) | (restart & (phase == _Phase.RUN)) | stray)
        with m.If(real & bad):
            m.d.sync += phase.eq(_Phase.DISCARD)
        with m.Elif(stray):
            m.d.sync += phase.eq(_Phase.DISCARD)
        with m.Elif(self.ok):
            m.d.sync += phase.eq(Mux(self.eof, _Phase.IDLE, _Phase.RUN))


def follow(m, position, port):
    """Show ``position`` every beat transferred on the stream ``port`` (a kernel's input)."""
    m.d.comb += [
        position.beat.eq(port.valid & port.ready),
        position.sof.eq(port.p.sof),
        position.eol.eq(port.p.eol),
        position.eof.eq(port.p.eof),
    ]
