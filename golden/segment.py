"""ROI segmentation, the twin of :mod:`lanner.rtl.segment` (``docs/system.md`` step 7).

On the captured ROI: bright and dark adaptive thresholds (window ``k``, offset ``c``), OR,
closing (joins the parts of the target), then recall with the captured binary ROI as marker
(drops the pieces the ROI thresholds found that the global threshold did not touch). The
silhouette's moments give the measurement: centroid and wingspan (bounding-box width).

:func:`segment` chains the operators' definitions; :func:`fast_segment` chains their exact fast
twins, and is what the per-frame system runs.
"""

from typing import NamedTuple

import numpy as np

from .centroid import Moments, centroid
from .morph import close, fast_close
from .recall import MAX_PASSES, fast_recall, recall
from .threshold import Polarity, adaptive_threshold, fast_adaptive_threshold


class Segmentation(NamedTuple):
    """Outcome of :func:`segment`.

    Members
    -------
    silhouette : numpy.ndarray
        The target's binary silhouette in ROI coordinates.
    passes : int
        Recall passes run.
    converged : bool
        Whether the recall wave converged within its cap.
    moments : Moments
        Of the silhouette, in ROI coordinates.
    """
    silhouette: np.ndarray
    passes: int
    converged: bool
    moments: Moments


def segment(gray_roi, marker_roi, k, c, max_passes=MAX_PASSES):
    """Segment the target in a captured ROI.

    Parameters
    ----------
    gray_roi : numpy.ndarray
        2-D uint8 ROI of the gray frame.
    marker_roi : numpy.ndarray
        2-D bool ROI of the global threshold's binary image, same shape.
    k, c : int
        The ROI thresholds' window and offset.
    max_passes : int
        Recall pass cap.
    """
    mask = close(adaptive_threshold(gray_roi, k, c, Polarity.BOTH))
    result = recall(marker_roi, mask, max_passes)
    return Segmentation(result.image, result.passes, result.converged, centroid(result.image))


def fast_segment(gray_roi, marker_roi, k, c, max_passes=MAX_PASSES):
    """:func:`segment`, bit for bit, by the operators' fast twins (each exact, see each)."""
    mask = fast_close(fast_adaptive_threshold(gray_roi, k, c, Polarity.BOTH))
    result = fast_recall(marker_roi, mask, max_passes)
    return Segmentation(result.image, result.passes, result.converged, centroid(result.image))
