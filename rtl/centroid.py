"""Centroid and bounding-box accumulator, the twin of :mod:`lanner.golden.centroid`."""

from amaranth.hdl import *
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for, ceil_log2

from .frame import FramePosition, follow
from .stream import check_lanes, pixel_layout
from .window import check_max_width, check_positive

__all__ = ["Centroid", "moments_layout", "gate_layout"]


def moments_layout(max_width, max_height):
    """One frame's moments, wide enough for a full ``max_width`` × ``max_height`` frame."""
    pixels = max_width * max_height
    return data.StructLayout({
        "count": unsigned(bits_for(pixels)),
        "sum_x": unsigned(bits_for((max_width - 1) * pixels)),
        "sum_y": unsigned(bits_for((max_height - 1) * pixels)),
        "xmin": unsigned(ceil_log2(max_width)),
        "xmax": unsigned(ceil_log2(max_width)),
        "ymin": unsigned(ceil_log2(max_height)),
        "ymax": unsigned(ceil_log2(max_height)),
    })


def gate_layout(max_width, max_height):
    """A gate window: origin (may lie outside the frame) and size."""
    return data.StructLayout({
        "x": signed(ceil_log2(max_width) + 2), "y": signed(ceil_log2(max_height) + 2),
        "w": unsigned(ceil_log2(max_width) + 1), "h": unsigned(ceil_log2(max_height) + 1),
    })


class Centroid(wiring.Component):
    """Count, Σx, Σy and bounding box of the set pixels of each binary frame.

    Bit-exact with :func:`lanner.golden.centroid`, gate included; exact integers, no overflow
    up to the build's maximum frame. One record per well-formed frame, after its last pixel; an
    empty frame (or gate) gives all zeros. A malformed frame gives no record, only an ``error``
    pulse (``docs/malformed.md``).

    Parameters
    ----------
    max_width, max_height : int
        Largest frame accepted, in pixels (default 4096 × 4096).
    lanes : int
        Pixels per beat: 1, 2 or 4.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(pixel_layout(1, lanes)))``
        Binary pixels.
    o : ``Out(stream.Signature(moments_layout(max_width, max_height)))``
        One record per frame. The input stalls at a frame's last beat while the previous record
        has not been taken.
    gate : ``In(gate_layout(max_width, max_height))``
        Gate window ``(x, y, w, h)``; with ``gate_en``, only pixels inside it count. Sampled with
        each frame's first pixel.
    gate_en : ``In(1)``
        Apply the gate.
    error : ``Out(1)``
        Pulse: one cycle for each malformed frame.
    """

    def __init__(self, *, max_width=4096, max_height=4096, lanes=1, well_formed=False):
        self._well_formed = well_formed
        self._lanes = check_lanes(lanes)
        self._max_width = check_max_width(max_width, lanes)
        self._max_height = check_positive(max_height, "Maximum height")
        super().__init__({
            "i": In(stream.Signature(pixel_layout(1, lanes))),
            "o": Out(stream.Signature(moments_layout(max_width, max_height))),
            "gate": In(gate_layout(max_width, max_height)),
            "gate_en": In(1),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        n = self._lanes
        i, o = self.i, self.o
        m.submodules.position = position = FramePosition(max_beats=self._max_width // n,
                                                         max_lines=self._max_height,
                                                         well_formed=self._well_formed)
        layout = moments_layout(self._max_width, self._max_height)
        acc = Signal(layout)
        gate = Signal.like(self.gate)
        gate_en = Signal()

        m.d.comb += i.ready.eq(~(o.valid & ~o.ready & i.p.eof))
        accept = i.valid & i.ready
        follow(m, position, i)
        m.d.comb += self.error.eq(position.error)
        start = accept & i.p.sof
        cur_gate = Mux(start, self.gate.as_value(), gate.as_value())
        cur_gate = data.View(gate_layout(self._max_width, self._max_height), cur_gate)
        cur_gate_en = Mux(start, self.gate_en, gate_en)
        with m.If(start):
            m.d.sync += [gate.eq(self.gate), gate_en.eq(self.gate_en)]

        # This beat's set pixels, inside the gate.
        y = position.y
        x0 = position.x * n
        y_inside = (y >= cur_gate.y) & (y < cur_gate.y + cur_gate.h)
        counted = []
        for lane in range(n):
            x = x0 + lane
            inside = y_inside & (x >= cur_gate.x) & (x < cur_gate.x + cur_gate.w)
            counted.append(i.p.data[lane] & (~cur_gate_en | inside))
        hits = Cat(*counted)
        beat_count = sum(counted[lane] for lane in range(n))
        beat_sum_x = sum(Mux(counted[lane], x0 + lane, 0) for lane in range(n))
        first = Signal(range(n))
        last = Signal(range(n))
        for lane in reversed(range(n)):
            with m.If(counted[lane]):
                m.d.comb += first.eq(lane)
        for lane in range(n):
            with m.If(counted[lane]):
                m.d.comb += last.eq(lane)

        # Accumulators as they stand before this beat (zero at a frame's first beat).
        count = Mux(start, 0, acc.count)
        new = Signal(layout)
        m.d.comb += [
            new.count.eq(count + beat_count),
            new.sum_x.eq(Mux(start, 0, acc.sum_x) + beat_sum_x),
            new.sum_y.eq(Mux(start, 0, acc.sum_y) + beat_count * y),
            new.xmin.eq(Mux((count == 0) | (x0 + first < acc.xmin), x0 + first, acc.xmin)),
            new.xmax.eq(Mux((count == 0) | (x0 + last > acc.xmax), x0 + last, acc.xmax)),
            new.ymin.eq(Mux(count == 0, y, acc.ymin)),   # raster order: the first hit's line
            new.ymax.eq(y),
        ]
        with m.If(position.ok):
            with m.If(hits.any()):
                m.d.sync += acc.eq(new)
            with m.Elif(start):
                m.d.sync += acc.eq(0)

        with m.If(o.ready):
            m.d.sync += o.valid.eq(0)
        with m.If(position.done):
            m.d.sync += [o.valid.eq(1), o.p.eq(Mux(hits.any(), new.as_value(), Mux(start, 0, acc.as_value())))]
        return m
