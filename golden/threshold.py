"""Space-variant adaptive threshold, the twin of :mod:`lanner.rtl.threshold`.

A pixel ``p`` is *dark* when ``p <= mean - C``, where ``mean`` is the k×k box mean around it,
rounded half up, with the image border replicated (OpenCV's ``BORDER_REPLICATE``). It is *bright*
when the same holds on the inverted image ``255 - p``. The gateware compares without a divider::

    p <= round(S / k²) - C   <=>   2k²·(p + C) <= 2S + k²

where ``S`` is the box sum; both sides are exact integers.

:func:`adaptive_threshold` is the definition, written as the gateware computes it;
:func:`fast_adaptive_threshold` is its exact twin on OpenCV's integer box sum, in strips, which
the per-frame system runs (``docs/system.md``, "Speed").
"""

import enum

import cv2
import numpy as np

from . import _check
from ._strips import strips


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


#: Largest window of :func:`fast_adaptive_threshold`'s single-precision rounding argument.
FAST_MAX_K = 127


def fast_adaptive_threshold(image, k, c, polarity=Polarity.DARK):
    """:func:`adaptive_threshold`, bit for bit, in horizontal strips of a few OpenCV passes.

    Why it is exact, step by step:

    1. ``S = cv2.boxFilter(image, CV_16U or CV_32S, normalize=False, BORDER_REPLICATE)`` is the
       box sum of :func:`box_sum`: OpenCV sums rows, then runs column sums, in int32 (exact), and
       stores them saturated to the output type. The output is uint16 when ``255·k² <= 65535``
       (k <= 15), else int32, so nothing saturates.
    2. Strips: the sums of rows ``top .. top + n − 1`` read only the image rows within
       ``r = k // 2`` of them. Each strip is box-filtered as the image rows ``first .. last − 1``
       (:func:`~lanner.golden._strips.strips`), those rows within ``r`` that exist, and only
       its rows ``top .. top + n − 1`` are read. Where the halo is cut by the image's top or
       bottom, the filter's replicated border is the image's own first or last row, as in
       :func:`box_sum`; elsewhere a row read sums only rows of the strip, and the filter's
       border never enters. Every strip has all the image's columns, so across the columns the
       filter's border is the image's.
    3. The comparison ``2k²·(p + c) <= 2S + k²`` is ``p + c <= m`` with
       ``m = floor(S / k² + 1/2)``, the mean rounded half up (``p + c`` is an integer). k² is odd,
       so ``2S = (2n + 1)·k²`` has no solution: ``S / k²`` is never a tie, and stays at least
       ``1 / (2k²)`` away from every ``n + 1/2``.
    4. ``cv2.convertScaleAbs(S, alpha=1/k²)`` rounds ``S · alpha`` to the nearest uint8. In single
       precision ``S < 2**24`` is exact, and the two roundings (of ``1/k²`` and of the product)
       leave the product within about ``255 · 2**-23 = 3.04e-5`` of ``S / k²``, less than
       ``1 / (2k²)`` (``3.10e-5`` at k = 127): it rounds to ``m`` (:func:`rounded_mean`,
       checked in the tests for every S of every window up to 31, and next to every tie up to
       127). Larger windows take :func:`adaptive_threshold`.
    5. The bright test ``255 - p + c <= round((255k² - S) / k²)`` is ``p - c >= m``, because
       ``round(255 - S/k²) = 255 - m`` when there is no tie.
    6. So with ``v = m - p``: dark is ``v >= c``, bright ``-v >= c``, and both ``|v| >= c``.
       As ``|v| <= 255``, ``c > 255`` marks no pixel, and ``c <= -255`` (for both, ``c <= 0``)
       every pixel. Otherwise one exact uint8 difference decides (:func:`_difference`): for
       both ``|v|`` (``cv2.absdiff``) against ``c``; for one polarity, with ``u = v`` (dark) or
       ``-v`` (bright), ``u >= c`` is ``max(u, 0) >= c`` when ``c >= 1`` and
       ``max(-u, 0) <= -c`` when ``c <= 0``, both from the saturating ``cv2.subtract``.

    Parameters and result as :func:`adaptive_threshold`.
    """
    image = _check.gray_image(image)
    k = _check.window_size(k)
    c = _check.integer(c, "c")
    polarity = _polarity(polarity)
    if k > FAST_MAX_K:
        return adaptive_threshold(image, k, c, polarity)
    if c > 255 or c <= (0 if polarity == Polarity.BOTH else -255):
        return np.full(image.shape, c <= 0)
    compare, bound = (np.greater_equal, c) if c >= 1 else (np.less_equal, -c)
    rows, cols = image.shape
    r = k // 2
    depth, dtype = _sum_depth(k)
    height, parts = strips(rows, cols, r)
    # Buffers reused by every strip: no new full-frame array but the result.
    sums = np.empty((height + 2 * r, cols), dtype)
    mean, difference = np.empty((2, height, cols), np.uint8)
    out = np.empty(image.shape, bool)
    for top, n, first, last in parts:
        box = cv2.boxFilter(image[first:last], depth, (k, k), dst=sums[:last - first],
                            normalize=False, borderType=cv2.BORDER_REPLICATE)
        m = rounded_mean(box[top - first:top - first + n], k, dst=mean[:n])
        compare(_difference(m, image[top:top + n], polarity, c, difference[:n]), bound,
                out=out[top:top + n])
    return out


def _sum_depth(k):
    """The narrowest OpenCV depth, and its NumPy type, that holds every k×k box sum of uint8
    pixels."""
    return (cv2.CV_16U, np.uint16) if 255 * k * k <= 0xFFFF else (cv2.CV_32S, np.int32)


def rounded_mean(s, k, dst=None):
    """``floor(s / k² + 1/2)`` as uint8 for box sums ``s`` (of :func:`_sum_depth`), by
    ``cv2.convertScaleAbs`` (into ``dst`` if given); exact for odd k <= :data:`FAST_MAX_K`
    (see :func:`fast_adaptive_threshold`, step 4)."""
    return cv2.convertScaleAbs(s, dst=dst, alpha=1.0 / (k * k))


def _difference(mean, image, polarity, c, dst):
    """The uint8 difference, into ``dst``, that decides a pixel for ``−255 < c <= 255``
    (:func:`fast_adaptive_threshold`, step 6): ``|v|`` for BOTH, else ``max(u, 0)`` for
    ``c >= 1`` and ``max(−u, 0)`` for ``c <= 0``, with ``u = m − p`` (DARK) or ``p − m``
    (BRIGHT)."""
    if polarity == Polarity.BOTH:
        return cv2.absdiff(mean, image, dst=dst)
    if (polarity == Polarity.DARK) == (c >= 1):
        return cv2.subtract(mean, image, dst=dst)     # max(m − p, 0)
    return cv2.subtract(image, mean, dst=dst)         # max(p − m, 0)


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
