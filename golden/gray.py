"""Colour to gray conversion, the twin of :mod:`lanner.rtl.gray`."""

import cv2
import numpy as np

#: Integer BT.601 weights of OpenCV 5 (``cv2.COLOR_BGR2GRAY``) on a 2**15 scale.
WEIGHT_R, WEIGHT_G, WEIGHT_B = 9798, 19235, 3735
SHIFT = 15


def gray(bgr):
    """Convert a BGR image to gray exactly as OpenCV 5 does.

    ``(9798 R + 19235 G + 3735 B + 16384) >> 15``, exact over all 2**24 inputs.

    Parameters
    ----------
    bgr : numpy.ndarray
        uint8 array of shape (rows, columns, 3), channels in OpenCV's B, G, R order.

    Returns
    -------
    numpy.ndarray
        uint8 array of shape (rows, columns).

    Raises
    ------
    ValueError
        If ``bgr`` is not a non-empty uint8 array of shape (rows, columns, 3).
    """
    bgr = _check_bgr(bgr)
    b, g, r = (bgr[..., i].astype(np.int32) for i in range(3))
    y = (WEIGHT_R * r + WEIGHT_G * g + WEIGHT_B * b + (1 << (SHIFT - 1))) >> SHIFT
    return y.astype(np.uint8)


def fast_gray(bgr):
    """:func:`gray`, bit for bit, by ``cv2.cvtColor(COLOR_BGR2GRAY)``.

    OpenCV 5 converts 8-bit BGR with these very weights and rounding in fixed point; the
    conversion works on each pixel alone, and the tests check it on all 2**24 colours.
    """
    return cv2.cvtColor(_check_bgr(bgr), cv2.COLOR_BGR2GRAY)


def _check_bgr(bgr):
    bgr = np.asarray(bgr)
    if bgr.dtype != np.uint8:
        raise ValueError(f"bgr must be a uint8 array, not {bgr.dtype}")
    if bgr.ndim != 3 or bgr.shape[2] != 3:
        raise ValueError(f"bgr must have shape (rows, columns, 3), not {bgr.shape}")
    if bgr.size == 0:
        raise ValueError(f"bgr must not be empty, not of shape {bgr.shape}")
    return bgr
