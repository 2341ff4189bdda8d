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

The *score* of a pixel (:func:`score`) is the larger of the enabled scores and 0, shifted right
by :data:`SCORE_SHIFT` and cut to 8 bits: how far its cell stands out. The blob stage keeps the
largest score of each blob, its peak, to choose the acquisition candidate (``docs/system.md``
step 3).

:func:`contrast` and :func:`score` are the definitions, written as the gateware computes them;
:func:`fast_contrast` and :func:`fast_score` are their exact twins on OpenCV's integer box sums,
in strips, and :func:`fast_contrast_and_score` gives both from one pass, as the per-frame system
runs them (:func:`contrast_and_score` being its definition).
"""

import operator

import cv2
import numpy as np

from . import _check
from ._strips import strips
from .threshold import Polarity, _polarity

__all__ = ["DIRECTIONS", "FAST_MAX_S", "SCORE_SHIFT", "contrast", "contrast_and_score",
           "contrast_scores", "fast_contrast", "fast_contrast_and_score", "fast_score", "score",
           "window_side"]

#: (dy, dx) of one cell of each opposite pair; the other cell is at (−dy, −dx).
DIRECTIONS = ((0, 1), (1, 1), (1, 0), (1, -1))

#: A score's unit is ``2^SCORE_SHIFT`` of the scores' ``1/(2s²)`` grey level: 4/9 of a grey
#: level at s = 3, so that 8 bits reach 113 grey levels, more than any target's contrast seen
#: in the renders or the real clips (``docs/kernels.md``, "Local contrast").
SCORE_SHIFT = 3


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


def score(image, s=3, d=3, polarity=Polarity.BOTH):
    """The score of every pixel: ``min(max(B, D, 0) >> SCORE_SHIFT, 255)``, with B counted only
    for the bright polarity and D only for the dark one.

    Parameters
    ----------
    image : numpy.ndarray
        2-D uint8 gray image.
    s, d : int
        Cell side (odd, at least 1) and cell distance (at least 1), as :func:`contrast_scores`.
    polarity : Polarity or str
        Which scores count: ``BRIGHT`` B, ``DARK`` D, ``BOTH`` the larger, or their names.

    Returns
    -------
    numpy.ndarray
        2-D uint8 array of the image's shape.
    """
    image = _check.gray_image(image)
    s, d = _check_geometry(s, d)
    polarity = _polarity(polarity)
    bright, dark = contrast_scores(image, s, d)
    best = np.zeros(image.shape, np.int64)
    if polarity & Polarity.BRIGHT:
        best = np.maximum(best, bright)
    if polarity & Polarity.DARK:
        best = np.maximum(best, dark)
    return np.minimum(best >> SCORE_SHIFT, 255).astype(np.uint8)


def contrast_and_score(image, s=3, d=3, c_l=7, polarity=Polarity.BOTH):
    """``(contrast(...), score(...))`` of one image: the system's contrast stage, defined."""
    return contrast(image, s, d, c_l, polarity), score(image, s, d, polarity)


#: Largest cell side of :func:`fast_contrast`'s int32 sums (``511·s² <= 2³¹ − 1``); larger
#: cells take :func:`contrast`.
FAST_MAX_S = 2049

def _score_depth(s):
    """The OpenCV depth and NumPy type of :func:`fast_contrast`'s sums and scores: int16 when
    the pair sums, the scores and the cut margin, all within ±511·s², fit (s <= 7), else
    int32."""
    return (cv2.CV_16S, np.int16) if 511 * s * s <= 0x7FFF else (cv2.CV_32S, np.int32)


def fast_contrast(image, s=3, d=3, c_l=7, polarity=Polarity.BOTH):
    """:func:`contrast`, bit for bit, in horizontal strips of OpenCV passes.

    Why it is exact:

    1. Strips: the rows ``top .. top + n − 1`` of the result depend only on the image rows
       within ``r = d + s // 2`` of them (the cells' rows), replicated past the image's top and
       bottom. Each strip of rows (:func:`~lanner.golden._strips.strips`) is copied with ``r``
       rows of halo either side and ``d`` columns either side (``cv2.copyMakeBorder``,
       ``BORDER_REPLICATE``), the halo taken from the image where it exists: only rows past the
       image's own edge are replicated, from its own first or last row.
    2. That copy is box-filtered (``cv2.boxFilter``, ``normalize=False``, ``BORDER_REPLICATE``):
       OpenCV sums in int32 and stores the sums, at most ``255·s²``, in int16 or int32
       (:func:`_score_depth`), so they are exact. Only the box rows ``r − d .. r + d + n − 1``
       are read; each sums copied rows within ``s // 2`` of it, so the filter's own border (a
       strip's edge row replicated) never enters. Across the columns, replicating the copy
       is replicating the image (the copy's nearest pixel outside it is a copy of the image's
       nearest pixel), so the box sum at copy position ``(y + r + oy, x + d + ox)``,
       ``|oy|, |ox| <= d``, sums exactly the cell at ``(oy, ox)`` of :func:`contrast`'s
       replicated window.
    3. The pair sums and ``2C`` lie in ``0 .. 510·s²``, the scores ``B``, ``D`` within
       ``±510·s²`` and the margin is cut to ``±511·s²`` (:func:`_margin`), all inside the
       depth: ``cv2.add`` and ``cv2.subtract`` never saturate, and ``cv2.max``, ``cv2.min``
       are exact. Cells wider than :data:`FAST_MAX_S` take :func:`contrast`.
    4. ``V_k <= 2C − c_l·s²`` for every k is ``max_k V_k <= 2C − c_l·s²``, i.e.
       ``B >= c_l·s²``; the dark test likewise with ``min_k V_k`` and ``D``; either is
       ``max(B, D) >= c_l·s²``. The one comparison is ``np.greater_equal`` of the score, in
       its own type, with the margin, a Python integer that type holds.

    Parameters and result as :func:`contrast` (the passes: :func:`_fast`).
    """
    return _fast(image, s, d, c_l, polarity, marks=True, scores=False)[0]


def fast_score(image, s=3, d=3, polarity=Polarity.BOTH):
    """:func:`score`, bit for bit, from the strips of :func:`fast_contrast`.

    Why it is exact: a strip's score (``B``, ``D`` or ``max(B, D)``, steps 1-4 of
    :func:`fast_contrast`) is exact in its type; shifting it right by :data:`SCORE_SHIFT`
    (``np.right_shift``, an arithmetic shift, as ``>>`` on Python integers) and cutting it to
    0 .. 255 (``np.clip``) is ``min(max(x, 0) >> SCORE_SHIFT, 255)``, since a shift keeps the
    sign and the order.

    Parameters and result as :func:`score`.
    """
    return _fast(image, s, d, 0, polarity, marks=False, scores=True)[1]


def fast_contrast_and_score(image, s=3, d=3, c_l=7, polarity=Polarity.BOTH):
    """:func:`contrast_and_score`, bit for bit: :func:`fast_contrast` and :func:`fast_score`
    from one set of strips."""
    return _fast(image, s, d, c_l, polarity, marks=True, scores=True)


def _fast(image, s, d, c_l, polarity, marks, scores):
    """The strips of :func:`fast_contrast`: ``(marks or None, scores or None)``."""
    image = _check.gray_image(image)
    s, d = _check_geometry(s, d)
    c_l = _check.integer(c_l, "c_l")
    polarity = _polarity(polarity)
    if s > FAST_MAX_S:
        return (contrast(image, s, d, c_l, polarity) if marks else None,
                score(image, s, d, polarity) if scores else None)
    rows, cols = image.shape
    r = d + s // 2
    depth, dtype = _score_depth(s)
    height, parts = strips(rows, cols, r)
    # Buffers reused by every strip: no new full-frame array but the results.
    copy = np.empty((height + 2 * r, cols + 2 * d), np.uint8)
    sums = np.empty(copy.shape, dtype)
    buffers = np.empty((4, height, cols), dtype)
    margin = _margin(c_l, s)
    out = np.empty(image.shape, bool) if marks else None
    scored = np.empty(image.shape, np.uint8) if scores else None
    for top, n, first, last in parts:
        window = cv2.copyMakeBorder(image[first:last], first - (top - r), top + n + r - last,
                                    d, d, cv2.BORDER_REPLICATE, dst=copy[:n + 2 * r])
        box = cv2.boxFilter(window, depth, (s, s), dst=sums[:n + 2 * r], normalize=False,
                            borderType=cv2.BORDER_REPLICATE)
        value = _strip_score(lambda oy, ox: box[r + oy:r + oy + n, d + ox:d + ox + cols], d,
                             polarity, *(b[:n] for b in buffers))
        if marks:
            np.greater_equal(value, margin, out=out[top:top + n])
        if scores:
            # In place: the strip's score is not read again.
            np.clip(np.right_shift(value, SCORE_SHIFT, out=value), 0, 255, out=value)
            scored[top:top + n] = value
    return out, scored


def _strip_score(cell, d, polarity, high, low, pair, twice):
    """``B``, ``D`` or, for both polarities, ``max(B, D)`` of one strip from its cell sums
    ``cell(oy, ox)``, computed in the four buffers (arrays of the strip's shape and the sums'
    type)."""
    for k, (dy, dx) in enumerate(DIRECTIONS):
        v = cv2.add(cell(dy * d, dx * d), cell(-dy * d, -dx * d), dst=pair if k else high)
        if k == 0:
            most = least = v
            continue
        # The minimum first: at k = 1 both read the first pair, which the maximum overwrites.
        if polarity & Polarity.DARK:
            least = cv2.min(least, v, dst=low)
        if polarity & Polarity.BRIGHT:
            most = cv2.max(most, v, dst=high)
    centre = cell(0, 0)
    twice = cv2.add(centre, centre, dst=twice)
    if polarity == Polarity.DARK:
        return cv2.subtract(least, twice, dst=low)
    bright = cv2.subtract(twice, most, dst=high)
    if polarity == Polarity.BRIGHT:
        return bright
    return cv2.max(bright, cv2.subtract(least, twice, dst=low), dst=high)
