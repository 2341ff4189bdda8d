"""Connected components with per-blob moments in one streaming pass, and blob selection.

The twin of the gateware's blob stage (:mod:`lanner.rtl.blobs`): a Bailey-style single pass
over the rows, in the order a pixel stream delivers them. Each row is cut into runs of set
pixels; a run joins every run of the previous row it touches (8-connectivity: overlapping or
diagonally adjacent columns), merging their blobs; a blob is complete when a row passes without
any run that continues it. Per blob only the moments are kept, never a label image, so the
hardware needs a row of labels and a table of open blobs, at most ``(width + 1) // 2`` of them
(no row holds more runs), and therefore never overflows.

:func:`select` chooses the acquisition candidate among the completed blobs with a total order, so
that the choice does not depend on the order in which blobs complete. With a score image (the
local contrast's, :func:`lanner.golden.contrast.score`) each blob also carries its *peak*, the
largest score of its pixels, and the order takes the highest peak first, then the largest
(``docs/system.md`` step 3): a cloud's large, faint texture blob no longer outranks a small,
sharp aircraft.

:func:`blobs`, :func:`select` and :func:`sky_step_limit` are the definitions, one row at a time as
the stream runs; :func:`fast_blobs` (a :class:`BlobTable`) and :func:`fast_sky_step_limit` are their
exact twins on whole arrays, which the per-frame system runs (``docs/system.md``, "Speed").
:func:`gated_candidate` and :func:`fast_gated_candidate` are the system's gate stage.
"""

from typing import NamedTuple

import cv2
import numpy as np

from . import _check
from .centroid import EMPTY, Moments, centroid, gate_slices, gated

__all__ = ["Scored", "blobs", "select", "sky_step_limit", "gated_candidate",
           "BlobTable", "fast_blobs", "fast_sky_step_limit", "fast_gated_candidate"]


class Scored(NamedTuple):
    """A blob with its peak score.

    Members
    -------
    moments : Moments
    peak : int
        The largest score of its pixels.
    """
    moments: Moments
    peak: int


def _runs(row):
    """(start, stop) column pairs of the runs of set pixels in a bool row."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], row.view(np.int8), [0]))))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def _merge(a, b):
    return Moments(a.count + b.count, a.sum_x + b.sum_x, a.sum_y + b.sum_y,
                   min(a.xmin, b.xmin), max(a.xmax, b.xmax), min(a.ymin, b.ymin),
                   max(a.ymax, b.ymax))


def blobs(image, score=None):
    """The 8-connected components of a binary image, as :class:`Moments` in completion order.

    Parameters
    ----------
    image : numpy.ndarray
        2-D bool array.
    score : numpy.ndarray, optional
        2-D uint8 array of the image's shape: each blob's peak is the largest score of its
        pixels.

    Returns
    -------
    list of Moments, or of Scored with ``score``
        One per component, in the order the stream completes them (by the row after their last
        row, then by their leftmost run in their last row).
    """
    image = _check.binary_image(image)
    if score is not None:
        score = _check_score(score, image)
    done = []
    open_runs = []         # (start, stop, blob id) of the previous row
    table = {}             # open blob id -> Moments
    peaks = {}             # open blob id -> peak
    parent = {}            # merged id -> surviving id
    next_id = 0

    def find(i):
        while parent.get(i, i) != i:
            i = parent[i]
        return i

    for y in range(image.shape[0] + 1):
        runs = _runs(image[y]) if y < image.shape[0] else []
        row_runs, continued = [], set()
        j = 0
        for start, stop in runs:
            # The runs of the row above that touch [start - 1, stop] (stop is exclusive).
            while j < len(open_runs) and open_runs[j][1] < start:
                j += 1
            k, ids = j, []
            while k < len(open_runs) and open_runs[k][0] <= stop:
                ids.append(find(open_runs[k][2]))
                k += 1
            n = stop - start
            moments = Moments(n, n * (start + stop - 1) // 2, n * y, start, stop - 1, y, y)
            peak = int(score[y, start:stop].max()) if score is not None else 0
            if ids:
                root = min(ids)
                for other in sorted(set(ids) - {root}):
                    table[root] = _merge(table[root], table.pop(other))
                    peaks[root] = max(peaks[root], peaks.pop(other))
                    parent[other] = root
                table[root] = _merge(table[root], moments)
                peaks[root] = max(peaks[root], peak)
            else:
                root, next_id = next_id, next_id + 1
                table[root], peaks[root] = moments, peak
            continued.add(root)
            row_runs.append((start, stop, root))
        # Blobs of the row above that no run of this row continued are complete.
        for _, _, i in open_runs:
            root = find(i)
            if root in table and root not in continued:
                moments, peak = table.pop(root), peaks.pop(root)
                done.append(moments if score is None else Scored(moments, peak))
        open_runs = row_runs
    return done


def _check_score(score, image):
    score = _check.gray_image(score, "score")
    if score.shape != image.shape:
        raise ValueError(f"score must have the image's shape {image.shape}, not {score.shape}")
    return score


def _key(candidate):
    # Highest peak first, then largest; ties go to the blob that starts higher, then further
    # left, then the rest of its moments, so the choice is a total order independent of
    # completion order.
    m, peak = candidate if isinstance(candidate, Scored) else (candidate, 0)
    return (peak, m.count, -m.ymin, -m.xmin, -m.ymax, -m.xmax, -m.sum_y, -m.sum_x)


def select(candidates, max_side, min_count):
    """The acquisition candidate: the blob of the highest peak, then the largest, among those
    that fit a ``max_side`` square.

    Parameters
    ----------
    candidates : iterable of Moments or of Scored
        Blobs without a score have peak 0.
    max_side : int
        Blobs wider or taller than this (horizon bands, cloud edges, ground) are not candidates.
    min_count : int
        Blobs with fewer pixels (noise, cloud texture) are not candidates.

    Returns
    -------
    Moments or None
        The chosen blob's moments.
    """
    max_side = _check.positive(max_side, "max_side")
    min_count = _check.positive(min_count, "min_count")
    fitting = [c for c in candidates if (m := _moments(c)).count >= min_count
               and m.xmax - m.xmin < max_side and m.ymax - m.ymin < max_side]
    return _moments(max(fitting, key=_key)) if fitting else None


def _moments(candidate):
    return candidate.moments if isinstance(candidate, Scored) else candidate


def sky_step_limit(image, distance, step):
    """The first row whose gray sum differs from the sum ``distance`` rows above by more than
    ``step`` gray levels a pixel, or the height if none.

    Without attitude data the host cannot place the horizon; this row of the previous frame
    stands in for it: the row means step where sky gives way to ground (trees, buildings,
    fields), whatever the thresholds mark. A row ``r >= distance`` steps when
    ``|S[r] - S[r - distance]| > step · width``, ``S`` being a row's sum of gray levels (exact
    integers: no division).
    """
    image = _check.gray_image(image)
    return _first_step(image.sum(axis=1, dtype=np.int64), distance, step, image.shape[1])


def _first_step(sums, distance, step, width):
    distance = _check.positive(distance, "distance")
    step = _check.non_negative(step, "step")
    steps = np.flatnonzero(np.abs(sums[distance:] - sums[:-distance]) > step * width)
    return int(steps[0]) + distance if len(steps) else len(sums)


def gated_candidate(binary, gate, max_side, min_count, score=None):
    """The gate stage of the system: the centroid of the gated binary image and the acquisition
    candidate among its blobs (:func:`select`, peaks from ``score`` when given; None when there
    is none)."""
    in_gate = gated(binary, gate)
    return centroid(in_gate), select(blobs(in_gate, score), max_side, min_count)


# --- Fast exact twins ---------------------------------------------------------------------------

class BlobTable(NamedTuple):
    """The blobs of a binary image as columns: int64 arrays with one entry per blob, in the
    completion order of :func:`blobs` (the members of :class:`~lanner.golden.centroid.Moments`,
    then the peaks, 0 without a score)."""
    count: np.ndarray
    sum_x: np.ndarray
    sum_y: np.ndarray
    xmin: np.ndarray
    xmax: np.ndarray
    ymin: np.ndarray
    ymax: np.ndarray
    peak: np.ndarray

    def moments(self):
        """The blobs as a list of :class:`Moments`, equal to :func:`blobs`' list."""
        return [Moments(*(int(v) for v in row)) for row in zip(*self[:len(Moments._fields)])]

    def scored(self):
        """The blobs as a list of :class:`Scored`, equal to :func:`blobs`' list with a score."""
        return [Scored(m, int(p)) for m, p in zip(self.moments(), self.peak)]

    def total(self):
        """The :class:`Moments` of every set pixel together (what :func:`~lanner.golden.centroid.
        centroid` returns for the same image): sums of sums, extremes of extremes."""
        if not len(self.count):
            return EMPTY
        return Moments(int(self.count.sum()), int(self.sum_x.sum()), int(self.sum_y.sum()),
                       int(self.xmin.min()), int(self.xmax.max()), int(self.ymin.min()),
                       int(self.ymax.max()))

    def select(self, max_side, min_count):
        """:func:`select` on this table, vectorised: the same filter, and the maximum of the same
        key found by one ``np.lexsort`` (its last key, the peak, is the primary one). The key
        holds every member, so equal keys are equal blobs and which of them is taken does not
        matter."""
        max_side = _check.positive(max_side, "max_side")
        min_count = _check.positive(min_count, "min_count")
        fit = np.flatnonzero((self.count >= min_count) & (self.xmax - self.xmin < max_side)
                             & (self.ymax - self.ymin < max_side))
        if not len(fit):
            return None
        c = BlobTable(*(column[fit] for column in self))
        best = fit[np.lexsort((-c.sum_x, -c.sum_y, -c.xmax, -c.ymax, -c.xmin, -c.ymin,
                               c.count, c.peak))[-1]]
        return Moments(*(int(column[best]) for column in self[:len(Moments._fields)]))


def _roots(a, b, n):
    """The smallest node of each node's component, in the graph of ``n`` nodes with the edges
    ``a[i]``–``b[i]``: union by hooking the larger root onto the smaller one, then full path
    compression, until no edge joins two roots. Pointers only ever decrease, so no cycle forms."""
    parent = np.arange(n)
    while True:
        ra, rb = parent[a], parent[b]
        split = ra != rb
        if not split.any():
            return parent
        np.minimum.at(parent, np.maximum(ra, rb)[split], np.minimum(ra, rb)[split])
        while True:
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand


def fast_blobs(image, gate=None, score=None):
    """:func:`blobs` of ``gated(image, gate)`` (with ``score``), as a :class:`BlobTable`, by
    whole-array steps.

    Why it is the same table:

    1. The gated image's set pixels are those of the gate's crop of ``image``, shifted by the
       crop's origin; ``cv2.findNonZero`` lists them in raster order.
    2. Consecutive listed pixels one column apart in one row form a run; these are the runs of
       :func:`blobs`, in the same order.
    3. Runs in consecutive rows touch (8-connectivity) when their column ranges, widened by one,
       overlap. The runs of a row are sorted and disjoint, so those of row ``y - 1`` that touch a
       run of row ``y`` form one index range, found with two ``np.searchsorted`` on keys that
       order (row, column) pairs.
    4. Blobs are the connected components of this run graph (:func:`_roots`): a blob is a
       maximal set of runs joined by touching, whatever order the stream merges them in.
    5. Per blob, the moments of its runs are added (count, sums: exact int64) or take their
       extremes (the box), as :func:`blobs` merges them.
    6. :func:`blobs` completes a blob at the row after its last one, and orders the blobs that
       complete together by their leftmost run in that last row: a sort on (last row, start of
       that run) gives the same order.
    7. A blob's peak is the largest score of its runs' pixels: the scores at the listed pixels,
       their maximum per run (``np.maximum.reduceat``), then per blob.
    """
    image = _check.binary_image(image)
    if score is not None:
        score = _check_score(score, image)
    cols = image.shape[1]
    x0 = y0 = 0
    if gate is not None:
        rows, columns = gate_slices(gate)
        image, x0, y0 = image[rows, columns], columns.start, rows.start
    points = cv2.findNonZero(image.view(np.uint8)) if image.size else None
    if points is None:
        return BlobTable(*(np.zeros(0, np.int64) for _ in BlobTable._fields))
    points = points.reshape(-1, 2).astype(np.int64)      # (x, y) pairs
    x, y = points[:, 0] + x0, points[:, 1] + y0
    first = np.flatnonzero(np.concatenate(([True], (x[1:] != x[:-1] + 1) | (y[1:] != y[:-1]))))
    run_peak = (np.maximum.reduceat(score[y, x].astype(np.int64), first) if score is not None
                else np.zeros(len(first), np.int64))
    start, row = x[first], y[first]
    stop = x[np.concatenate((first[1:], [len(x)])) - 1]          # inclusive
    # Keys that order (row, column): column -1 .. cols of a row stay between its neighbours'.
    pitch = cols + 2
    lo = np.searchsorted(row * pitch + stop, (row - 1) * pitch + start - 1, side="left")
    hi = np.searchsorted(row * pitch + start, (row - 1) * pitch + stop + 1, side="right")
    touching = np.maximum(hi - lo, 0)
    below = np.repeat(np.arange(len(first)), touching)
    above = (np.arange(touching.sum()) - np.repeat(np.cumsum(touching) - touching, touching)
             + np.repeat(lo, touching))
    root = _roots(above, below, len(first))
    order = np.argsort(root, kind="stable")           # runs of a blob together, raster order
    group = np.flatnonzero(np.concatenate(([True], root[order][1:] != root[order][:-1])))
    start, stop, row, run_peak = start[order], stop[order], row[order], run_peak[order]
    n = stop - start + 1
    ymax = np.maximum.reduceat(row, group)
    last_row = row == np.repeat(ymax, np.diff(np.concatenate((group, [len(order)]))))
    last_start = np.minimum.reduceat(np.where(last_row, start, cols), group)
    table = BlobTable(np.add.reduceat(n, group), np.add.reduceat(n * (start + stop) // 2, group),
                      np.add.reduceat(n * row, group), np.minimum.reduceat(start, group),
                      np.maximum.reduceat(stop, group), np.minimum.reduceat(row, group), ymax,
                      np.maximum.reduceat(run_peak, group))
    completion = np.lexsort((last_start, ymax))
    return BlobTable(*(column[completion] for column in table))


def fast_sky_step_limit(image, distance, step):
    """:func:`sky_step_limit`, with the row sums from ``cv2.reduce`` (exact int32 sums)."""
    image = _check.gray_image(image)
    sums = cv2.reduce(image, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
    return _first_step(sums, distance, step, image.shape[1])


def fast_gated_candidate(binary, gate, max_side, min_count, score=None):
    """:func:`gated_candidate` from one :class:`BlobTable`: the gated centroid is the total of
    the gated image's blobs (every set pixel is in exactly one blob)."""
    table = fast_blobs(binary, gate, score)
    return table.total(), table.select(max_side, min_count)
