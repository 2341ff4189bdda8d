"""Region-of-interest capture, the twin of :mod:`lanner.rtl.roi`."""

from typing import NamedTuple

import numpy as np

from . import _check

#: Default largest ROI side of a build, in pixels.
MAX_ROI = 128


class Window(NamedTuple):
    """A window in image coordinates: origin (column x, row y) and size."""
    x: int
    y: int
    w: int
    h: int


def clamp_window(window, shape, max_roi=MAX_ROI):
    """The part of ``window`` that a capture stores.

    The size is first cut to ``max_roi`` (keeping the origin), then the window is intersected with
    the image of ``shape`` (rows, columns). A window wholly outside gives size 0 (and origin 0).
    """
    x, y, w, h = (_check.integer(v, "window") for v in window)
    if w < 0 or h < 0:
        raise ValueError(f"window width and height must not be negative, not {w}, {h}")
    max_roi = _check.positive(max_roi, "max_roi")
    rows, cols = shape
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + min(w, max_roi), cols), min(y + min(h, max_roi), rows)
    if x1 <= x0 or y1 <= y0:
        return Window(0, 0, 0, 0)
    return Window(x0, y0, x1 - x0, y1 - y0)


def capture(image, window, max_roi=MAX_ROI):
    """Crop ``image`` to the clamped ``window``.

    Parameters
    ----------
    image : numpy.ndarray
        2-D uint8 (gray) or bool (binary) array.
    window : tuple of int
        ``(x, y, w, h)``; it may extend past the image.
    max_roi : int
        Largest ROI side of the build.

    Returns
    -------
    (numpy.ndarray, Window)
        The crop (possibly empty) and the window actually stored.
    """
    image = np.asarray(image)
    if image.ndim != 2 or image.size == 0:
        raise ValueError(f"image must be a non-empty 2-D array, not of shape {image.shape}")
    clamped = clamp_window(window, image.shape, max_roi)
    x, y, w, h = clamped
    return image[y:y + h, x:x + w], clamped
