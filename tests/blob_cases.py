"""Frames that exercise the blob selection's tie-break key one field at a time.

:func:`lanner.golden.blobs.select` takes the largest blob, ties to the one that starts higher,
then further left, then the one whose bounding box ends higher (``docs/system.md`` step 5).
Each frame here holds two candidate blobs equal in every key field before the one it is named
after and different in it, drawn by hand; the winner is named by its first pixel in raster
order. Where the stream order allows, a frame comes twice: the winner completing first, and
completing second.

The key's fields after ``ymax`` never decide: two blobs of one image with equal ``ymin`` and
``xmin`` are nested (one lies in the corner the other's path cuts off between the top row and
the left column), so their ``ymax`` differ (``test_blobs_golden.py`` checks it exhaustively on
small frames).
"""

import numpy as np


def _frame(rows):
    return np.array([[c == "#" for c in row] for row in rows])


# name: (frame rows, (row, column) of the winner's first pixel in raster order)
TIE_BREAKS = {
    # 4 pixels against 3: the larger wins, whichever completes first.
    "count, larger first": (["####.",
                             ".....",
                             "###.."], (0, 0)),
    "count, larger second": (["###..",
                              ".....",
                              "####."], (2, 0)),
    # The one starting higher wins; 3 pixels each.
    "ymin, higher completes first": (["###....",
                                      "......#",
                                      "......#",
                                      "......#"], (0, 0)),
    # 4 pixels each.
    "ymin, higher completes second": (["#.....",
                                       "#.####",
                                       "#.....",
                                       "#....."], (0, 0)),
    # 3 pixels each, both from row 0: the more-left one wins.
    "xmin, left completes first": (["###..#",
                                    ".....#",
                                    ".....#"], (0, 0)),
    "xmin, left completes second": (["#.###",
                                     "#....",
                                     "#...."], (0, 0)),
    # 9 pixels each, both from row 0 and column 0: the inner one (its box ends higher) wins; it
    # completes first, as the inner blob always does.
    "ymax, nested": ([".....#..#",
                      "....#..#.",
                      "..##..#..",
                      ".##..#...",
                      "##..#....",
                      "#..#.....",
                      "..#......",
                      ".#.......",
                      "#........"], (0, 5)),
}


def tie_break_frame(name):
    """The frame (bool) of case ``name`` and the winner's first pixel (row, column)."""
    rows, first = TIE_BREAKS[name]
    return _frame(rows), first
