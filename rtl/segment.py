"""ROI segmentation: thresholds, closing, recall and moments on a captured ROI.

The twin of :mod:`lanner.golden.segment`: the gray ROI runs through the adaptive threshold (both
polarities) and the closing into the recall's mask; the binary ROI is its marker; the silhouette
goes out and, through a centroid accumulator, its moments. Inside the top the segmentation is not
standalone: it runs after the frame, when the global threshold and centroid are idle, so it
borrows them (:class:`~lanner.rtl.threshold.SharedThreshold`,
:class:`~lanner.rtl.stream.FrameMerge`) and keeps only the closing and the recall.
"""

from amaranth.hdl import *
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from ..golden.threshold import Polarity
from .centroid import Centroid, moments_layout
from .morph import Morph
from .recall import MAX_PASSES, Recall, status_layout
from .roi import MAX_ROI
from .stream import Broadcast, pixel_layout
from .threshold import AdaptiveThreshold
from .window import check_positive, check_window_size

__all__ = ["RoiSegment"]


class RoiSegment(wiring.Component):
    """The target's silhouette and moments in a captured ROI.

    Parameters
    ----------
    k : int
        Largest window of the ROI thresholds (build parameter; standalone only).
    max_roi : int
        Largest ROI side.
    standalone : bool
        With its own threshold and centroid (``gray``, ``c``, ``window``, ``moments``), or
        without (the top's): then it takes the thresholded ROI, both polarities with the ROI's
        window and offset, as ``mask``, and its moments are the caller's to take from
        ``silhouette``.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    gray : ``In(stream.Signature(pixel_layout(8)))``
        The gray ROI, as a frame (standalone).
    mask : ``In(stream.Signature(pixel_layout(1)))``
        The thresholded gray ROI (not standalone).
    marker : ``In(stream.Signature(pixel_layout(1)))``
        The binary ROI of the global threshold, same size.
    c : ``In(signed(9))``
        Offset of the ROI thresholds (standalone).
    window : ``In(range(k + 1), init=k)``
        Window of the ROI thresholds, odd, 3 to ``k`` (standalone).
    max_passes : ``In(8)``
        Recall pass cap.
    silhouette : ``Out(stream.Signature(pixel_layout(1)))``
        The silhouette, as a frame.
    status : ``Out(stream.Signature(status_layout))``
        Recall passes and convergence, one per ROI.
    moments : ``Out(stream.Signature(moments_layout(max_roi, max_roi)))``
        The silhouette's moments in ROI coordinates, one per ROI (standalone).
    error : ``Out(1)``
        Pulse on malformed input in any stage.
    """

    def __init__(self, *, k=None, max_roi=MAX_ROI, standalone=True, well_formed=False):
        self._well_formed = well_formed
        self._standalone = bool(standalone)
        if standalone:
            self._k = check_window_size(k)
        elif k is not None:
            raise ValueError(f"Window size k belongs to the ROI thresholds, which only a "
                             f"standalone segmentation has, not k={k!r}")
        self._max_roi = check_positive(max_roi, "Maximum ROI")
        members = {
            "marker": In(stream.Signature(pixel_layout(1))),
            "max_passes": In(8, init=MAX_PASSES),
            "silhouette": Out(stream.Signature(pixel_layout(1))),
            "status": Out(stream.Signature(status_layout)),
            "error": Out(1),
        }
        if standalone:
            members.update({
                "gray": In(stream.Signature(pixel_layout(8))), "c": In(signed(9)),
                "window": In(range(self._k + 1), init=self._k),
                "moments": Out(stream.Signature(moments_layout(max_roi, max_roi))),
            })
        else:
            members["mask"] = In(stream.Signature(pixel_layout(1)))
        super().__init__(members)

    def elaborate(self, platform):
        m = Module()
        roi = self._max_roi
        checks = dict(well_formed=self._well_formed)
        m.submodules.close = closing = Morph(operation="close", max_width=roi, **checks)
        m.submodules.recall = recall = Recall(max_width=roi, max_height=roi, **checks)
        wiring.connect(m, closing.o, recall.mask)
        wiring.connect(m, wiring.flipped(self.marker), recall.marker)
        wiring.connect(m, recall.status, wiring.flipped(self.status))
        m.d.comb += recall.max_passes.eq(self.max_passes)
        errors = closing.error | recall.error
        if self._standalone:
            m.submodules.threshold = threshold = AdaptiveThreshold(max_width=roi, k=self._k,
                                                                   **checks)
            m.submodules.split = split = Broadcast(pixel_layout(1))
            m.submodules.centroid = centroid = Centroid(max_width=roi, max_height=roi, **checks)
            m.d.comb += [threshold.c.eq(self.c), threshold.window.eq(self.window),
                         threshold.polarity.eq(Polarity.BOTH)]
            wiring.connect(m, wiring.flipped(self.gray), threshold.i)
            wiring.connect(m, threshold.o, closing.i)
            wiring.connect(m, recall.o, split.i)
            wiring.connect(m, split.o[0], wiring.flipped(self.silhouette))
            wiring.connect(m, split.o[1], centroid.i)
            wiring.connect(m, centroid.o, wiring.flipped(self.moments))
            errors |= threshold.error | centroid.error
        else:
            wiring.connect(m, wiring.flipped(self.mask), closing.i)
            wiring.connect(m, recall.o, wiring.flipped(self.silhouette))
        m.d.comb += self.error.eq(errors)
        return m
