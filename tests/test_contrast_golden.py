"""The local contrast's definition against an independent float oracle (SciPy's uniform filter
and the pair formula written out over the eight neighbours), and small named cases."""

import numpy as np
import pytest
import scipy.ndimage as ndi

from lanner.golden.contrast import contrast, contrast_scores, score, window_side
from lanner.golden.threshold import Polarity
from test_golden import random_gray, random_shape

SHAPES = [(1, 1), (1, 9), (9, 1), (2, 3), (5, 4), (11, 13), (30, 41)]


def oracle_scores(image, s, d):
    """Bright and dark scores in grey levels, in float: cell means from SciPy on the image
    padded by ``d`` (border replicated), then min over the pairs of the centre mean minus the
    pair's mean, each of the eight neighbours read on its own."""
    padded = np.pad(image.astype(np.float64), d, mode="edge")
    means = ndi.uniform_filter(padded, size=s, mode="nearest")
    rows, cols = image.shape

    def at(oy, ox):
        return means[d + oy:d + oy + rows, d + ox:d + ox + cols]

    centre = at(0, 0)
    bright = dark = np.full(image.shape, np.inf)
    for dy, dx in ((0, 1), (1, 1), (1, 0), (1, -1)):
        mean = (at(dy * d, dx * d) + at(-dy * d, -dx * d)) / 2
        bright, dark = np.minimum(bright, centre - mean), np.minimum(dark, mean - centre)
    return bright, dark


def check_against_oracle(image, s, d, where):
    bright, dark = oracle_scores(image, s, d)
    # In units of 2s² per grey level the scores are integers; the float error is < 1e-9.
    unit = 2 * s * s
    want_b, want_d = np.rint(bright * unit).astype(np.int64), np.rint(dark * unit).astype(np.int64)
    assert np.abs(bright * unit - want_b).max() < 1e-6 and np.abs(dark * unit - want_d).max() < 1e-6
    got_b, got_d = contrast_scores(image, s, d)
    np.testing.assert_array_equal(got_b, want_b, err_msg=f"{where}: bright")
    np.testing.assert_array_equal(got_d, want_d, err_msg=f"{where}: dark")
    for c_l in (-3, 0, 1, 7, 12, 40):
        for polarity in Polarity:
            want = np.zeros(image.shape, bool)
            if polarity & Polarity.BRIGHT:      # B / 2s² >= c_l / 2, in float
                want |= bright >= c_l / 2 - 1e-9
            if polarity & Polarity.DARK:
                want |= dark >= c_l / 2 - 1e-9
            got = contrast(image, s, d, c_l, polarity)
            if not np.array_equal(got, want):
                row, col = np.argwhere(got != want)[0]
                pytest.fail(f"{where}, c_l {c_l}, {polarity!r}: row {row}, column {col}, "
                            f"expected {want[row, col]}, got {got[row, col]}")
    # The score: the polarity's largest score in grey levels, and 0, in units of 4 / s² grey
    # level (the scores' 1 / 2s², eight of them), floored and cut at 255.
    for polarity in Polarity:
        best = np.zeros(image.shape)
        if polarity & Polarity.BRIGHT:
            best = np.maximum(best, bright)
        if polarity & Polarity.DARK:
            best = np.maximum(best, dark)
        want = np.minimum(np.floor(best * s * s / 4 + 1e-9), 255)
        got = score(image, s, d, polarity)
        if not np.array_equal(got, want):
            row, col = np.argwhere(got != want)[0]
            pytest.fail(f"{where}, score {polarity!r}: row {row}, column {col}, "
                        f"expected {want[row, col]}, got {got[row, col]}")


@pytest.mark.parametrize("s", [1, 3, 5])
@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_contrast_random_against_scipy(s, d):
    rng = np.random.default_rng(10 * s + d)
    for case in range(12):
        shape = random_shape(rng, largest=40)
        check_against_oracle(random_gray(rng, shape), s, d, f"case {case} {shape}")


@pytest.mark.parametrize("shape", SHAPES)
def test_contrast_odd_sizes_against_scipy(shape):
    """1×1, one row, one column and frames smaller than the window (side 2d + s)."""
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    for s, d in ((1, 1), (3, 3), (5, 4), (3, 1)):
        check_against_oracle(rng.integers(0, 256, shape, dtype=np.uint8), s, d, f"{shape}")


def flat(shape=(21, 21), level=100):
    return np.full(shape, level, np.uint8)


def test_single_bright_pixel_in_flat_sky_fires():
    """A pixel 4 grey levels over flat sky: its centre cell is 4/9 grey level over every
    neighbour cell, B = 2·4 = 8 (units of 2s² = 18, so 4/9 grey level): fires at c_l 0 (B >=
    0), not at c_l 1 (B >= 9); a 20-level pixel scores 40 and fires up to c_l 4 (36)."""
    image = flat()
    image[10, 10] = 104
    assert contrast_scores(image, 3, 3)[0][10, 10] == 8
    image[10, 10] = 120
    for c_l in range(1, 5):
        marks = contrast(image, 3, 3, c_l, Polarity.BRIGHT)
        assert marks[10, 10] and marks.sum() == 9      # the 3×3 pixels whose centre cell has it
    assert not contrast(image, 3, 3, 5, Polarity.BRIGHT).any()
    assert not contrast(image, 3, 3, 1, Polarity.DARK).any()


def test_dark_dot_fires_only_with_dark():
    image = flat()
    image[9:11, 9:11] = 60
    for c_l in (1, 7, 20):
        assert contrast(image, 3, 3, c_l, Polarity.DARK)[10, 10]
        assert contrast(image, 3, 3, c_l, Polarity.BOTH)[10, 10]
        assert not contrast(image, 3, 3, c_l, Polarity.BRIGHT).any()


@pytest.mark.parametrize("s, d", [(1, 1), (3, 3), (3, 2), (5, 4)])
def test_edges_and_gradients_never_fire(s, d):
    """A straight step edge (vertical, horizontal, diagonal) and linear gradients: the centre
    lies between the two cells of some pair, so neither score is positive, at any c_l > 0.
    Axis-aligned ones hold up to the border; where a diagonal meets the border, replication
    folds it into a wedge (a corner of the frame is then a local extremum), so those are
    checked on the pixels whose window lies inside the frame."""
    y, x = np.mgrid[:25, :31]
    r = d + s // 2
    images = {
        "vertical edge": (np.where(x < 15, 40, 220), False),
        "horizontal edge": (np.where(y < 12, 220, 40), False),
        "gradient in x": (3 * x + 20, False),
        "gradient in y": (200 - 7 * y, False),
        "diagonal edge": (np.where(x + y < 28, 30, 230), True),
        "diagonal gradient": (2 * x + 3 * y + 10, True),
    }
    for name, (image, inside) in images.items():
        image = image.astype(np.uint8)
        bright, dark = contrast_scores(image, s, d)
        marks = contrast(image, s, d, 1, Polarity.BOTH)
        if inside:
            bright, dark, marks = (a[r:-r, r:-r] for a in (bright, dark, marks))
        assert bright.max() <= 0 and dark.max() <= 0, name
        assert not marks.any(), name


def test_flat_image_marks_by_sign_of_c_l():
    image = flat((7, 9))
    assert contrast(image, 3, 3, 0, Polarity.BOTH).all()
    assert not contrast(image, 3, 3, 1, Polarity.BOTH).any()
    assert contrast(image, 3, 3, -1, Polarity.BRIGHT).all()


def test_extreme_thresholds_decide_every_pixel():
    """Scores lie within ±510·s²: c_l = -510 marks every pixel, 511 none, and any c_l past them
    the same (no overflow)."""
    image = np.random.default_rng(3).integers(0, 256, (9, 11), dtype=np.uint8)
    image[4, 4], image[4, 5] = 255, 0
    for c_l in (-510, -10**30):
        assert contrast(image, 3, 2, c_l, Polarity.BRIGHT).all()
    for c_l in (511, 10**30):
        assert not contrast(image, 3, 2, c_l, Polarity.BOTH).any()


def test_window_side():
    assert window_side(3, 3) == 9 and window_side(1, 1) == 3 and window_side(5, 4) == 13


@pytest.mark.parametrize("args, message", [
    ((np.zeros((4, 4), np.int16),), "uint8"),
    ((np.zeros((0, 4), np.uint8),), "empty"),
    ((np.zeros((4, 4), np.uint8), 0), "s must be an odd integer of at least 1, not 0"),
    ((np.zeros((4, 4), np.uint8), 4), "s must be an odd integer of at least 1, not 4"),
    ((np.zeros((4, 4), np.uint8), 3.0), "s must be an integer"),
    ((np.zeros((4, 4), np.uint8), 3, 0), "d must be a positive integer, not 0"),
    ((np.zeros((4, 4), np.uint8), 3, 3, 0.5), "c_l must be an integer"),
    ((np.zeros((4, 4), np.uint8), 3, 3, 7, "sideways"), "polarity"),
])
def test_contrast_rejects(args, message):
    with pytest.raises(ValueError, match=message):
        contrast(*args)
