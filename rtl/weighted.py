"""The contrast-weighted centroid's sums, the twin of :mod:`lanner.golden.weighted`.

The captured ROI (each pixel's gray level and global mark) streams in first: its gray levels
are stored, one byte per pixel, and the unmarked ones summed; one division gives the
background. Then the silhouette streams in, in the same raster order: each set pixel's stored
gray level is read back, weighed by its distance from the background on each side, and summed
with its coordinates; after the last pixel the side that weighs more gives the record.
"""

from amaranth.hdl import *
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for

from .divider import Divider
from .frame import FramePosition, follow
from .stream import pixel_layout
from .window import check_positive

__all__ = ["WeightedCentroid", "weighted_layout"]


def weighted_layout(max_roi):
    """One silhouette's weighted moments (:class:`lanner.golden.weighted.Weighted`), wide
    enough for a full ``max_roi`` × ``max_roi`` ROI."""
    pixels = max_roi * max_roi
    return data.StructLayout({
        "background": unsigned(8),
        "weight": unsigned(bits_for(255 * pixels)),
        "sum_x": unsigned(bits_for(255 * (max_roi - 1) * pixels)),
        "sum_y": unsigned(bits_for(255 * (max_roi - 1) * pixels)),
    })


class _Phase(enum.Enum, shape=2):
    LOAD = 0        # the ROI streams in
    DIVIDE = 1      # the background
    SUM = 2         # the silhouette streams in
    OUTPUT = 3      # the record waits to be taken


class WeightedCentroid(wiring.Component):
    """Background and contrast-weighted Σw, Σw·x, Σw·y of each silhouette.

    Bit-exact with :func:`lanner.golden.weighted.weighted_moments`. Each ROI frame is followed
    by its silhouette frame, of the same size; one record per pair, after the silhouette's
    last pixel. A malformed frame is dropped with an ``error`` pulse (``docs/malformed.md``)
    and the kernel waits for a well-formed one of the same kind; a silhouette of another size
    than its ROI drops both (``error``).

    Parameters
    ----------
    max_roi : int
        Largest ROI side, px (default 128).
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    roi : ``In(stream.Signature(pixel_layout(9)))``
        The captured ROI: each pixel's global mark (bit 0) and gray level (bits 1 to 8).
    silhouette : ``In(stream.Signature(pixel_layout(1)))``
        Its silhouette.
    o : ``Out(stream.Signature(weighted_layout(max_roi)))``
        One record per silhouette.
    error : ``Out(1)``
        Pulse: a malformed frame, or a silhouette of another size than its ROI.
    """

    def __init__(self, *, max_roi=128, well_formed=False):
        self._max_roi = check_positive(max_roi, "Maximum ROI")
        self._well_formed = well_formed
        super().__init__({
            "roi": In(stream.Signature(pixel_layout(9))),
            "silhouette": In(stream.Signature(pixel_layout(1))),
            "o": Out(stream.Signature(weighted_layout(max_roi))),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        side = self._max_roi
        size = side * side
        layout = weighted_layout(side)
        m.submodules.gray_mem = gray_mem = Memory(shape=8, depth=size, init=[])
        gray_wr, gray_rd = gray_mem.write_port(), gray_mem.read_port()
        phase = Signal(_Phase)
        positions = {}
        for name in ("roi", "silhouette"):
            positions[name] = position = FramePosition(max_beats=side, max_lines=side,
                                                       well_formed=self._well_formed)
            m.submodules[f"{name}_position"] = position
            follow(m, position, getattr(self, name))
        mismatch = Signal()         # the silhouette just ended had another size
        finished = Signal()         # its last pixel is summed
        m.d.sync += self.error.eq(positions["roi"].error | positions["silhouette"].error
                                  | (finished & mismatch))

        # --- the ROI: its gray levels stored, the unmarked ones summed ------------------------
        roi, at = self.roi, positions["roi"]
        m.d.comb += roi.ready.eq(phase == _Phase.LOAD)
        start = roi.valid & roi.ready & roi.p.sof
        address = Signal(range(size))
        n = Mux(start, 0, address)
        mark, gray = roi.p.data[0][0], roi.p.data[0][1:]
        outside_sum = Signal(bits_for(255 * size))
        outside_count = Signal(bits_for(size))
        new_sum = Mux(start, 0, outside_sum) + Mux(mark, 0, gray)
        new_count = Mux(start, 0, outside_count) + ~mark
        shape = Signal(data.StructLayout({"x": range(side), "y": range(side)}))
        m.d.comb += [gray_wr.addr.eq(n), gray_wr.data.eq(gray), gray_wr.en.eq(at.ok)]
        with m.If(at.ok):
            m.d.sync += [address.eq(n + 1), outside_sum.eq(new_sum),
                         outside_count.eq(new_count)]

        # The background, rounded half up: (2·Σ + n) // (2·n); 0 without an unmarked pixel.
        m.submodules.divider = divider = Divider(len(outside_sum) + 2, len(outside_count) + 1)
        background = Signal(8)
        with m.If(at.done):
            m.d.sync += [phase.eq(_Phase.DIVIDE), shape.x.eq(at.x), shape.y.eq(at.y)]
            m.d.comb += [divider.start.eq(1),
                         divider.numerator.eq((new_sum << 1) + new_count),
                         divider.denominator.eq(new_count << 1)]
        with m.If((phase == _Phase.DIVIDE) & ~divider.busy):      # busy from the cycle after start
            m.d.sync += [phase.eq(_Phase.SUM),
                         background.eq(Mux(outside_count == 0, 0, divider.quotient[:8]))]

        # --- the silhouette: stage 1 reads the pixel's gray level, stage 2 weighs and sums --------
        sil, on = self.silhouette, positions["silhouette"]
        valid2 = Signal()
        set2 = Signal()
        first2 = Signal()
        done2 = Signal()
        x2 = Signal(range(side))
        y2 = Signal(range(side))
        # Nothing of the next frame before this one's record.
        m.d.comb += sil.ready.eq((phase == _Phase.SUM) & ~(valid2 & done2) & ~finished)
        sil_start = sil.valid & sil.ready & sil.p.sof
        sil_address = Signal(range(size))
        sil_n = Mux(sil_start, 0, sil_address)
        m.d.comb += gray_rd.addr.eq(sil_n)
        with m.If(on.ok):
            m.d.sync += sil_address.eq(sil_n + 1)
        m.d.sync += [valid2.eq(on.ok), set2.eq(sil.p.data[0]), first2.eq(sil_start),
                     done2.eq(on.done), x2.eq(on.x), y2.eq(on.y)]
        with m.If(on.done):
            m.d.sync += mismatch.eq((on.x != shape.x) | (on.y != shape.y))

        difference = Signal(signed(9))
        m.d.comb += difference.eq(gray_rd.data - background)
        weight = Signal(8)
        m.d.comb += weight.eq(Mux(set2, abs(difference), 0))
        sums = {}           # side (0 bright, 1 dark) → the accumulators
        for dark in (0, 1):
            acc = Signal(layout, name=f"sums_{'dark' if dark else 'bright'}")
            ours = Mux(dark, difference < 0, difference > 0)
            w = Mux(ours, weight, 0)
            with m.If(valid2):
                m.d.sync += [acc.weight.eq(Mux(first2, 0, acc.weight) + w),
                             acc.sum_x.eq(Mux(first2, 0, acc.sum_x) + w * x2),
                             acc.sum_y.eq(Mux(first2, 0, acc.sum_y) + w * y2)]
            sums[dark] = acc
        m.d.sync += finished.eq(valid2 & done2)
        o = self.o
        with m.If(finished):
            with m.If(mismatch):
                m.d.sync += phase.eq(_Phase.LOAD)
            with m.Else():
                chosen = Mux(sums[0].weight >= sums[1].weight, sums[0].as_value(),
                             sums[1].as_value())
                m.d.sync += [phase.eq(_Phase.OUTPUT), o.valid.eq(1), o.p.eq(chosen),
                             o.p.background.eq(background)]
        with m.If(o.valid & o.ready):
            m.d.sync += [o.valid.eq(0), phase.eq(_Phase.LOAD)]
        return m
