"""Near-tie frames for the adaptive thresholds: pixels placed at p = mean - c + d, d in -1, 0, 1.

Uniform-random and flat frames hardly ever put a pixel next to its threshold, so a comparison
shifted by one step passes them. Here sparse pixels are placed exactly at the threshold and one
step either side of it, for the dark test (``p <= mean - c``) or the bright one (the same on
``255 - p``); the box sum comes from OpenCV, the mean is rounded half up as ``docs/borders.md``
defines it. A placed pixel is marked exactly when its ``d <= 0``.
"""

import cv2
import numpy as np

from lanner.golden import Polarity


def box_sums(image, k):
    """k×k sums with the border replicated, from OpenCV (not the golden model's box sum)."""
    return cv2.boxFilter(image.astype(np.int32), cv2.CV_32S, (k, k), normalize=False,
                         borderType=cv2.BORDER_REPLICATE)


def _offset(p, total, k, c, bright):
    """d = p - (mean - c) of one pixel (or the same on 255 - p), mean = round half up(S/k²)."""
    k2 = k * k
    if bright:
        p, total = 255 - p, 255 * k2 - total
    return p - (2 * total + k2) // (2 * k2) + c


def near_tie_frame(rng, shape, k, c, polarity=Polarity.BOTH):
    """A gray frame with near-tie pixels; returns ``(frame, ties)``.

    ``ties`` lists ``(row, column, bright, d)`` of every placed pixel: ``d`` in -1, 0, 1 is its
    distance to the threshold of the test named by ``bright``. Placed pixels are ``k // 2 + 1``
    apart in rows and columns, so none lies in another's window (border replication included).
    """
    rows, cols = shape
    frame = np.clip(rng.integers(90, 170) + np.cumsum(rng.integers(-6, 7, shape), axis=1),
                    20, 235).astype(np.uint8)
    step = k // 2 + 1
    tests = [t for t in (False, True) if polarity & (Polarity.BRIGHT if t else Polarity.DARK)]
    ties, turn = [], int(rng.integers(3))
    for y in range(int(rng.integers(0, step)), rows, step):
        for x in range(int(rng.integers(0, step)), cols, step):
            bright, want = tests[int(rng.integers(len(tests)))], turn % 3 - 1
            frame[y, x] = 0
            base = int(box_sums(frame, k)[y, x])
            frame[y, x] = 1
            weight = int(box_sums(frame, k)[y, x]) - base    # copies of the pixel in its window
            found = [p for p in range(256)
                     if _offset(p, base + weight * p, k, c, bright) == want]
            frame[y, x] = found[int(rng.integers(len(found)))] if found else 128
            if found:
                ties.append((y, x, bright, want))
                turn += 1
    return frame, ties


def near_tie_frames(rng, shapes, k, c, polarity=Polarity.BOTH):
    """Frames of the given shapes with their ties, and a check that each has some of every d."""
    frames = [near_tie_frame(rng, shape, k, c, polarity) for shape in shapes]
    placed = {d for _, ties in frames for *_, d in ties}
    assert placed == {-1, 0, 1}, f"near-tie frames place only d in {placed}"
    return frames
