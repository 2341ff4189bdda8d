"""Space-variant adaptive threshold, the twin of :mod:`lanner.rtl.threshold`.

A pixel ``p`` is *dark* when ``p <= mean - C``, where ``mean`` is the k×k box mean around it,
rounded half up, with the image border replicated (OpenCV's ``BORDER_REPLICATE``). It is *bright*
when the same holds on the inverted image ``255 - p``. The gateware compares without a divider::

    p <= round(S / k²) - C   <=>   2k²·(p + C) <= 2S + k²

where ``S`` is the box sum; both sides are exact integers.
"""

import enum

import numpy as np

from . import _check


class Polarity(enum.IntFlag):
    """Which pixels the adaptive threshold marks: darker or brighter than their surround, or both.

    The values are the gateware's 2-bit runtime encoding.
    """
    DARK = 1
    BRIGHT = 2
    BOTH = 3


def box_sum(image, k):
    """Sum of each k×k window of ``image``, border replicated.

    Parameters
    ----------
    image : numpy.ndarray
        2-D uint8 array.
    k : int
        Window size, odd, at least 3. It may exceed the image.

    Returns
    -------
    numpy.ndarray
        int64 array of the image's shape.
    """
    image = _check.gray_image(image)
    k = _check.window_size(k)
    r = k // 2
    padded = np.pad(image.astype(np.int64), r, mode="edge")
    # Summed-area table with a zero row and column in front.
    sat = np.zeros((padded.shape[0] + 1, padded.shape[1] + 1), dtype=np.int64)
    sat[1:, 1:] = padded.cumsum(0).cumsum(1)
    rows, cols = image.shape
    return sat[k:k + rows, k:k + cols] - sat[:rows, k:k + cols] - sat[k:k + rows, :cols] + sat[:rows, :cols]


def _dark(p, s, k, c):
    k2 = k * k
    return 2 * k2 * (p + c) <= 2 * s + k2


def adaptive_threshold(image, k, c, polarity=Polarity.DARK):
    """Mark the pixels darker (or brighter) than their k×k surround by at least ``c``.

    Parameters
    ----------
    image : numpy.ndarray
        2-D uint8 gray image.
    k : int
        Window size, odd, at least 3. It may exceed the image (the border is replicated).
    c : int
        Offset: a dark pixel satisfies ``p <= mean - c``. Any integer; negative values mark pixels
        slightly brighter than the mean as dark too, as in OpenCV.
    polarity : Polarity or str
        ``DARK``, ``BRIGHT`` or ``BOTH`` (the OR of the two), or their lower-case names.

    Returns
    -------
    numpy.ndarray
        2-D bool array of the image's shape.

    Raises
    ------
    ValueError
        On a non-uint8, non-2-D or empty image, an even or too small ``k``, a non-integer ``c``
        or an unknown polarity.
    """
    image = _check.gray_image(image)
    k = _check.window_size(k)
    c = _check.integer(c, "c")
    polarity = _polarity(polarity)
    p = image.astype(np.int64)
    s = box_sum(image, k)
    out = np.zeros(image.shape, dtype=bool)
    if polarity & Polarity.DARK:
        out |= _dark(p, s, k, c)
    if polarity & Polarity.BRIGHT:
        out |= _dark(255 - p, 255 * k * k - s, k, c)
    return out


def _polarity(polarity):
    if isinstance(polarity, str):
        try:
            return Polarity[polarity.upper()]
        except KeyError:
            pass
    elif isinstance(polarity, (int, Polarity)) and not isinstance(polarity, bool):
        if polarity in (1, 2, 3):
            return Polarity(polarity)
    raise ValueError(f"polarity must be one of 'dark', 'bright', 'both', not {polarity!r}")
