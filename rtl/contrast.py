"""Local-contrast kernel, the twin of :mod:`lanner.golden.contrast`."""

from amaranth.hdl import *
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for

from ..golden.contrast import DIRECTIONS, SCORE_SHIFT
from ..golden.threshold import Polarity
from .stream import Register, check_lanes, pixel_layout, frame_layout, map_beats
from .window import WindowGenerator, check_max_width, check_positive

__all__ = ["LocalContrast", "Polarity", "C_L_MIN", "C_L_MAX"]

#: Range of the runtime threshold ``c_l`` (half grey levels): the scores B and D lie within
#: ±510·s², so a c_l of -510 or less marks every pixel and 511 none.
C_L_MIN, C_L_MAX = -512, 511

_ROWS = ("top", "middle", "bottom")     # the cell rows, at oy = -d, 0, d


def _tree(values, combine=lambda a, b: a + b):
    """A balanced tree of ``combine`` (a sum by default): log2(n) deep, not n - 1 (timing)."""
    while len(values) > 1:
        values = ([combine(a, b) for a, b in zip(values[::2], values[1::2])]
                  + values[len(values) & ~1:])
    return values[0]



class LocalContrast(wiring.Component):
    """Marks pixels whose s×s centre cell is brighter and/or darker than both cells of every
    opposite neighbour pair at distance ``d`` by at least ``c_l / 2`` grey levels.

    One pixel per clock per lane, on the shared window generator with a window of side
    ``2d + s``, border replicated. Each column of the window is reduced to the sums of its s
    pixels in the top, middle and bottom cell rows before the horizontal shift register, which
    therefore holds three sums per column. With ``C`` the centre cell's sum and ``V_k`` the
    four pair sums, the comparisons are division-free: bright when ``V_k <= 2C − c_l·s²`` for
    every k, dark when ``V_k >= 2C + c_l·s²`` for every k. Bit-exact with
    :func:`lanner.golden.contrast.contrast`.

    Parameters
    ----------
    max_width : int
        Widest frame accepted, in pixels (a multiple of ``lanes``).
    s : int
        Cell side, odd, at least 1.
    d : int
        Cell distance, at least 1.
    lanes : int
        Pixels per beat: 1, 2 or 4.
    marked : bool
        Whether each input pixel carries a mark in bit 0 and its gray value in bits 1 to 8 (a
        threshold's ``keep_pixel`` output): the kernel then ORs its own marks into that bit and
        keeps the gray value, so that its marks join another kernel's, aligned, in series.
    scored : bool
        Whether each output pixel also carries its score, in 8 more bits above the others:
        :func:`lanner.golden.contrast.score`, ``min(max(B, D, 0) >> SCORE_SHIFT, 255)`` with the
        polarity's scores (0 for polarity 0). Behind one more register.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(pixel_layout(8, lanes)))``
        Gray pixels (``pixel_layout(9, lanes)``, marked, with ``marked``).
    o : ``Out(stream.Signature(pixel_layout(1, lanes)))``
        The marks, same geometry and markers (``pixel_layout(9, lanes)`` with ``marked``: the
        input's mark ORed with this kernel's, and the gray value; 8 bits more with ``scored``,
        the score).
    c_l : ``In(signed(10), init=7)``
        Threshold in half grey levels, from -512 to 511. Hold it (and ``polarity``) while a
        frame is in flight; a change takes effect one cycle later.
    polarity : ``In(2, init=Polarity.BOTH)``
        :class:`Polarity`: 1 dark, 2 bright, 3 both; 0 marks nothing.
    error : ``Out(1)``
        Strobe: one cycle for each malformed input frame (``docs/malformed.md``).
    """

    def __init__(self, *, max_width, s=3, d=3, lanes=1, marked=False, scored=False,
                 well_formed=False):
        if not isinstance(s, int) or isinstance(s, bool) or s < 1 or s % 2 == 0:
            raise ValueError(f"Cell side must be an odd integer of at least 1, not {s!r}")
        self._s = s
        self._d = check_positive(d, "Cell distance")
        self._lanes = check_lanes(lanes)
        self._max_width = check_max_width(max_width, lanes)
        self._well_formed = well_formed
        self._marked = bool(marked)
        self._scored = bool(scored)
        super().__init__({
            "i": In(stream.Signature(pixel_layout(9 if marked else 8, lanes))),
            "o": Out(stream.Signature(pixel_layout((9 if marked else 1) + 8 * self._scored,
                                                   lanes))),
            "c_l": In(signed(10), init=7),
            "polarity": In(2, init=Polarity.BOTH),
            "error": Out(1),
        })

    @property
    def window(self):
        """Side of the window: ``2d + s``."""
        return 2 * self._d + self._s

    def _column(self, pixels):
        """The sums of the s pixels of each cell row in one window column (element 0 the top),
        and with ``marked`` the column's centre pixel as it came in."""
        s, d = self._s, self._d
        width = bits_for(255 * s)
        gray = [pixel[1:] for pixel in pixels] if self._marked else pixels
        kept = [pixels[len(pixels) // 2]] if self._marked else []
        return Cat(*(_tree(gray[n * d:n * d + s])[:width] for n in range(len(_ROWS))),
                   *kept)

    def elaborate(self, platform):
        m = Module()
        s, d, lanes = self._s, self._d, range(self._lanes)
        pair_bits = bits_for(510 * s * s)
        # With marks, the centre pixel rides along (its mark and gray value, `kept`).
        kept = {"kept": unsigned(9)} if self._marked else {}
        column_layout = data.StructLayout({**{row: unsigned(bits_for(255 * s)) for row in _ROWS},
                                           **kept})
        m.submodules.window = window = WindowGenerator(
            unsigned(9 if self._marked else 8), k=self.window, max_width=self._max_width,
            lanes=self._lanes, column=self._column, column_shape=column_layout,
            well_formed=self._well_formed)
        wiring.connect(m, wiring.flipped(self.i), window.i)
        # c_l·s², registered, so it stays out of the pixel path; shifts and adds of the
        # constant's bits, not a multiplier block (Yosys would map the product to one).
        margin = Signal(signed(bits_for(512 * s * s) + 1))
        m.d.sync += margin.eq(_tree([self.c_l.shift_left(bit)
                                         for bit in range((s * s).bit_length())
                                         if (s * s) >> bit & 1]))

        # Stage 1, behind a register (timing): the centre's sum, doubled, and the pair sums.
        sums_layout = data.StructLayout({"twice": unsigned(pair_bits),
                                         "pairs": data.ArrayLayout(unsigned(pair_bits), 4),
                                         **kept})
        terms_layout = frame_layout(data.ArrayLayout(sums_layout, self._lanes))
        terms = stream.Signature(terms_layout).create()
        map_beats(m, window.o, terms)
        for lane in lanes:
            columns = window.o.p.data[lane]

            def cell(oy, ox):
                row = _ROWS[oy // d + 1]
                return _tree([columns[d + ox + j][row] for j in range(s)])

            m.d.comb += terms.p.data[lane].twice.eq(2 * cell(0, 0))
            if self._marked:
                m.d.comb += terms.p.data[lane].kept.eq(columns[self.window // 2].kept)
            for k, (dy, dx) in enumerate(DIRECTIONS):
                m.d.comb += terms.p.data[lane].pairs[k].eq(
                    cell(dy * d, dx * d) + cell(-dy * d, -dx * d))
        m.submodules.terms = terms_reg = Register(terms_layout)
        wiring.connect(m, terms, terms_reg.i)

        # Stage 2, behind a register: every pair against 2C ∓ c_l·s²; with scores, the pairs'
        # largest and smallest sums beside the marks.
        if self._scored:
            marked_beats = frame_layout(data.ArrayLayout(data.StructLayout({
                "pixel": unsigned(9 if self._marked else 1), "twice": unsigned(pair_bits),
                "most": unsigned(pair_bits), "least": unsigned(pair_bits)}), self._lanes))
        else:
            marked_beats = self.o.p.shape()
        marked = stream.Signature(marked_beats).create()
        map_beats(m, terms_reg.o, marked)
        for lane in lanes:
            t = terms_reg.o.p.data[lane]
            bright_limit = t.twice - margin
            dark_limit = t.twice + margin
            bright = Cat(*(t.pairs[k] <= bright_limit for k in range(4))).all()
            dark = Cat(*(t.pairs[k] >= dark_limit for k in range(4))).all()
            hit = (self.polarity[0] & dark) | (self.polarity[1] & bright)
            pixel = marked.p.data[lane].pixel if self._scored else marked.p.data[lane]
            if self._marked:
                m.d.comb += pixel.eq(Cat(t.kept[0] | hit, t.kept[1:]))
            else:
                m.d.comb += pixel.eq(hit)
            if self._scored:
                pairs = list(t.pairs)
                m.d.comb += [
                    marked.p.data[lane].twice.eq(t.twice),
                    marked.p.data[lane].most.eq(_tree(pairs, lambda a, b: Mux(a > b, a, b))),
                    marked.p.data[lane].least.eq(_tree(pairs, lambda a, b: Mux(a < b, a, b))),
                ]
        if self._scored:
            m.submodules.marked = marked_reg = Register(marked_beats)
            wiring.connect(m, marked, marked_reg.i)
            marked = self._score(m, marked_reg.o, pair_bits)

        m.submodules.out = out = Register(self.o.p.shape())
        wiring.connect(m, marked, out.i)
        wiring.connect(m, out.o, wiring.flipped(self.o))
        m.d.comb += self.error.eq(window.error)
        return m

    def _score(self, m, source, pair_bits):
        """Stage 3: each pixel's score from B = 2C − max V and D = min V − 2C, after the marks."""
        scored = stream.Signature(self.o.p.shape()).create()
        map_beats(m, source, scored)
        for lane in range(self._lanes):
            t = source.p.data[lane]
            bright = Signal(signed(pair_bits + 1))
            dark = Signal(signed(pair_bits + 1))
            m.d.comb += [bright.eq(t.twice - t.most), dark.eq(t.least - t.twice)]
            with_bright = Mux(self.polarity[1], bright, 0)
            with_dark = Mux(self.polarity[0], dark, 0)
            best = Signal(signed(pair_bits + 1))
            m.d.comb += best.eq(Mux(with_bright > with_dark, with_bright, with_dark))
            shifted = Mux(best[-1], 0, best[SCORE_SHIFT:])        # max(..., 0): B + D <= 0
            score = Mux(shifted > 255, 255, shifted[:8])
            m.d.comb += scored.p.data[lane].eq(Cat(t.pixel, score))
        return scored
