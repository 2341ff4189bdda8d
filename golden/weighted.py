"""The contrast-weighted centroid, the twin of :mod:`lanner.rtl.weighted` (``docs/system.md``
step 8).

A silhouette's binary centroid counts every pixel alike, the blurred rim of the target as much
as its core, and the rim is not symmetric (a fuselage's shadow, a sunlit wing). Weighting each
silhouette pixel by how far its gray level stands from the sky behind the target follows the
target's coverage instead. On the renders (seed 0, 8-15 px wingspan) it took the centroid error
from 0.88 to 0.47 px RMS (``docs/eval.md``).

* The **background** is the mean gray level of the ROI's pixels outside the global binary image
  (the recall's marker), rounded half up: known once the ROI is captured, before the silhouette
  exists, so the weights can be taken as the silhouette streams out. With no such pixel it
  is 0.
* Each silhouette pixel has two weights, ``max(g - background, 0)`` (brighter than the sky) and
  ``max(background - g, 0)`` (darker); the **polarity** whose weights sum higher is the
  target's (bright on a tie), and its weights alone count: pixels of the other polarity (cloud
  texture the ROI grew into, a sunlit rim on a dark target) weigh nothing.
* The measurement is then ``x0 + Σw·x / Σw`` in 16 fraction bits, rounded half up as the binary
  one is (:mod:`lanner.golden.system`); with Σw = 0 (a silhouette at the background's level)
  the binary centroid stands.
"""

from typing import NamedTuple

import numpy as np

from . import _check

__all__ = ["Weighted", "background", "weighted_moments"]


class Weighted(NamedTuple):
    """The weighted moments of a silhouette.

    Members
    -------
    background : int
        The ROI's background gray level.
    weight : int
        Σw over the silhouette, of the chosen polarity (0: no weighted centroid).
    sum_x, sum_y : int
        Σw·x and Σw·y, in ROI coordinates.
    """
    background: int
    weight: int
    sum_x: int
    sum_y: int


def background(gray_roi, marker_roi):
    """The mean gray level of ``gray_roi`` where ``marker_roi`` is clear, rounded half up; 0
    when every pixel is marked.

    Parameters
    ----------
    gray_roi : numpy.ndarray
        2-D uint8 ROI of the gray frame.
    marker_roi : numpy.ndarray
        2-D bool ROI of the global binary image, same shape.
    """
    gray_roi, marker_roi = _pair(gray_roi, marker_roi, "marker_roi")
    outside = ~marker_roi
    count = int(outside.sum())
    if count == 0:
        return 0
    return (2 * int(gray_roi[outside].sum(dtype=np.int64)) + count) // (2 * count)


def weighted_moments(gray_roi, marker_roi, silhouette):
    """The contrast-weighted moments of ``silhouette`` (module docstring).

    Parameters
    ----------
    gray_roi : numpy.ndarray
        2-D uint8 ROI of the gray frame.
    marker_roi, silhouette : numpy.ndarray
        2-D bool ROIs of the global binary image and of the segmentation, same shape.

    Returns
    -------
    Weighted
    """
    gray_roi, marker_roi = _pair(gray_roi, marker_roi, "marker_roi")
    _, silhouette = _pair(gray_roi, silhouette, "silhouette")
    level = background(gray_roi, marker_roi)
    ys, xs = np.nonzero(silhouette)
    values = gray_roi[ys, xs].astype(np.int64) - level
    chosen = []
    for weights in (np.maximum(values, 0), np.maximum(-values, 0)):     # bright, dark
        chosen.append((int(weights.sum()), int((weights * xs).sum()), int((weights * ys).sum())))
    bright, dark = chosen
    return Weighted(level, *(bright if bright[0] >= dark[0] else dark))


def _pair(gray_roi, binary_roi, name):
    gray_roi = _check.gray_image(gray_roi, "gray_roi")
    binary_roi = _check.binary_image(binary_roi, name)
    if binary_roi.shape != gray_roi.shape:
        raise ValueError(f"{name} must have gray_roi's shape {gray_roi.shape}, "
                         f"not {binary_roi.shape}")
    return gray_roi, binary_roi
