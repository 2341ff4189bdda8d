"""Local contrast of small targets against opposite neighbour pairs, the twin of
:mod:`lanner.rtl.contrast` (``docs/kernels.md``, "Local contrast").

Around each pixel sit nine s×s *cells* on a 3×3 grid of pitch ``d``: the centre cell, of sum
``C``, and eight neighbours. The four opposite pairs, directions (0, 1), (1, 1), (1, 0), (1, -1)
and their negations, have sums ``V_k = C(y + dy·d, x + dx·d) + C(y − dy·d, x − dx·d)``. The
scores, in units of ``2s²`` per grey level, are::

    B = 2C − max_k V_k      (bright: the centre above both cells of every pair)
    D = min_k V_k − 2C      (dark)

An edge or a linear gradient puts the centre between the two cells of some pair, so one of the
scores is at most 0 there: only a blob smaller than about ``d`` scores high. The threshold
``c_l`` is in half grey levels; ``B / (2s²) >= c_l / 2`` is, without a division::

    bright:  B >= c_l·s²   <=>   V_k <= 2C − c_l·s²  for every k
    dark:    D >= c_l·s²   <=>   V_k >= 2C + c_l·s²  for every k

Border: the cells are taken inside the window of side ``2d + s`` centred on the pixel, with the
image border replicated (OpenCV's ``BORDER_REPLICATE`` applied to the image, not to the cell
sums): a cell reaching past the border sums replicated pixels. This is what the shared window
generator gives (``docs/borders.md``).

:func:`contrast` is the definition, written as the gateware computes it; :func:`fast_contrast` is
its exact twin on OpenCV's integer box sums, which the per-frame system will run.
"""

import functools
import operator

import cv2
import numpy as np

from . import _check
from .threshold import Polarity, _polarity

__all__ = ["DIRECTIONS", "contrast", "contrast_scores", "fast_contrast", "window_side"]

#: (dy, dx) of one cell of each opposite pair; the other cell is at (−dy, −dx).
DIRECTIONS = ((0, 1), (1, 1), (1, 0), (1, -1))


def _check_geometry(s, d):
    s = _check.integer(s, "s")
    if s < 1 or s % 2 == 0:
        raise ValueError(f"s must be an odd integer of at least 1, not {s}")
    return s, _check.positive(d, "d")


def window_side(s, d):
    """Side of the window that holds all nine cells: ``2d + s``."""
    s, d = _check_geometry(s, d)
    return 2 * d + s


def _cells(image, s, d):
    """The cell sums around every pixel, keyed by the cell's offset (oy, ox), oy and ox in
    (−d, 0, d), as the gateware forms them: in each column of the replicated window the sums of
    the s pixels of the top, middle and bottom cell rows, then sums of s of those."""
    h, r = s // 2, d + s // 2
    rows, cols = image.shape
    padded = np.pad(image.astype(np.int64), r, mode="edge")
    column_sums = {oy: sum(padded[r + oy + i:r + oy + i + rows] for i in range(-h, h + 1))
                   for oy in (-d, 0, d)}
    return {(oy, ox): sum(column_sums[oy][:, r + ox + j:r + ox + j + cols]
                          for j in range(-h, h + 1))
            for oy in (-d, 0, d) for ox in (-d, 0, d)}


def _pairs(cell, d, add=operator.add):
    """The four pair sums V_k (a list) of ``cell(oy, ox)``, the cell sums."""
    return [add(cell(dy * d, dx * d), cell(-dy * d, -dx * d)) for dy, dx in DIRECTIONS]


def _sum_depth(s):
    """The narrowest OpenCV depth that holds every pair sum plus the margin's size, ``510·s² +
    511·s²`` at most."""
    return cv2.CV_16U if 1021 * s * s <= 0xFFFF else cv2.CV_32S


def _margin(c_l, s):
    """``c_l·s²``, cut to ±511·s²: the scores lie within ±510·s², so the cut decides every pixel
    as before, and the margin stays inside int64 whatever ``c_l``."""
    return min(max(c_l, -511), 511) * s * s


def contrast_scores(image, s=3, d=3):
    """The bright and dark scores ``B = 2C − max_k V_k`` and ``D = min_k V_k − 2C``.

    Parameters
    ----------
    image : numpy.ndarray
        2-D uint8 gray image.
    s : int
        Cell side, odd, at least 1.
    d : int
        Distance between the centres of neighbouring cells, at least 1 (cells overlap when
        ``d < s``). The window, ``2d + s``, may exceed the image.

    Returns
    -------
    tuple of numpy.ndarray
        ``(B, D)``, int64 arrays of the image's shape, in units of ``2s²`` per grey level.
    """
    image = _check.gray_image(image)
    s, d = _check_geometry(s, d)
    cells = _cells(image, s, d)
    pairs = _pairs(lambda oy, ox: cells[oy, ox], d)
    twice = 2 * cells[0, 0]
    return twice - np.maximum.reduce(pairs), np.minimum.reduce(pairs) - twice


def contrast(image, s=3, d=3, c_l=7, polarity=Polarity.BOTH):
    """Mark the pixels whose centre cell is brighter (or darker) than both cells of every
    opposite pair by at least ``c_l / 2`` grey levels.

    Parameters
    ----------
    image : numpy.ndarray
        2-D uint8 gray image.
    s, d : int
        Cell side (odd, at least 1) and cell distance (at least 1), as :func:`contrast_scores`.
    c_l : int
        Threshold in half grey levels (7: 3.5 grey levels). Any integer; at 0 or below flat sky
        is marked too.
    polarity : Polarity or str
        ``BRIGHT`` (``B >= c_l·s²``), ``DARK`` (``D >= c_l·s²``) or ``BOTH`` (either), or their
        lower-case names.

    Returns
    -------
    numpy.ndarray
        2-D bool array of the image's shape.

    Raises
    ------
    ValueError
        On a non-uint8, non-2-D or empty image, an even or non-positive ``s``, a non-positive
        ``d``, a non-integer ``c_l`` or an unknown polarity.
    """
    image = _check.gray_image(image)
    s, d = _check_geometry(s, d)
    c_l = _check.integer(c_l, "c_l")
    polarity = _polarity(polarity)
    cells = _cells(image, s, d)
    pairs = _pairs(lambda oy, ox: cells[oy, ox], d)
    twice, margin = 2 * cells[0, 0], _margin(c_l, s)
    out = np.zeros(image.shape, dtype=bool)
    if polarity & Polarity.BRIGHT:
        out |= np.logical_and.reduce([v <= twice - margin for v in pairs])
    if polarity & Polarity.DARK:
        out |= np.logical_and.reduce([v >= twice + margin for v in pairs])
    return out


def fast_contrast(image, s=3, d=3, c_l=7, polarity=Polarity.BOTH):
    """:func:`contrast`, bit for bit, on one OpenCV box filter and array slices.

    Why it is exact:

    1. The image is padded by ``d`` on every side with ``cv2.copyMakeBorder(BORDER_REPLICATE)``
       and box-filtered (``cv2.boxFilter``, ``normalize=False``, ``BORDER_REPLICATE``): OpenCV
       sums in int32 and stores the sums, at most ``255·s²``, in uint16 (or int32 for
       ``s > 11``), so they are exact. Replicating a replicated image is replicating the image
       (the nearest pixel of the padded image outside it is a copy of the nearest pixel of the
       image), so the box sum at padded position ``(y + d + oy, x + d + ox)`` for
       ``|oy|, |ox| <= d`` sums exactly the pixels of the cell at ``(oy, ox)`` in the replicated
       window of :func:`contrast`.
    2. The pair sums and ``2C`` (``cv2.add``, saturating) are at most ``510·s²``, and with the
       margin's size ``|c_l·s²| <= 511·s²`` added at most ``1021·s²``, which the depth holds
       (:func:`_sum_depth`): nothing saturates. ``cv2.max`` and ``cv2.min`` are exact.
    3. ``V_k <= 2C − c_l·s²`` for every k is ``max_k V_k <= 2C − c_l·s²``, i.e.
       ``B >= c_l·s²``; the dark test likewise with ``min_k V_k``. Each is compared with the
       margin's size added to the side it belongs to (``max_k V_k + c_l·s² <= 2C`` for
       ``c_l >= 0``, ``max_k V_k <= 2C + |c_l|·s²`` below), so that no value is negative and
       the comparisons stay in the sums' own unsigned depth.

    Parameters and result as :func:`contrast`.
    """
    image = _check.gray_image(image)
    s, d = _check_geometry(s, d)
    c_l = _check.integer(c_l, "c_l")
    polarity = _polarity(polarity)
    rows, cols = image.shape
    padded = cv2.copyMakeBorder(image, d, d, d, d, cv2.BORDER_REPLICATE)
    box = cv2.boxFilter(padded, _sum_depth(s), (s, s), normalize=False,
                        borderType=cv2.BORDER_REPLICATE)
    pairs = _pairs(lambda oy, ox: box[d + oy:d + oy + rows, d + ox:d + ox + cols],
                   d, add=cv2.add)
    centre = box[d:d + rows, d:d + cols]
    twice = cv2.add(centre, centre)
    margin = _margin(c_l, s)

    def at_most(low, high):
        """``low + margin <= high``, the margin's size added to the side that keeps both >= 0
        (NumPy: OpenCV takes a small array beside a number for a scalar)."""
        return low + margin <= high if margin >= 0 else low <= high + -margin

    out = np.zeros(image.shape, dtype=bool)
    if polarity & Polarity.BRIGHT:
        out |= at_most(functools.reduce(cv2.max, pairs), twice)
    if polarity & Polarity.DARK:
        out |= at_most(twice, functools.reduce(cv2.min, pairs))
    return out
