"""3×3 binary morphology, the twin of :mod:`lanner.rtl.morph`.

Pixels outside the image are ignored, as with OpenCV's default border: they count as 0 for
dilation and as 1 for erosion.

:func:`close` is the definition; :func:`fast_close` is OpenCV's closing, which the per-frame system
runs (``docs/system.md``, "Speed").
"""

import cv2
import numpy as np

from . import _check


def _neighbourhood(image, fill, reduce):
    padded = np.pad(image, 1, mode="constant", constant_values=fill)
    rows, cols = image.shape
    out = padded[1:1 + rows, 1:1 + cols].copy()
    for di in range(3):
        for dj in range(3):
            out = reduce(out, padded[di:di + rows, dj:dj + cols])
    return out


def dilate(image):
    """3×3 square dilation of a binary image.

    Parameters
    ----------
    image : numpy.ndarray
        2-D bool array.

    Returns
    -------
    numpy.ndarray
        2-D bool array: a pixel is set when any pixel of its 3×3 neighbourhood inside the image is.
    """
    image = _check.binary_image(image)
    return _neighbourhood(image, False, np.logical_or)


def erode(image):
    """3×3 square erosion of a binary image.

    Parameters
    ----------
    image : numpy.ndarray
        2-D bool array.

    Returns
    -------
    numpy.ndarray
        2-D bool array: a pixel is set when every pixel of its 3×3 neighbourhood inside the image is.
    """
    image = _check.binary_image(image)
    return _neighbourhood(image, True, np.logical_and)


def close(image):
    """3×3 closing (dilation, then erosion) of a binary image; joins parts of a target."""
    return erode(dilate(image))


_SQUARE = np.ones((3, 3), np.uint8)


def fast_close(image):
    """:func:`close`, bit for bit, by ``cv2.morphologyEx(MORPH_CLOSE)`` with a 3×3 square.

    The same operator: OpenCV's dilation and erosion take the maximum and the minimum over the
    3×3 neighbourhood, and their default border (``morphologyDefaultBorderValue``) is the
    neutral element of each, so pixels outside the image are ignored as :func:`close` ignores
    them. On 0/1 bytes the result is 0/1 bytes, viewed as bool without a copy.
    """
    image = _check.binary_image(image)
    return cv2.morphologyEx(image.view(np.uint8), cv2.MORPH_CLOSE, _SQUARE).view(bool)
