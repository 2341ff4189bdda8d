"""Golden operators against independent oracles (OpenCV, SciPy, scikit-image)."""

import cv2
import numpy as np
import pytest
import scipy.ndimage as ndi
from skimage.morphology import reconstruction

from lanner import golden
from lanner.golden import Polarity
from recall_cases import ADVERSARIAL, serpentine
from threshold_cases import near_tie_frames

RANDOM_CASES = 200
SQUARE = np.ones((3, 3), np.uint8)


def random_shape(rng, largest=48):
    """Mostly small odd sizes, with rows and columns of one pixel among them."""
    kind = rng.integers(0, 5)
    rows, cols = rng.integers(1, largest, 2)
    if kind == 0:
        rows = 1
    elif kind == 1:
        cols = 1
    return int(rows), int(cols)


def random_gray(rng, shape):
    kind = rng.integers(0, 4)
    if kind == 0:
        return rng.integers(0, 256, shape, dtype=np.uint8)
    if kind == 1:   # sky-like: smooth background with a few dark and bright blobs
        base = rng.integers(80, 200) + np.cumsum(rng.integers(-2, 3, shape), axis=1)
        image = np.clip(base, 0, 255).astype(np.uint8)
        for _ in range(3):
            y, x = rng.integers(0, shape[0]), rng.integers(0, shape[1])
            image[y:y + 3, x:x + 3] = rng.choice([0, 255])
        return image
    if kind == 2:   # few levels: many exact ties in the comparison
        return (rng.integers(0, 3, shape) * 100).astype(np.uint8)
    return np.full(shape, rng.choice([0, 255]), np.uint8)


def random_binary(rng, shape, density=None):
    return rng.random(shape) < (rng.uniform(0.05, 0.95) if density is None else density)


def opencv_threshold(image, k, c, polarity):
    def dark(img):
        return cv2.adaptiveThreshold(img, 255, cv2.ADAPTIVE_THRESH_MEAN_C,
                                     cv2.THRESH_BINARY_INV, k, c) > 0
    out = np.zeros(image.shape, bool)
    if polarity & Polarity.DARK:
        out |= dark(image)
    if polarity & Polarity.BRIGHT:
        out |= dark(255 - image)
    return out


# --- gray -------------------------------------------------------------------------------------

def test_gray_exact_on_all_colours():
    b, g, r = np.meshgrid(np.arange(256), np.arange(256), np.arange(256), indexing="ij")
    bgr = np.stack([b, g, r], axis=-1).astype(np.uint8).reshape(4096, 4096, 3)
    np.testing.assert_array_equal(golden.gray(bgr), cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))


@pytest.mark.parametrize("shape", [(1, 1, 3), (1, 9, 3), (9, 1, 3)])
def test_gray_edge_shapes(shape):
    bgr = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    np.testing.assert_array_equal(golden.gray(bgr), cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))


@pytest.mark.parametrize("bad, message", [
    (np.zeros((4, 4, 3), np.float32), "uint8"),
    (np.zeros((4, 4), np.uint8), "shape"),
    (np.zeros((0, 4, 3), np.uint8), "empty"),
])
def test_gray_rejects(bad, message):
    with pytest.raises(ValueError, match=message):
        golden.gray(bad)


# --- adaptive threshold -----------------------------------------------------------------------

def test_threshold_random_against_opencv():
    rng = np.random.default_rng(2)
    for case in range(RANDOM_CASES):
        shape = random_shape(rng)
        image = random_gray(rng, shape)
        k = int(rng.choice(range(3, 32, 2)))
        c = int(rng.integers(-30, 31))
        polarity = Polarity(int(rng.integers(1, 4)))
        got = golden.adaptive_threshold(image, k, c, polarity)
        want = opencv_threshold(image, k, c, polarity)
        assert np.array_equal(got, want), f"case {case}: shape {shape}, k {k}, c {c}, {polarity!r}"


@pytest.mark.parametrize("k", range(3, 32, 2))
@pytest.mark.parametrize("c", [-9, 0, 7])
def test_threshold_every_k(k, c):
    rng = np.random.default_rng(k * 100 + c)
    image = random_gray(rng, (23, 37))
    for polarity in Polarity:
        assert np.array_equal(golden.adaptive_threshold(image, k, c, polarity),
                              opencv_threshold(image, k, c, polarity))


@pytest.mark.parametrize("shape", [(1, 1), (1, 40), (40, 1), (3, 5)])
@pytest.mark.parametrize("fill", ["zeros", "full", "random"])
@pytest.mark.parametrize("k", [3, 31])
def test_threshold_edge_cases(shape, fill, k):
    """1×1, one row, one column, windows larger than the image, all-0 and all-255."""
    rng = np.random.default_rng(1)
    image = {"zeros": np.zeros(shape, np.uint8), "full": np.full(shape, 255, np.uint8),
             "random": rng.integers(0, 256, shape, dtype=np.uint8)}[fill]
    for c in (-5, 0, 5):
        for polarity in Polarity:
            assert np.array_equal(golden.adaptive_threshold(image, k, c, polarity),
                                  opencv_threshold(image, k, c, polarity))


@pytest.mark.parametrize("k", [3, 5, 15, 31])
@pytest.mark.parametrize("c", [-6, 0, 9])
def test_threshold_near_ties(k, c):
    """Pixels at p = mean - c and one step either side: marked exactly when p <= mean - c."""
    rng = np.random.default_rng(k * 10 + c)
    for frame, ties in near_tie_frames(rng, [(9, 13), (23, 37), (1, 40), (40, 2), (33, 47)], k, c):
        got = golden.adaptive_threshold(frame, k, c, Polarity.BOTH)
        assert np.array_equal(got, opencv_threshold(frame, k, c, Polarity.BOTH))
        for y, x, bright, d in ties:
            test = Polarity.BRIGHT if bright else Polarity.DARK
            assert golden.adaptive_threshold(frame, k, c, test)[y, x] == (d <= 0), (y, x, bright, d)


def test_threshold_flat_image_marks_by_sign_of_c():
    flat = np.full((5, 5), 128, np.uint8)
    assert golden.adaptive_threshold(flat, 3, 0).all()       # p <= mean - 0
    assert not golden.adaptive_threshold(flat, 3, 1).any()   # p <= mean - 1 never holds


def test_box_sum_against_opencv():
    rng = np.random.default_rng(3)
    for _ in range(50):
        image = random_gray(rng, random_shape(rng))
        k = int(rng.choice(range(3, 32, 2)))
        want = cv2.boxFilter(image.astype(np.int32), cv2.CV_32S, (k, k), normalize=False,
                             borderType=cv2.BORDER_REPLICATE)
        np.testing.assert_array_equal(golden.box_sum(image, k), want)


@pytest.mark.parametrize("call, message", [
    (lambda: golden.adaptive_threshold(np.zeros((4, 4), np.int16), 3, 0), "uint8"),
    (lambda: golden.adaptive_threshold(np.zeros((4, 4, 1), np.uint8), 3, 0), "2-D"),
    (lambda: golden.adaptive_threshold(np.zeros((0, 4), np.uint8), 3, 0), "empty"),
    (lambda: golden.adaptive_threshold(np.zeros((4, 4), np.uint8), 4, 0), "odd integer of at least 3, not 4"),
    (lambda: golden.adaptive_threshold(np.zeros((4, 4), np.uint8), 1, 0), "odd integer of at least 3, not 1"),
    (lambda: golden.adaptive_threshold(np.zeros((4, 4), np.uint8), 3.0, 0), "k must be an integer, not 3.0"),
    (lambda: golden.adaptive_threshold(np.zeros((4, 4), np.uint8), 3, 0.5), "integer"),
    (lambda: golden.adaptive_threshold(np.zeros((4, 4), np.uint8), 3, 0, "sideways"), "polarity"),
])
def test_threshold_rejects(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# --- morphology -------------------------------------------------------------------------------

@pytest.mark.parametrize("name, oracle", [
    ("dilate", lambda img: cv2.dilate(img, SQUARE)),
    ("erode", lambda img: cv2.erode(img, SQUARE)),
    ("close", lambda img: cv2.morphologyEx(img, cv2.MORPH_CLOSE, SQUARE)),
])
def test_morphology_random_against_opencv(name, oracle):
    rng = np.random.default_rng(4)
    operator = getattr(golden, name)
    shapes = [random_shape(rng) for _ in range(RANDOM_CASES)]
    shapes += [(1, 1), (1, 30), (30, 1)]
    for case, shape in enumerate(shapes):
        for image in (random_binary(rng, shape), np.zeros(shape, bool), np.ones(shape, bool)):
            want = oracle(image.astype(np.uint8)) > 0
            assert np.array_equal(operator(image), want), f"{name} case {case}, shape {shape}"


def test_morphology_against_scipy():
    """SciPy as a second oracle for the border rule: outside pixels are ignored."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        image = random_binary(rng, random_shape(rng))
        assert np.array_equal(golden.dilate(image), ndi.binary_dilation(image, SQUARE))
        assert np.array_equal(golden.erode(image), ndi.binary_erosion(image, SQUARE, border_value=1))


@pytest.mark.parametrize("name", ["dilate", "erode", "close"])
def test_morphology_rejects(name):
    with pytest.raises(ValueError, match="bool"):
        getattr(golden, name)(np.zeros((3, 3), np.uint8))
    with pytest.raises(ValueError, match="empty"):
        getattr(golden, name)(np.zeros((3, 0), bool))


# --- recall -----------------------------------------------------------------------------------

def propagation(marker, mask):
    return ndi.binary_propagation(marker & mask, structure=np.ones((3, 3), bool), mask=mask)


def test_recall_random_against_scipy_and_skimage():
    rng = np.random.default_rng(6)
    for case in range(RANDOM_CASES):
        shape = random_shape(rng)
        mask = random_binary(rng, shape)
        marker = random_binary(rng, shape, density=rng.uniform(0, 0.1))
        result = golden.recall(marker, mask, max_passes=10_000)
        assert result.converged
        want = propagation(marker, mask)
        assert np.array_equal(result.image, want), f"case {case}, shape {shape}"
        seed = (marker & mask).astype(np.uint8)
        want_skimage = reconstruction(seed, mask.astype(np.uint8), method="dilation",
                                      footprint=np.ones((3, 3))) > 0
        assert np.array_equal(result.image, want_skimage), f"case {case}, shape {shape}"


@pytest.mark.parametrize("name", sorted(ADVERSARIAL))
def test_recall_adversarial(name):
    mask, (y, x) = ADVERSARIAL[name]()
    marker = np.zeros_like(mask)
    marker[y, x] = True
    result = golden.recall(marker, mask, max_passes=10_000)
    assert result.converged
    assert np.array_equal(result.image, propagation(marker, mask))


def test_recall_marker_outside_mask_and_empty_marker():
    mask = np.zeros((5, 5), bool)
    mask[1:4, 1:4] = True
    outside = np.zeros_like(mask)
    outside[0, 0] = True
    for marker in (outside, np.zeros_like(mask)):
        result = golden.recall(marker, mask)
        assert not result.image.any() and result.passes == 2 and result.converged


def test_recall_pass_count_and_cap():
    mask = serpentine(21, 15)
    marker = np.zeros_like(mask)
    marker[20, 0] = True
    full = golden.recall(marker, mask, max_passes=10_000)
    assert full.passes > 4   # a serpentine needs many passes: that is what the cap bounds
    capped = golden.recall(marker, mask, max_passes=full.passes - 2)
    assert not capped.converged and capped.passes == full.passes - 2
    assert capped.image.sum() < full.image.sum()
    exact = golden.recall(marker, mask, max_passes=full.passes)
    assert exact.converged and np.array_equal(exact.image, full.image)


def test_recall_rejects():
    with pytest.raises(ValueError, match="same shape"):
        golden.recall(np.zeros((2, 3), bool), np.zeros((3, 2), bool))
    with pytest.raises(ValueError, match="max_passes must be a positive integer, not 0"):
        golden.recall(np.zeros((2, 2), bool), np.zeros((2, 2), bool), max_passes=0)
    with pytest.raises(ValueError, match="bool"):
        golden.recall(np.zeros((2, 2), np.uint8), np.zeros((2, 2), bool))


# --- centroid ---------------------------------------------------------------------------------

def test_centroid_random_against_opencv():
    rng = np.random.default_rng(7)
    for case in range(RANDOM_CASES):
        shape = random_shape(rng)
        image = random_binary(rng, shape, density=rng.choice([0.0, 0.01, 0.3, 1.0]))
        got = golden.centroid(image)
        moments = cv2.moments(image.astype(np.uint8), binaryImage=True)
        assert got.count == moments["m00"] and got.sum_x == moments["m10"] and got.sum_y == moments["m01"]
        if got.count:
            x, y, w, h = cv2.boundingRect(image.astype(np.uint8))
            assert (got.xmin, got.ymin, got.xmax, got.ymax) == (x, y, x + w - 1, y + h - 1), case
        else:
            assert got == golden.Moments(0, 0, 0, 0, 0, 0, 0)


def test_centroid_gate_counts_only_inside():
    rng = np.random.default_rng(8)
    for _ in range(50):
        image = random_binary(rng, random_shape(rng))
        gx, gy = (int(v) for v in rng.integers(-5, 20, 2))
        gw, gh = (int(v) for v in rng.integers(0, 30, 2))
        # Pixel by pixel, as the docstring states it (x <= j < x + w, y <= i < y + h).
        rows, cols = np.indices(image.shape)
        inside = (cols >= gx) & (cols < gx + gw) & (rows >= gy) & (rows < gy + gh)
        assert golden.centroid(image, (gx, gy, gw, gh)) == golden.centroid(image & inside)


def test_centroid_rejects():
    with pytest.raises(ValueError, match="bool"):
        golden.centroid(np.zeros((2, 2), np.int32))
    with pytest.raises(ValueError, match="gate"):
        golden.centroid(np.zeros((2, 2), bool), (0, 0, 1))


# --- real frames ------------------------------------------------------------------------------

def test_operators_on_real_frames(halmstad_frames):
    for path in halmstad_frames:
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        gray = golden.gray(bgr)
        np.testing.assert_array_equal(gray, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
        for k, c in ((7, 8), (31, 12)):
            binary = golden.adaptive_threshold(gray, k, c, Polarity.BOTH)
            assert np.array_equal(binary, opencv_threshold(gray, k, c, Polarity.BOTH)), path.name
        closed = golden.close(binary)
        assert np.array_equal(closed, cv2.morphologyEx(binary.astype(np.uint8), cv2.MORPH_CLOSE, SQUARE) > 0)
        result = golden.recall(binary, closed, max_passes=10_000)
        assert np.array_equal(result.image, propagation(binary, closed)), path.name
        moments = cv2.moments(result.image.astype(np.uint8), binaryImage=True)
        assert golden.centroid(result.image).count == moments["m00"]
