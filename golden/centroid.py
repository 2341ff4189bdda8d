"""Centroid and bounding-box accumulator, the twin of :mod:`lanner.rtl.centroid`."""

from typing import NamedTuple

import numpy as np

from . import _check


class Moments(NamedTuple):
    """Exact integer moments of a binary image.

    Pixel (row i, column j) has x = j and y = i. An image with no set pixel has every member 0.

    Members
    -------
    count : int
        Number of set pixels.
    sum_x, sum_y : int
        Sums of their x and y.
    xmin, xmax, ymin, ymax : int
        Inclusive bounding box.
    """
    count: int
    sum_x: int
    sum_y: int
    xmin: int
    xmax: int
    ymin: int
    ymax: int

    @property
    def centroid(self):
        """(x, y) of the centroid as floats, or None for an empty image."""
        if self.count == 0:
            return None
        return self.sum_x / self.count, self.sum_y / self.count

    @property
    def width(self):
        """Bounding-box width in pixels (the wingspan of a silhouette); 0 when empty."""
        return self.xmax - self.xmin + 1 if self.count else 0


#: The moments of an image with no set pixel.
EMPTY = Moments(0, 0, 0, 0, 0, 0, 0)


def gated(image, gate):
    """``image`` with every pixel outside ``gate`` cleared (``gate`` None: unchanged).

    ``gate`` is ``(x, y, width, height)``: pixels with ``x <= j < x + width`` and
    ``y <= i < y + height`` are kept; it may extend past the image.
    """
    if gate is None:
        return image
    inside = np.zeros_like(image)
    inside[gate_slices(gate)] = True
    return image & inside


def gate_slices(gate):
    """The (rows, columns) slices of ``gate`` = ``(x, y, width, height)``, checked; as slices
    they stop at the image's edge by themselves."""
    if len(gate) != 4:
        raise ValueError(f"gate must be (x, y, width, height), not {gate!r}")
    gx, gy = (_check.integer(v, "gate origin") for v in gate[:2])
    gw, gh = (_check.integer(v, "gate size") for v in gate[2:])
    if gw < 0 or gh < 0:
        raise ValueError(f"gate width and height must not be negative, not {gw}, {gh}")
    return slice(max(gy, 0), max(gy + gh, 0)), slice(max(gx, 0), max(gx + gw, 0))


def centroid(image, gate=None):
    """Count, coordinate sums and bounding box of the set pixels of ``image``.

    Parameters
    ----------
    image : numpy.ndarray
        2-D bool array.
    gate : tuple of int, optional
        ``(x, y, width, height)``: only pixels with ``x <= j < x + width`` and
        ``y <= i < y + height`` count. The gate may extend past the image.

    Returns
    -------
    Moments

    Raises
    ------
    ValueError
        On a non-bool, non-2-D or empty image or a malformed gate.
    """
    image = gated(_check.binary_image(image), gate)
    ys, xs = np.nonzero(image)
    if len(xs) == 0:
        return EMPTY
    return Moments(len(xs), int(xs.sum()), int(ys.sum()),
                   int(xs.min()), int(xs.max()), int(ys.min()), int(ys.max()))
