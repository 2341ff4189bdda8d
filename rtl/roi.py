"""Region-of-interest capture into block RAM, the twin of :mod:`lanner.golden.roi`."""

from amaranth.hdl import *
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out
from amaranth.utils import ceil_log2

from ..golden.roi import MAX_ROI
from .compare import greater_than
from .frame import FramePosition, follow
from .stream import pixel_layout
from .window import check_positive

__all__ = ["RoiCapture", "window_layout", "MAX_ROI"]


def window_layout(max_width, max_height):
    """A window: origin (may lie outside the frame) and size."""
    return data.StructLayout({
        "x": signed(ceil_log2(max_width) + 2), "y": signed(ceil_log2(max_height) + 2),
        "w": unsigned(ceil_log2(max_width) + 1), "h": unsigned(ceil_log2(max_height) + 1),
    })


class _Phase(enum.Enum, shape=1):
    CAPTURE = 0
    REPLAY = 1


class RoiCapture(wiring.Component):
    """Stores a runtime window of each frame as it streams by, then replays it as a frame.

    The window is cut to ``max_roi`` and clamped to the image exactly as
    :func:`lanner.golden.roi.clamp_window`. After a well-formed frame's last pixel it reports the
    window stored and replays its pixels as a frame of that size (none if it is empty); the input
    waits meanwhile. A malformed frame gives an ``error`` pulse and neither.

    Parameters
    ----------
    bits : int
        Bits per pixel (8 for gray, 1 for binary; the top stores 9, the gray and its mark).
    max_roi : int
        Largest ROI side; the memory holds ``max_roi`` × ``max_roi`` pixels.
    max_width, max_height : int
        Largest frame accepted.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(pixel_layout(bits)))``
        Frames.
    window : ``In(window_layout(max_width, max_height))``
        ``(x, y, w, h)`` of the ROI, sampled with each frame's first pixel.
    captured : ``Out(stream.Signature(window_layout(max_width, max_height)))``
        The window actually stored, one per frame, before its replay.
    o : ``Out(stream.Signature(pixel_layout(bits)))``
        The stored ROI as a frame.
    error : ``Out(1)``
        Pulse: one cycle for each malformed frame.
    """

    def __init__(self, *, bits=8, max_roi=MAX_ROI, max_width=4096, max_height=4096,
                 well_formed=False):
        self._well_formed = well_formed
        self._bits = check_positive(bits, "Pixel width")
        self._max_roi = check_positive(max_roi, "Maximum ROI")
        self._max_width = check_positive(max_width, "Maximum width")
        self._max_height = check_positive(max_height, "Maximum height")
        layout = window_layout(max_width, max_height)
        super().__init__({
            "i": In(stream.Signature(pixel_layout(bits))),
            "window": In(layout),
            "captured": Out(stream.Signature(layout)),
            "o": Out(stream.Signature(pixel_layout(bits))),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        roi = self._max_roi
        i, o = self.i, self.o
        m.submodules.pixels = pixels = Memory(shape=self._bits, depth=roi * roi, init=[])
        wr, rd = pixels.write_port(), pixels.read_port()
        m.submodules.position = position = FramePosition(max_beats=self._max_width,
                                                         max_lines=self._max_height,
                                                         well_formed=self._well_formed)
        layout = window_layout(self._max_width, self._max_height)
        phase = Signal(_Phase)

        # --- capture ---------------------------------------------------------------------------
        finishing = Signal()            # the frame has ended: the record is worked out next
        m.d.comb += i.ready.eq((phase == _Phase.CAPTURE) & ~self.captured.valid & ~finishing)
        accept = i.valid & i.ready
        follow(m, position, i)
        m.d.comb += self.error.eq(position.error)
        start = accept & i.p.sof
        # The window cut to the maximum ROI, in frame coordinates: [x0, x1) × [y0, y1).
        x0, y0, x1, y1 = (Signal(signed(layout["x"].shape.width + 2), name=n)
                          for n in ("x0", "y0", "x1", "y1"))
        w = self.window
        cut_w = Mux(greater_than(w.w, roi), roi, w.w)
        cut_h = Mux(greater_than(w.h, roi), roi, w.h)
        with m.If(start):
            m.d.sync += [
                x0.eq(w.x), y0.eq(w.y),
                x1.eq(w.x + cut_w), y1.eq(w.y + cut_h),
            ]
        cur_x0 = Mux(start, w.x, x0)
        cur_y0 = Mux(start, w.y, y0)
        cur_x1 = Mux(start, w.x + cut_w, x1)
        cur_y1 = Mux(start, w.y + cut_h, y1)
        x, y = position.x, position.y
        inside = (x >= cur_x0) & (x < cur_x1) & (y >= cur_y0) & (y < cur_y1)
        # Stored at (y - max(y0, 0)) · max_roi + (x - max(x0, 0)).
        col = Signal(range(roi))
        row_base = Signal(range(roi * roi))
        row_hit = Signal()       # this line has stored a pixel
        cur_row_base = Mux(start, 0, row_base)
        m.d.comb += [
            wr.addr.eq(cur_row_base + Mux(start, 0, col)),
            wr.data.eq(i.p.data[0]),
            wr.en.eq(position.ok & inside),
        ]
        with m.If(position.ok):
            with m.If(start):
                m.d.sync += [row_base.eq(0), row_hit.eq(0), col.eq(0)]
            with m.If(inside):
                m.d.sync += [col.eq(Mux(start, 0, col) + 1), row_hit.eq(1)]
            with m.If(i.p.eol):
                m.d.sync += [col.eq(0), row_hit.eq(0)]
                with m.If(row_hit | inside):
                    m.d.sync += row_base.eq(cur_row_base + roi)

        # At the end: the stored window, clamped to the frame (width from the first line). A
        # cycle after the last pixel, from registers only: the window's adders stay out of the
        # path (timing).
        end_width = Signal(range(self._max_width + 1))
        end_height = Signal(range(self._max_height + 1))
        with m.If(position.done):
            m.d.sync += [finishing.eq(1),
                         end_width.eq(Mux(position.first_line, position.x, position.last_x) + 1),
                         end_height.eq(position.y + 1)]
        cx0 = Mux(x0[-1], 0, x0)
        cy0 = Mux(y0[-1], 0, y0)
        cx1 = Mux(x1 > end_width, end_width, x1)
        cy1 = Mux(y1 > end_height, end_height, y1)
        empty = (cx1 <= cx0) | (cy1 <= cy0)
        size_w = Signal.like(self.captured.p.w)
        size_h = Signal.like(self.captured.p.h)
        with m.If(self.captured.ready):
            m.d.sync += self.captured.valid.eq(0)
        with m.If(finishing):
            m.d.sync += [
                finishing.eq(0),
                self.captured.valid.eq(1),
                self.captured.p.x.eq(Mux(empty, 0, cx0)),
                self.captured.p.y.eq(Mux(empty, 0, cy0)),
                self.captured.p.w.eq(Mux(empty, 0, cx1 - cx0)),
                self.captured.p.h.eq(Mux(empty, 0, cy1 - cy0)),
                size_w.eq(Mux(empty, 0, cx1 - cx0)),
                size_h.eq(Mux(empty, 0, cy1 - cy0)),
            ]
            with m.If(~empty):
                m.d.sync += phase.eq(_Phase.REPLAY)

        # --- replay, one pixel per clock -------------------------------------------------------
        rx = Signal(range(roi + 1))
        ry = Signal(range(roi + 1))
        base = Signal(range(roi * roi + roi))
        out_valid = Signal()
        markers = Signal(3)
        advance = ~out_valid | o.ready
        m.d.comb += [
            rd.addr.eq(base + rx),
            rd.en.eq(advance),
            o.valid.eq(out_valid),
            o.p.data[0].eq(rd.data),
            Cat(o.p.sof, o.p.eol, o.p.eof).eq(markers),
        ]
        with m.If(position.done):
            m.d.sync += [rx.eq(0), ry.eq(0), base.eq(0), out_valid.eq(0)]
        with m.If((phase == _Phase.REPLAY) & advance):
            with m.If(ry != size_h):               # ry counts up to size_h: != is <
                last_col = rx == size_w - 1
                m.d.sync += [
                    out_valid.eq(1),
                    markers.eq(Cat((rx == 0) & (ry == 0), last_col, last_col & (ry == size_h - 1))),
                    rx.eq(Mux(last_col, 0, rx + 1)),
                    ry.eq(ry + last_col),
                    base.eq(base + Mux(last_col, roi, 0)),
                ]
            with m.Else():
                m.d.sync += [out_valid.eq(0), phase.eq(_Phase.CAPTURE)]
        return m
