"""Frames for the local contrast: sky-like images with dots, and thresholds ``c_l`` chosen so
that some pixels score exactly at it and one step either side (``B − c_l·s²`` and
``D − c_l·s²`` in −1, 0, 1): a comparison off by one step marks some of them wrongly.

The scores come from the golden model's :func:`~lanner.golden.contrast.contrast_scores`, which
the oracle test (test_contrast_golden.py) checks against SciPy.
"""

import numpy as np

from lanner.golden.contrast import contrast_scores

STEPS = (-1, 0, 1)


def sky_frame(rng, shape, s=3):
    """A smooth noisy sky with a few faint dark and bright dots (up to about 2s² grey
    levels, so that they score around the thresholds of interest for cells of side s)."""
    rows, cols = shape
    base = rng.integers(80, 180) + np.cumsum(rng.integers(-1, 2, shape), axis=1) // 2
    frame = base + rng.integers(-2, 3, shape)
    for _ in range(max(rows * cols // 12, 1)):
        y, x = rng.integers(0, rows), rng.integers(0, cols)
        frame[y, x] += rng.integers(2, 4 + 2 * s * s) * rng.choice([-1, 1])
    return np.clip(frame, 0, 255).astype(np.uint8)


def near_tie_cases(rng, shapes, s, d):
    """``(frames, thresholds)``: sky frames of the given shapes, and the fewest thresholds
    ``c_l`` from 1 to 24 (chosen greedily, the nearest to the default 7 first among equals)
    under which the frames hold every kind of near tie (bright or dark, step −1, 0 or 1) at
    least once; asserts that they do."""
    frames = [sky_frame(rng, shape, s) for shape in shapes]
    scores = [contrast_scores(f, s, d) for f in frames]     # (B, D) of each frame

    def kinds(c_l):
        margin = c_l * s * s
        return {(polarity, step) for polarity in (0, 1) for step in STEPS
                if any(np.any(pair[polarity] - margin == step) for pair in scores)}

    wanted = {(polarity, step) for polarity in (0, 1) for step in STEPS}
    candidates = sorted(range(1, 25), key=lambda c_l: abs(c_l - 7))
    thresholds, missing = [], set(wanted)
    while missing:
        best = max(candidates, key=lambda c_l: len(kinds(c_l) & missing))
        if not kinds(best) & missing:
            raise AssertionError(f"no threshold puts the near ties {sorted(missing)} "
                                 f"(s {s}, d {d})")
        thresholds.append(best)
        missing -= kinds(best)
    return frames, thresholds
