"""Golden blob stage: streaming connected components against OpenCV, selection, sky limit."""

import cv2
import numpy as np
import pytest
import scipy.ndimage as ndi

from lanner.golden.blobs import Scored, blobs, fast_sky_step_limit, select, sky_step_limit
from lanner.golden.centroid import Moments
from blob_cases import TIE_BREAKS, tie_break_frame


def _oracle(image):
    """Every 8-connected component's moments, from OpenCV's labelling."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(image.astype(np.uint8), connectivity=8)
    found = []
    for i in range(1, n):
        ys, xs = np.nonzero(labels == i)
        x, y, w, h, count = stats[i]
        found.append(Moments(int(count), int(xs.sum()), int(ys.sum()), int(x), int(x + w - 1),
                             int(y), int(y + h - 1)))
    return sorted(found)


@pytest.mark.parametrize("seed", range(4))
def test_blobs_random_against_opencv(seed):
    rng = np.random.default_rng(seed)
    for _ in range(60):
        shape = tuple(rng.integers(1, 48, 2))
        image = rng.random(shape) < rng.uniform(0.05, 0.7)
        assert sorted(blobs(image)) == _oracle(image)


@pytest.mark.parametrize("seed", range(3))
def test_blob_peaks_against_scipy(seed):
    """Each blob's peak is the largest score of its pixels: SciPy's labelling and
    ``ndimage.maximum`` per label, matched to the blobs by their moments."""
    rng = np.random.default_rng(seed)
    for n in range(60):
        shape = tuple(rng.integers(1, 48, 2))
        image = rng.random(shape) < rng.uniform(0.05, 0.7)
        score = rng.integers(0, (3, 256)[n % 2], shape).astype(np.uint8)
        labels, count = ndi.label(image, structure=np.ones((3, 3)))
        peaks = ndi.maximum(score, labels, index=np.arange(1, count + 1)) if count else []
        oracle = {m: int(p) for m, p in zip(_oracle_by_label(labels, count), np.atleast_1d(peaks))}
        found = blobs(image, score)
        assert all(isinstance(b, Scored) for b in found)
        assert {b.moments: b.peak for b in found} == oracle
        assert [b.moments for b in found] == blobs(image)      # the same blobs, same order


def _oracle_by_label(labels, count):
    """The moments of SciPy's labels 1 .. count, in label order."""
    found = []
    for i in range(1, count + 1):
        ys, xs = np.nonzero(labels == i)
        found.append(Moments(len(xs), int(xs.sum()), int(ys.sum()), int(xs.min()), int(xs.max()),
                             int(ys.min()), int(ys.max())))
    return found


def test_select_takes_the_highest_peak_then_the_largest():
    small, large = Moments(3, 3, 3, 1, 1, 1, 3), Moments(40, 400, 400, 5, 12, 5, 12)
    assert select([Scored(small, 9), Scored(large, 8)], 32, 1) == small
    assert select([Scored(small, 8), Scored(large, 8)], 32, 1) == large      # tie: the largest
    assert select([Scored(small, 9), Scored(large, 8)], 32, 4) == large      # too few pixels
    assert select([small, large], 32, 1) == large                            # no scores


def test_blobs_reject_a_score_of_another_shape():
    with pytest.raises(ValueError, match=r"score must have the image's shape \(3, 4\)"):
        blobs(np.zeros((3, 4), bool), np.zeros((4, 3), np.uint8))
    with pytest.raises(ValueError, match="score must be a uint8 array"):
        blobs(np.zeros((3, 4), bool), np.zeros((3, 4), np.int16))


CASES = {
    # name: (image rows, number of blobs)
    "diagonal touch joins": (["10", "01"], 1),
    "one column apart stays apart": (["101"], 2),
    "u shape merges late": (["101", "101", "111"], 1),
    "w shape merges three": (["10101", "10101", "11111"], 1),
    "spiral": (["11111", "00001", "11101", "10001", "11111"], 1),
    "full row": (["1111111"], 1),
    "empty": (["000", "000"], 0),
}


@pytest.mark.parametrize("name", CASES)
def test_blobs_small_cases(name):
    rows, count = CASES[name]
    image = np.array([[c == "1" for c in row] for row in rows])
    found = blobs(image)
    assert len(found) == count and sorted(found) == _oracle(image)


def test_blobs_complete_in_stream_order():
    image = np.zeros((6, 8), bool)
    image[0, 6] = True              # completes after row 0
    image[1:4, 0] = True            # completes after row 3
    image[2:5, 3] = True            # completes after row 4
    assert [m.xmin for m in blobs(image)] == [6, 0, 3]


def test_blobs_on_real_threshold_image(halmstad_frames):
    from lanner.golden import Polarity, adaptive_threshold
    frame = cv2.imread(str(halmstad_frames[0]), cv2.IMREAD_GRAYSCALE)
    binary = adaptive_threshold(frame, 15, 20, Polarity.BOTH)
    assert sorted(blobs(binary)) == _oracle(binary)


def _m(count, xmin, ymin, side=1):
    return Moments(count, 0, 0, xmin, xmin + side - 1, ymin, ymin + side - 1)


def test_select_largest_fitting_blob():
    small, big, huge = _m(3, 5, 5, 2), _m(10, 20, 5, 4), _m(500, 0, 0, 40)
    assert select([small, huge, big], max_side=32, min_count=2) == big
    assert select([small], max_side=32, min_count=4) is None
    assert select([], max_side=32, min_count=1) is None


def test_select_limits_at_their_bounds():
    """At least blob_min pixels, and a box no wider or taller than blob_max (docs/system.md
    step 5): a blob exactly at a limit is a candidate, one pixel beyond it is not."""
    def bar(count, wide=True):
        return Moments(count, 0, 0, 0, count - 1 if wide else 0, 0, 0 if wide else count - 1)
    assert select([bar(4)], max_side=8, min_count=4) == bar(4)
    assert select([bar(3)], max_side=8, min_count=4) is None
    for wide in (True, False):
        assert select([bar(8, wide)], max_side=8, min_count=1) == bar(8, wide)
        assert select([bar(9, wide)], max_side=8, min_count=1) is None


def test_select_ties_are_independent_of_order():
    a, b = _m(6, 10, 3, 3), _m(6, 2, 7, 3)
    assert select([a, b], 8, 1) == select([b, a], 8, 1) == a      # the higher one wins


#: The key fields of select's order that can decide, in order (docs/system.md step 5).
KEY = ("count", "ymin", "xmin", "ymax")


def _oracle_blob_at(image, pixel):
    """The moments of the 8-connected component holding ``pixel``, from OpenCV's labels."""
    _, labels = cv2.connectedComponents(image.astype(np.uint8), connectivity=8)
    ys, xs = np.nonzero(labels == labels[pixel])
    return Moments(len(xs), int(xs.sum()), int(ys.sum()), int(xs.min()), int(xs.max()),
                   int(ys.min()), int(ys.max()))


@pytest.mark.parametrize("name", TIE_BREAKS)
def test_select_tie_breaks_field_by_field(name):
    """Two blobs equal in the key fields before the one named, different in it: the winner is
    the hand-drawn one, in either candidate order."""
    frame, first = tie_break_frame(name)
    pair = _oracle(frame)
    field = name.split(",")[0]
    assert len(pair) == 2
    assert all(getattr(pair[0], f) == getattr(pair[1], f) for f in KEY[:KEY.index(field)])
    assert getattr(pair[0], field) != getattr(pair[1], field)
    winner = _oracle_blob_at(frame, first)
    candidates = blobs(frame)
    assert select(candidates, 96, 1) == select(candidates[::-1], 96, 1) == winner


def test_blobs_sharing_a_top_left_corner_are_nested():
    """Why select's key fields after ymax never decide: two blobs of one image with equal ymin
    and xmin are nested, one in the corner the other cuts off, so one box ends strictly above
    and left of the other's end. Checked on every 4×4 frame and on random larger ones."""
    every = ((np.arange(1 << 16)[:, None] >> np.arange(16)) & 1).astype(np.uint8).reshape(-1, 4, 4)
    rng = np.random.default_rng(5)
    frames = list(every) + list((rng.random((3000, 7, 8)) < 0.45).astype(np.uint8))
    nested = 0
    for frame in frames:
        n, _, stats, _ = cv2.connectedComponentsWithStats(frame, connectivity=8)
        corners = {}
        for x, y, w, h, _ in stats[1:n]:
            corners.setdefault((x, y), []).append((y + h - 1, x + w - 1))
        for ends in corners.values():
            ends.sort()
            for (ymax_a, xmax_a), (ymax_b, xmax_b) in zip(ends, ends[1:]):
                assert ymax_a < ymax_b and xmax_a < xmax_b, frame
                nested += 1
    assert nested > 100, nested      # the property was exercised


def test_select_rejects_bad_parameters():
    with pytest.raises(ValueError, match="max_side must be a positive integer, not 0"):
        select([], 0, 1)
    with pytest.raises(ValueError, match="min_count must be a positive integer"):
        select([], 4, -1)


def _step_oracle(image, distance, step):
    """The first row whose float mean differs from the mean ``distance`` rows above by more
    than ``step``: NumPy in float64 (no tie lies exactly at ``step`` in the frames below)."""
    means = image.astype(np.float64).mean(axis=1)
    for row in range(distance, image.shape[0]):
        if abs(means[row] - means[row - distance]) > step:
            return row
    return image.shape[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sky_step_limit_against_float_means(seed):
    rng = np.random.default_rng(seed)
    height, width = 37, 53
    image = (150 + rng.integers(-3, 4, (height, width))).astype(np.uint8)
    horizon = int(rng.integers(12, 30))
    image[horizon:] -= np.minimum(image[horizon:], rng.integers(40, 90)).astype(np.uint8)
    for distance, step in ((8, 5), (3, 5), (1, 2), (8, 0), (8, 200)):
        expected = _step_oracle(image, distance, step)
        assert sky_step_limit(image, distance, step) == expected
        assert fast_sky_step_limit(image, distance, step) == expected


def test_sky_step_limit_cases():
    image = np.full((20, 10), 100, np.uint8)
    assert sky_step_limit(image, 8, 0) == 20                  # flat: no step
    image[15:] = 150                                          # exactly 50 a pixel brighter
    assert sky_step_limit(image, 8, 49) == 15 and sky_step_limit(image, 8, 50) == 20
    image[:3] = 0                                             # a step within the first rows
    assert sky_step_limit(image, 8, 49) == 8                  # row 8 against row 0
    assert sky_step_limit(np.zeros((5, 4), np.uint8), 8, 1) == 5     # fewer rows than distance
    with pytest.raises(ValueError, match="distance must be a positive integer, not 0"):
        sky_step_limit(image, 0, 5)
    with pytest.raises(ValueError, match="step must not be negative, not -1"):
        fast_sky_step_limit(image, 8, -1)
