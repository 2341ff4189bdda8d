"""The contrast-weighted centroid's definition against an independent float oracle (SciPy's
labelled mean for the background, weights by ``np.clip``, SciPy's centre of mass), and small
named cases."""

import numpy as np
import pytest
import scipy.ndimage as ndi

from lanner.golden.weighted import Weighted, background, weighted_moments
from test_golden import random_gray


def oracle(gray, marker, silhouette):
    """(background, Σw, centroid (x, y) or None) in float, from the module's definition."""
    outside = ~marker
    level = 0.0
    if outside.any():
        mean = ndi.mean(gray.astype(np.float64), labels=outside.astype(np.int32), index=1)
        level = float(np.floor(mean + 0.5))    # half up; a true half is exact in float
    values = np.where(silhouette, gray.astype(np.float64) - level, 0.0)
    bright, dark = np.clip(values, 0, None), np.clip(-values, 0, None)
    weights = bright if bright.sum() >= dark.sum() else dark
    total = weights.sum()      # integers well below 2⁵³: exact
    if total == 0:
        return level, total, None
    y, x = ndi.center_of_mass(weights)
    return level, total, (x, y)


def random_case(rng):
    """An ROI of odd sides (1 to 65), its marker and a silhouette of varied densities, now and
    then all marked or none."""
    rows, cols = (2 * int(n) + 1 for n in rng.integers(0, 33, 2))
    gray = random_gray(rng, (rows, cols))
    density = rng.choice([0.0, 0.05, 0.3, 0.7, 1.0])
    marker = rng.random((rows, cols)) < density
    silhouette = rng.random((rows, cols)) < rng.choice([0.0, 0.1, 0.5, 1.0])
    if rng.integers(0, 2):     # as in the system: the marks inside the silhouette
        silhouette |= marker & (rng.random((rows, cols)) < 0.5)
    return gray, marker, silhouette


@pytest.mark.parametrize("seed", range(6))
def test_against_the_float_oracle(seed):
    rng = np.random.default_rng(seed)
    for case in range(60):
        gray, marker, silhouette = random_case(rng)
        where = f"seed {seed}, case {case}, shape {gray.shape}"
        level, total, centre = oracle(gray, marker, silhouette)
        got = weighted_moments(gray, marker, silhouette)
        assert background(gray, marker) == got.background == level, where
        assert got.weight == total, where
        if centre is None:
            assert (got.sum_x, got.sum_y) == (0, 0), where
        else:
            np.testing.assert_allclose((got.sum_x / got.weight, got.sum_y / got.weight), centre,
                                       rtol=0, atol=1e-9, err_msg=where)


def roi(sky, pixels, shape=(7, 7)):
    """A ``shape`` ROI of sky level ``sky`` with ``pixels`` {(x, y): gray} set and marked; the
    silhouette is the marked pixels."""
    gray = np.full(shape, sky, np.uint8)
    marker = np.zeros(shape, bool)
    for (x, y), value in pixels.items():
        gray[y, x] = value
        marker[y, x] = True
    return gray, marker, marker.copy()


def test_every_pixel_marked_has_background_0():
    gray = np.array([[10, 20, 30], [40, 50, 60], [70, 80, 90]], np.uint8)
    marker = np.ones(gray.shape, bool)
    assert background(gray, marker) == 0
    got = weighted_moments(gray, marker, marker)
    # Every weight is the gray level itself, of the bright polarity.
    assert got == Weighted(0, 450, 10 * 0 + 20 * 1 + 30 * 2 + 40 * 0 + 50 * 1 + 60 * 2
                           + 70 * 0 + 80 * 1 + 90 * 2, 0 * 60 + 1 * 150 + 2 * 240)


def test_the_background_is_rounded_half_up():
    gray = np.array([[100, 101, 7]], np.uint8)
    marker = np.array([[False, False, True]])
    assert background(gray, marker) == 101          # 100.5 → 101
    gray[0, 1] = 102
    assert background(gray, marker) == 101          # 101 exactly
    gray = np.array([[100, 100, 101, 7]], np.uint8)
    assert background(gray, np.array([[False, False, False, True]])) == 100    # 100.33


def test_a_tie_goes_to_the_bright_polarity():
    gray, marker, silhouette = roi(100, {(1, 3): 110, (5, 3): 90})
    got = weighted_moments(gray, marker, silhouette)
    assert got == Weighted(100, 10, 10 * 1, 10 * 3)


def test_a_silhouette_at_the_background_level_weighs_nothing():
    gray, marker, silhouette = roi(120, {(2, 2): 120, (3, 2): 120, (4, 2): 120})
    assert weighted_moments(gray, marker, silhouette) == Weighted(120, 0, 0, 0)


def test_a_dark_target_on_bright_sky_follows_its_core():
    # A core of 50 at x = 3, a faint rim of 150 on its right only: the binary centroid is
    # pulled right by a whole rim pixel, the weighted one by its share of the contrast.
    gray, marker, silhouette = roi(200, {(3, 3): 50, (4, 3): 150})
    got = weighted_moments(gray, marker, silhouette)
    assert got == Weighted(200, 150 + 50, 150 * 3 + 50 * 4, 200 * 3)
    assert got.sum_x / got.weight == pytest.approx(3.25)


def test_a_bright_target_on_dark_sky():
    gray, marker, silhouette = roi(60, {(2, 1): 180, (2, 2): 240, (2, 3): 90})
    got = weighted_moments(gray, marker, silhouette)
    assert got == Weighted(60, 120 + 180 + 30, 330 * 2, 120 * 1 + 180 * 2 + 30 * 3)


def test_a_cloud_piece_of_the_other_polarity_weighs_nothing():
    # A dark target (40 on 160) whose silhouette grew into a brighter cloud piece (220, 230):
    # the dark weights win, the cloud's are cut at 0 and do not move the centroid.
    target = {(1, 3): 40, (2, 3): 40, (2, 2): 100}
    cloud = {(5, 1): 220, (6, 1): 230}
    alone = weighted_moments(*roi(160, target))
    got = weighted_moments(*roi(160, target | cloud))
    # The cloud's pixels are marked, so the background (the rest of the ROI) is still 160.
    assert alone == got == Weighted(160, 120 + 120 + 60, 120 * 1 + 120 * 2 + 60 * 2,
                                    120 * 3 + 120 * 3 + 60 * 2)


def test_only_the_unmarked_pixels_make_the_background():
    # Marked pixels outside the silhouette (other marks in the ROI) stay out of the background.
    gray, marker, silhouette = roi(100, {(3, 3): 40})
    gray[0, 0], marker[0, 0] = 250, True
    assert weighted_moments(gray, marker, silhouette) == Weighted(100, 60, 60 * 3, 60 * 3)


def test_an_empty_silhouette():
    gray, marker, _ = roi(90, {(1, 1): 10})
    assert weighted_moments(gray, marker, np.zeros_like(marker)) == Weighted(90, 0, 0, 0)


@pytest.mark.parametrize("call", [background, weighted_moments])
def test_rejects_bad_inputs(call):
    gray = np.zeros((3, 5), np.uint8)
    marks = np.zeros((3, 5), bool)
    extra = (marks,) if call is weighted_moments else ()
    with pytest.raises(ValueError, match=r"gray_roi must be a uint8 array, not int16"):
        call(gray.astype(np.int16), marks, *extra)
    with pytest.raises(ValueError, match=r"gray_roi must be 2-D"):
        call(gray[0], marks, *extra)
    with pytest.raises(ValueError, match=r"marker_roi must be a bool array, not uint8"):
        call(gray, marks.astype(np.uint8), *extra)
    with pytest.raises(ValueError, match=r"marker_roi must have gray_roi's shape \(3, 5\), "
                                         r"not \(5, 3\)"):
        call(gray, marks.T, *extra)
    if call is weighted_moments:
        with pytest.raises(ValueError, match=r"silhouette must have gray_roi's shape \(3, 5\), "
                                             r"not \(3, 4\)"):
            call(gray, marks, marks[:, :4])
        with pytest.raises(ValueError, match=r"silhouette must be a bool array"):
            call(gray, marks, marks.astype(np.int64))
