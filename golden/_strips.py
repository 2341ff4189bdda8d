"""Horizontal strips of a frame, for the fast twins that work strip by strip on buffers
allocated once per call (``docs/system.md``, "Speed").

A full-frame temporary costs more than the pass that fills it on a machine where freshly
allocated memory is page-faulted in: a 2200 × 1100 frame of int16 is some 1200 faults. A twin
that reads each result row from the image rows within ``halo`` of it can instead work on strips
of rows, each with its halo, in buffers the size of one strip.
"""

from typing import NamedTuple

#: Pixels per strip (about 240 rows of a 2200-pixel frame): few enough that a strip's
#: intermediates stay in the cache, enough that the Python calls per strip cost little.
STRIP_PIXELS = 1 << 19


class Strip(NamedTuple):
    """Result rows ``top .. top + n − 1``, read from the image rows ``first .. last − 1``: those
    within the halo of them that exist (the rest of the halo, past the image's top or bottom, is
    ``first − (top − halo)`` rows above and ``top + n + halo − last`` below)."""
    top: int
    n: int
    first: int
    last: int


def strips(rows, cols, halo):
    """Cut a frame of ``rows`` × ``cols`` pixels into strips of about :data:`STRIP_PIXELS`.

    Parameters
    ----------
    rows, cols : int
        The frame's shape, both positive.
    halo : int
        Rows either side of a strip that its results read, at least 0.

    Returns
    -------
    height : int
        Rows of every strip but the last, which may have fewer: the buffers' height.
    strips : list of Strip
        Top to bottom, covering every row once.
    """
    height = min(max(STRIP_PIXELS // cols, 1), rows)
    return height, [Strip(top, min(height, rows - top), max(top - halo, 0),
                          min(top + height + halo, rows))
                    for top in range(0, rows, height)]
