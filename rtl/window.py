"""The window generator that every line-buffer kernel is built on.

A k×k window around each pixel, streamed at one beat per clock, with the image border
replicated (OpenCV's ``BORDER_REPLICATE``), in two halves:

* :class:`LineBuffer` (vertical) keeps the last k-1 lines in one block RAM and emits, for every
  beat of every output line, the k-tall column centred on it. The first line is written into every
  line buffer slot (top border); after ``eof`` it runs k//2 virtual lines that repeat the last one
  (bottom border).
* :class:`HorizontalWindow` turns each line of columns into windows with a shift register; the
  first column of a line fills the whole register (left border) and after ``eol`` it runs virtual
  beats that repeat the last column (right border).

A kernel chooses what a "column" is: :class:`WindowGenerator` applies the kernel's column function
between the halves (the whole column for morphology, its sum and centre pixel for a box filter), so
the shift register holds only what the kernel needs.

Timing: each input beat is one step; the border costs k//2 extra steps at the end of each output
line (right border) and k//2 extra lines at the end of each frame (bottom border). The first k//2
lines of a frame produce no output. Malformed input is described in ``docs/malformed.md``.
"""

from amaranth.hdl import *
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .compare import at_least
from .frame import FramePosition, follow
from .stream import check_lanes, frame_layout, map_beats

__all__ = ["LineBuffer", "HorizontalWindow", "WindowGenerator"]


def check_window_size(k):
    if not isinstance(k, int) or isinstance(k, bool) or k < 3 or k % 2 == 0:
        raise ValueError(f"Window size must be an odd integer of at least 3, not {k!r}")
    return k


def check_positive(value, name):
    if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
        raise ValueError(f"{name} must be a positive integer, not {value!r}")
    return value


def check_max_width(max_width, lanes):
    """Return ``max_width`` if it is a positive multiple of ``lanes``, or raise ``ValueError``."""
    check_positive(max_width, "Maximum width")
    if max_width % lanes:
        raise ValueError(f"Maximum width must be a multiple of the lane count {lanes}, "
                         f"not {max_width}")
    return max_width


class LineBuffer(wiring.Component):
    """Vertical half of the window generator: k-tall columns, top and bottom rows replicated.

    Parameters
    ----------
    beat_shape : ShapeLike
        Data of one input beat (all lanes).
    k : int
        Window height, odd, at least 3.
    max_beats : int
        Longest line accepted, in beats. A longer first line is a malformed frame.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(frame_layout(beat_shape)))``
        Pixel beats with frame markers.
    o : ``Out(stream.Signature(frame_layout(ArrayLayout(beat_shape, k))))``
        For each beat of output line y, the beats of lines y-k//2 … y+k//2 in that column (element
        0 the top), lines outside the frame replaced by the nearest line inside it.
    error : ``Out(1)``
        Strobe: one cycle for each malformed frame (see ``docs/malformed.md``).
    """

    def __init__(self, beat_shape, *, k, max_beats, well_formed=False):
        self._well_formed = well_formed
        self._beat_shape = beat_shape
        self._k = check_window_size(k)
        self._max_beats = check_positive(max_beats, "Maximum line length")
        super().__init__({
            "i": In(stream.Signature(frame_layout(beat_shape))),
            "o": Out(stream.Signature(frame_layout(data.ArrayLayout(beat_shape, k)))),
            "error": Out(1),
        })

    @property
    def k(self):
        return self._k

    @property
    def max_beats(self):
        return self._max_beats

    def elaborate(self, platform):
        m = Module()
        k, r = self._k, self._k // 2
        i, o = self.i, self.o

        # Slot s of a word holds the line s+1 above the current one, in this column.
        m.submodules.lines = lines = Memory(shape=data.ArrayLayout(self._beat_shape, k - 1),
                                            depth=self._max_beats, init=[])
        wr = lines.write_port()
        rd = lines.read_port(transparent_for=(wr,))
        m.submodules.position = position = FramePosition(max_beats=self._max_beats,
                                                         well_formed=self._well_formed)

        flushing = Signal()                 # after `eof`: virtual lines for the bottom border
        virtual_col = Signal(range(self._max_beats))
        virtual_left = Signal(range(r + 1))
        lines_done = Signal(range(r + 2))   # lines stepped through this frame, saturating at r+1

        can_step = ~o.valid | o.ready
        m.d.comb += i.ready.eq(~flushing & can_step)
        accept = i.valid & i.ready
        follow(m, position, i)
        m.d.comb += self.error.eq(position.error)
        real = position.ok
        virtual = flushing & can_step
        step = real | virtual

        cur_col = Mux(flushing, virtual_col, position.x)
        cur_done = Mux(accept & i.p.sof, 0, lines_done)
        line_end = Mux(flushing, virtual_col == position.last_x, i.p.eol)
        next_col = Mux(line_end, 0, cur_col + 1)

        pixel = Mux(flushing, rd.data[0], i.p.data)
        with m.If(~flushing & position.first_line):
            m.d.comb += wr.data.eq(Cat(*([pixel] * (k - 1))))   # top border: fill every slot
        with m.Else():
            m.d.comb += wr.data.eq(Cat(pixel, *(rd.data[s] for s in range(k - 2))))
        m.d.comb += [
            wr.addr.eq(cur_col),
            wr.en.eq(step),
            rd.addr.eq(Mux(step, next_col, cur_col)),
        ]

        with m.If(o.ready):
            m.d.sync += o.valid.eq(0)
        with m.If(step & at_least(cur_done, r)):
            m.d.sync += [
                o.valid.eq(1),
                o.p.data.eq(Cat(*(rd.data[s] for s in reversed(range(k - 1))), pixel)),
                o.p.sof.eq((cur_done == r) & (cur_col == 0)),
                o.p.eol.eq(line_end),
                o.p.eof.eq(flushing & (virtual_left == 1) & line_end),
            ]

        with m.If(step):
            with m.If(line_end):
                m.d.sync += lines_done.eq(Mux(cur_done == r + 1, r + 1, cur_done + 1))
            with m.Else():
                m.d.sync += lines_done.eq(cur_done)
        with m.If(real & i.p.eof):
            m.d.sync += [flushing.eq(1), virtual_left.eq(r), virtual_col.eq(0)]
        with m.If(virtual):
            m.d.sync += virtual_col.eq(next_col)
            with m.If(line_end):
                m.d.sync += virtual_left.eq(virtual_left - 1)
                with m.If(virtual_left == 1):
                    m.d.sync += flushing.eq(0)
        return m


class HorizontalWindow(wiring.Component):
    """Horizontal half of the window generator: k columns around each pixel, edges replicated.

    Parameters
    ----------
    column_shape : ShapeLike
        What the kernel keeps of one column.
    k : int
        Window width, odd, at least 3.
    lanes : int
        Pixels per beat: 1, 2 or 4.

    Members
    -------
    i : ``In(stream.Signature(frame_layout(ArrayLayout(column_shape, lanes))))``
        Columns, one per pixel, with frame markers.
    o : ``Out(stream.Signature(frame_layout(ArrayLayout(ArrayLayout(column_shape, k), lanes))))``
        For each pixel x (per lane), the columns x-k//2 … x+k//2 (element 0 the leftmost), columns
        outside the line replaced by the nearest one inside it.
    """

    def __init__(self, column_shape, *, k, lanes=1):
        self._column_shape = column_shape
        self._k = check_window_size(k)
        self._lanes = check_lanes(lanes)
        lane_layout = data.ArrayLayout(column_shape, lanes)
        window_layout = data.ArrayLayout(data.ArrayLayout(column_shape, k), lanes)
        super().__init__({
            "i": In(stream.Signature(frame_layout(lane_layout))),
            "o": Out(stream.Signature(frame_layout(window_layout))),
        })

    def elaborate(self, platform):
        m = Module()
        k, n = self._k, self._lanes
        r = k // 2
        lookahead = -(-r // n)            # beats on each side of the output beat
        held = (2 * lookahead + 1) * n    # columns in the shift register
        i, o = self.i, self.o

        taps = Signal(data.ArrayLayout(self._column_shape, held))  # element 0 the oldest
        count = Signal(range(lookahead + 2))  # beats stepped this line, saturating
        virtual_left = Signal(range(lookahead + 1))
        padding = Signal()
        line_sof = Signal()
        line_eof = Signal()
        valid = Signal()
        markers = Signal(3)

        can_step = ~valid | o.ready
        m.d.comb += i.ready.eq(~padding & can_step)
        accept = i.valid & i.ready
        virtual = padding & can_step
        line_start = accept & (i.p.sof | (count == 0))
        cur_count = Mux(line_start, 0, count)
        cur_sof = Mux(line_start, i.p.sof, line_sof)

        with m.If(line_start):
            m.d.sync += taps.eq(Cat(*([i.p.data[0]] * (held - n)), i.p.data))
        with m.Elif(accept):
            m.d.sync += taps.eq(Cat(*(taps[e] for e in range(n, held)), i.p.data))
        with m.Elif(virtual):
            m.d.sync += taps.eq(Cat(*(taps[e] for e in range(n, held)), *([taps[held - 1]] * n)))

        with m.If(o.ready):
            m.d.sync += valid.eq(0)
        last = virtual & (virtual_left == 1)
        with m.If((accept | virtual) & at_least(cur_count, lookahead)):
            m.d.sync += [
                valid.eq(1),
                markers.eq(Cat(cur_sof & (cur_count == lookahead), last, last & line_eof)),
            ]

        with m.If(accept):
            m.d.sync += [
                count.eq(Mux(cur_count == lookahead + 1, cur_count, cur_count + 1)),
                line_sof.eq(cur_sof),
            ]
            with m.If(i.p.eol):
                m.d.sync += [padding.eq(1), virtual_left.eq(lookahead), line_eof.eq(i.p.eof)]
        with m.Elif(virtual):
            m.d.sync += [
                count.eq(Mux(count == lookahead + 1, count, count + 1)),
                virtual_left.eq(virtual_left - 1),
            ]
            with m.If(last):
                m.d.sync += [padding.eq(0), count.eq(0)]

        centre = lookahead * n
        m.d.comb += [
            o.valid.eq(valid),
            Cat(o.p.sof, o.p.eol, o.p.eof).eq(markers),
        ]
        for lane in range(n):
            for e in range(k):
                m.d.comb += o.p.data[lane][e].eq(taps[centre + lane - r + e])
        return m


class WindowGenerator(wiring.Component):
    """k×k windows around every pixel of a frame stream, border replicated.

    Parameters
    ----------
    pixel_shape : ShapeLike
        One pixel.
    k : int
        Window size, odd, at least 3.
    max_width : int
        Widest frame accepted, in pixels; a multiple of ``lanes``.
    lanes : int
        Pixels per beat: 1, 2 or 4.
    column : callable
        ``column(pixels) -> value``: what the kernel keeps of a k-tall column (``pixels`` is a list
        of k values, element 0 the top). Defaults to the whole column.
    column_shape : ShapeLike
        Shape of ``column``'s value; required with ``column``.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(frame_layout(ArrayLayout(pixel_shape, lanes))))``
        Pixels.
    o : ``Out(stream.Signature(frame_layout(ArrayLayout(ArrayLayout(column_shape, k), lanes))))``
        Per lane, the k columns of the window centred on the pixel, leftmost first.
    error : ``Out(1)``
        Strobe: one cycle for each malformed frame.
    """

    def __init__(self, pixel_shape, *, k, max_width, lanes=1, column=None, column_shape=None,
                 well_formed=False):
        self._well_formed = well_formed
        self._k = check_window_size(k)
        self._lanes = check_lanes(lanes)
        check_max_width(max_width, lanes)
        if (column is None) != (column_shape is None):
            raise ValueError("A column function needs its column shape, and the other way round")
        if column is None:
            column, column_shape = Cat, data.ArrayLayout(pixel_shape, k)
        self._column = column
        self._pixel_shape = pixel_shape
        self._column_shape = column_shape
        self._max_width = max_width
        super().__init__({
            "i": In(stream.Signature(frame_layout(data.ArrayLayout(pixel_shape, lanes)))),
            "o": Out(stream.Signature(frame_layout(
                data.ArrayLayout(data.ArrayLayout(column_shape, k), lanes)))),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.line_buffer = lb = LineBuffer(
            data.ArrayLayout(self._pixel_shape, self._lanes), k=self._k,
            max_beats=self._max_width // self._lanes, well_formed=self._well_formed)
        m.submodules.horizontal = hw = HorizontalWindow(self._column_shape, k=self._k,
                                                        lanes=self._lanes)
        wiring.connect(m, wiring.flipped(self.i), lb.i)
        wiring.connect(m, hw.o, wiring.flipped(self.o))
        map_beats(m, lb.o, hw.i)
        m.d.comb += self.error.eq(lb.error)
        for lane in range(self._lanes):
            pixels = [lb.o.p.data[e][lane] for e in range(self._k)]
            m.d.comb += hw.i.p.data[lane].eq(self._column(pixels))
        return m
