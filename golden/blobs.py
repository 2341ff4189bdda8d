"""Connected components with per-blob moments in one streaming pass, and blob selection.

The twin of the gateware's blob stage (:mod:`lanner.rtl.blobs`): a Bailey-style single pass
over the rows, in the order a pixel stream delivers them. Each row is cut into runs of set
pixels; a run joins every run of the previous row it touches (8-connectivity: overlapping or
diagonally adjacent columns), merging their blobs; a blob is complete when a row passes without
any run that continues it. Per blob only the moments are kept, never a label image, so the
hardware needs a row of labels and a table of open blobs, at most ``(width + 1) // 2`` of them
(no row holds more runs), and therefore never overflows.

:func:`select` chooses the acquisition candidate among the completed blobs with a total order, so
that the choice does not depend on the order in which blobs complete.
"""

import numpy as np

from . import _check
from .centroid import Moments

__all__ = ["blobs", "select", "sky_limit"]


def _runs(row):
    """(start, stop) column pairs of the runs of set pixels in a bool row."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], row.view(np.int8), [0]))))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def _merge(a, b):
    return Moments(a.count + b.count, a.sum_x + b.sum_x, a.sum_y + b.sum_y,
                   min(a.xmin, b.xmin), max(a.xmax, b.xmax), min(a.ymin, b.ymin),
                   max(a.ymax, b.ymax))


def blobs(image):
    """The 8-connected components of a binary image, as :class:`Moments` in completion order.

    Parameters
    ----------
    image : numpy.ndarray
        2-D bool array.

    Returns
    -------
    list of Moments
        One per component, in the order the stream completes them (by the row after their last
        row, then by their leftmost run in their last row).
    """
    image = _check.binary_image(image)
    done = []
    open_runs = []         # (start, stop, blob id) of the previous row
    table = {}             # open blob id -> Moments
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
            if ids:
                root = min(ids)
                for other in sorted(set(ids) - {root}):
                    table[root] = _merge(table[root], table.pop(other))
                    parent[other] = root
                table[root] = _merge(table[root], moments)
            else:
                root, next_id = next_id, next_id + 1
                table[root] = moments
            continued.add(root)
            row_runs.append((start, stop, root))
        # Blobs of the row above that no run of this row continued are complete.
        for _, _, i in open_runs:
            root = find(i)
            if root in table and root not in continued:
                done.append(table.pop(root))
        open_runs = row_runs
    return done


def _key(m):
    # Largest first; ties go to the blob that starts higher, then further left, then the rest of
    # its moments, so the choice is a total order independent of completion order.
    return (m.count, -m.ymin, -m.xmin, -m.ymax, -m.xmax, -m.sum_y, -m.sum_x)


def select(candidates, max_side, min_count):
    """The acquisition candidate: the largest blob that fits a ``max_side`` square.

    Parameters
    ----------
    candidates : iterable of Moments
    max_side : int
        Blobs wider or taller than this (horizon bands, cloud edges, ground) are not candidates.
    min_count : int
        Blobs with fewer pixels (noise, cloud texture) are not candidates.

    Returns
    -------
    Moments or None
    """
    max_side = _check.positive(max_side, "max_side")
    min_count = _check.positive(min_count, "min_count")
    fitting = [m for m in candidates if m.count >= min_count
               and m.xmax - m.xmin < max_side and m.ymax - m.ymin < max_side]
    return max(fitting, key=_key) if fitting else None


def sky_limit(image, density):
    """The first row with at least ``width // density`` set pixels, or the height if none.

    Without attitude data the host cannot place the horizon; this row of the previous frame's
    binary image stands in for it: ground clutter (trees, buildings, fields) fills rows densely,
    sky and an aircraft do not.
    """
    image = _check.binary_image(image)
    density = _check.positive(density, "density")
    dense = np.flatnonzero(np.count_nonzero(image, axis=1) >= max(image.shape[1] // density, 1))
    return int(dense[0]) if len(dense) else image.shape[0]
