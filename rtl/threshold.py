"""Space-variant adaptive threshold kernel, the twin of :mod:`lanner.golden.threshold`."""

from amaranth.hdl import *
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for, ceil_log2

from ..golden.threshold import Polarity
from .compare import at_least, at_most
from .stream import Register, check_lanes, frame_layout, map_beats, pixel_layout
from .window import WindowGenerator, check_max_width, check_window_size

__all__ = ["AdaptiveThreshold", "SharedThreshold", "Polarity", "C_MIN", "C_MAX"]

#: Range of the runtime offset ``c``.
C_MIN, C_MAX = -255, 255


class AdaptiveThreshold(wiring.Component):
    """Marks pixels darker and/or brighter than the mean of their k×k surround by at least ``c``.

    One pixel per clock per lane, border replicated; the comparison is division-free:
    ``2k²·(p + c) <= 2S + k²`` for dark pixels, where ``S`` is the box sum, and the same on
    ``255 - p`` and ``255k² - S`` for bright ones. Bit-exact with
    :func:`lanner.golden.adaptive_threshold` for any runtime ``window`` up to the build's ``k``:
    the line buffers hold k lines and the sums take the central ``window`` rows and columns, which
    replicates the border exactly as a ``window``-sized kernel would.

    Parameters
    ----------
    max_width : int
        Widest frame accepted, in pixels (a multiple of ``lanes``).
    k : int
        Largest window, odd, at least 3 (sets the line buffers).
    lanes : int
        Pixels per beat: 1, 2 or 4.
    keep_pixel : bool
        Whether each output pixel also carries its gray input pixel (bits 1 to 8, the mark in
        bit 0): a consumer that needs both gets them aligned.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(pixel_layout(8, lanes)))``
        Gray pixels.
    o : ``Out(stream.Signature(pixel_layout(1, lanes)))``
        The binary image, same geometry and markers (``pixel_layout(9, lanes)`` with
        ``keep_pixel``).
    c : ``In(signed(9))``
        Offset, from -255 to 255. Hold it (and ``polarity``) while a frame is in flight.
    polarity : ``In(2)``
        :class:`Polarity`: 1 dark, 2 bright, 3 both; 0 marks nothing.
    window : ``In(range(k + 1), init=k)``
        Window size used, odd, from 3 to ``k``; any other value counts as ``k``. Hold it while a
        frame is in flight; a change takes effect one cycle later.
    error : ``Out(1)``
        Strobe: one cycle for each malformed input frame (``docs/malformed.md``).
    """

    def __init__(self, *, max_width, k, lanes=1, keep_pixel=False, well_formed=False):
        self._well_formed = well_formed
        self._k = check_window_size(k)
        self._lanes = check_lanes(lanes)
        self._max_width = check_max_width(max_width, lanes)
        self._keep_pixel = bool(keep_pixel)
        super().__init__({
            "i": In(stream.Signature(pixel_layout(8, lanes))),
            "o": Out(stream.Signature(pixel_layout(9 if keep_pixel else 1, lanes))),
            "c": In(signed(9)),
            "polarity": In(2),
            "window": In(range(self._k + 1), init=self._k),
            "error": Out(1),
        })

    @staticmethod
    def _column_layout(k):
        return data.StructLayout({"sum": unsigned(ceil_log2(255 * k + 1)), "centre": unsigned(8)})

    def _central_sum(self, values, half):
        """Sum of the values within ``half`` of the middle one (``half`` a runtime signal)."""
        r = self._k // 2
        terms = [value if e == r else Mux(at_least(half, abs(e - r)), value, 0)
                 for e, value in enumerate(values)]
        # A balanced tree: log2(k) adders deep, not k - 1 (timing).
        while len(terms) > 1:
            terms = [a + b for a, b in zip(terms[::2], terms[1::2])] + terms[len(terms) & ~1:]
        return terms[0]

    def _column(self, pixels, half):
        total = self._central_sum(pixels, half)
        return Cat(total.as_unsigned()[:ceil_log2(255 * self._k + 1)], pixels[self._k // 2])

    def elaborate(self, platform):
        m = Module()
        k = self._k
        # The runtime window: half-width and k² (registered, so no multiplier chains).
        usable = at_least(self.window, 3) & self.window[0]
        if (1 << len(self.window)) - 1 > k:   # else the port cannot exceed k (and lint says so)
            usable &= at_most(self.window, k)
        half = Signal(range(k // 2 + 1))
        m.d.comb += half.eq(Mux(usable, self.window >> 1, k // 2))
        k2 = Signal(range(k * k + 1))
        k2_511 = Signal(range(511 * k * k + 1))
        m.d.sync += [k2.eq((2 * half + 1) * (2 * half + 1)),
                     k2_511.eq(511 * (2 * half + 1) * (2 * half + 1))]
        m.submodules.window = window = WindowGenerator(
            unsigned(8), k=k, max_width=self._max_width, lanes=self._lanes,
            column=lambda pixels: self._column(pixels, half), column_shape=self._column_layout(k),
            well_formed=self._well_formed)
        wiring.connect(m, wiring.flipped(self.i), window.i)
        # Two registers cut the long path: one behind the box sums (and everything that does not
        # need the multiplier), one behind the compares, so neither reaches into the window's or
        # the consumer's logic (timing). p <= round(S / k²) - c, without a divider, is
        # (2k²)(p + c) <= 2S + k²; bright pixels compare 255 - p with the sum 255k² - S.
        lanes = range(self._lanes)
        rhs = signed(bits_for(511 * k * k) + 1)
        fields = {"dark": signed(11), "dark_rhs": rhs, "bright": signed(11), "bright_rhs": rhs}
        if self._keep_pixel:
            fields["pixel"] = unsigned(8)
        terms_layout = frame_layout(data.ArrayLayout(data.StructLayout(fields), self._lanes))
        terms = stream.Signature(terms_layout).create()
        map_beats(m, window.o, terms)
        for lane in lanes:
            columns = window.o.p.data[lane]
            box = self._central_sum([columns[e].sum for e in range(k)], half)
            p = columns[k // 2].centre
            m.d.comb += [
                terms.p.data[lane].dark.eq(p + self.c),
                terms.p.data[lane].dark_rhs.eq(2 * box + k2),
                terms.p.data[lane].bright.eq(255 - p + self.c),
                terms.p.data[lane].bright_rhs.eq(k2_511 - 2 * box),
            ]
            if self._keep_pixel:
                m.d.comb += terms.p.data[lane].pixel.eq(p)
        m.submodules.terms = terms_reg = Register(terms_layout)
        wiring.connect(m, terms, terms_reg.i)
        marked = stream.Signature(self.o.p.shape()).create()
        map_beats(m, terms_reg.o, marked)
        for lane in lanes:
            t = terms_reg.o.p.data[lane]
            dark = (2 * k2) * t.dark <= t.dark_rhs
            bright = (2 * k2) * t.bright <= t.bright_rhs
            mark = (self.polarity[0] & dark) | (self.polarity[1] & bright)
            m.d.comb += marked.p.data[lane].eq(Cat(mark, t.pixel) if self._keep_pixel else mark)
        m.submodules.out = out = Register(self.o.p.shape())
        wiring.connect(m, marked, out.i)
        wiring.connect(m, out.o, wiring.flipped(self.o))
        m.d.comb += self.error.eq(window.error)
        return m


class SharedThreshold(wiring.Component):
    """One :class:`AdaptiveThreshold` serving two frame streams, each with its own parameters.

    Frames take turns whole: a frame enters only when the previous one has left the kernel (its
    last binary beat is out), so the parameters change between frames only. Stream 0 goes
    first when both wait, and its output also carries the gray pixels (``keep_pixel``). The
    inputs must be well-formed frames: a frame the kernel drops as malformed never leaves it,
    and the other stream would wait for ever.

    Parameters
    ----------
    max_width, k : int
        As :class:`AdaptiveThreshold`.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(pixel_layout(8))).array(2)``
        Gray pixels of each stream.
    o0 : ``Out(stream.Signature(pixel_layout(9)))``
        Stream 0's binary image, each mark (bit 0) with its gray pixel (bits 1 to 8).
    o1 : ``Out(stream.Signature(pixel_layout(1)))``
        Stream 1's binary image.
    c, polarity, window : ``In(...).array(2)``
        Each stream's parameters, as :class:`AdaptiveThreshold`'s.
    error : ``Out(1)``
        The kernel's malformed-frame strobe.
    """

    def __init__(self, *, max_width, k, well_formed=False):
        self._well_formed = well_formed
        self._max_width = check_max_width(max_width, 1)
        self._k = check_window_size(k)
        super().__init__({
            "i": In(stream.Signature(pixel_layout(8))).array(2),
            "o0": Out(stream.Signature(pixel_layout(9))),
            "o1": Out(stream.Signature(pixel_layout(1))),
            "c": In(signed(9)).array(2),
            "polarity": In(2).array(2),
            "window": In(range(self._k + 1), init=self._k).array(2),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.kernel = kernel = AdaptiveThreshold(max_width=self._max_width, k=self._k,
                                                         well_formed=self._well_formed,
                                                         keep_pixel=True)
        owner = Signal()
        busy = Signal()         # the owner's frame is in the kernel, until its last output beat
        entering = Signal()     # its beats may enter: from the cycle after the grant to its eof
        source = Array(self.i)[owner]
        outputs = [self.o0, self.o1]
        m.d.comb += [
            kernel.c.eq(Array(self.c)[owner]),
            kernel.polarity.eq(Array(self.polarity)[owner]),
            kernel.window.eq(Array(self.window)[owner]),
            kernel.i.payload.eq(source.payload),
            kernel.i.valid.eq(entering & source.valid),
            kernel.o.ready.eq(busy & Mux(owner, self.o1.ready, self.o0.ready)),
            self.error.eq(kernel.error),
        ]
        for n, port in enumerate(outputs):
            m.d.comb += [
                self.i[n].ready.eq(entering & (owner == n) & kernel.i.ready),
                port.valid.eq(busy & (owner == n) & kernel.o.valid),
                port.p.sof.eq(kernel.o.p.sof), port.p.eol.eq(kernel.o.p.eol),
                port.p.eof.eq(kernel.o.p.eof),
                port.p.data[0].eq(kernel.o.p.data[0]),        # o1: the mark only
            ]
        with m.If(~busy):
            # The grant: the parameters switch now, the first beat enters next cycle.
            with m.If(self.i[0].valid | self.i[1].valid):
                m.d.sync += [owner.eq(~self.i[0].valid), busy.eq(1), entering.eq(1)]
        with m.If(kernel.i.valid & kernel.i.ready & kernel.i.p.eof):
            m.d.sync += entering.eq(0)
        with m.If(kernel.o.valid & kernel.o.ready & kernel.o.p.eof):
            m.d.sync += busy.eq(0)
        return m
