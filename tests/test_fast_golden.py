"""The golden model's fast twins against its definitions: operator by operator on random and
edge-case images, then whole frame sequences record by record (``docs/system.md``, "Speed").

The definitions are checked against independent oracles in test_golden.py and
test_blobs_golden.py; here the definitions are the oracle of the fast paths that the per-frame
system runs.
"""

from pathlib import Path

import cv2
import numpy as np
import pytest

import lanner.golden._strips as strips_module
from lanner.golden.blobs import (BlobTable, Scored, _roots, blobs, fast_blobs,
                                 fast_gated_candidate, fast_sky_step_limit, gated_candidate,
                                 select, sky_step_limit)
from lanner.golden.centroid import Moments, centroid, gated
from lanner.golden.contrast import (FAST_MAX_S, contrast, fast_contrast,
                                   fast_contrast_and_score, fast_score, score)
from lanner.golden.gray import fast_gray, gray
from lanner.golden.kalman import Params
from lanner.golden.morph import close, fast_close
from lanner.golden.protocol import encode_record
from lanner.golden.recall import _bitset_forward_pass, _forward_pass, fast_recall, recall
from lanner.golden.segment import fast_segment, segment
from lanner.golden.system import FAST, REFERENCE, Config, System
from lanner.golden.threshold import (FAST_MAX_K, Polarity, _sum_depth, adaptive_threshold,
                                     box_sum, fast_adaptive_threshold, rounded_mean)
from lanner.host.scene import ENCOUNTERS, Camera, render_sequence
from contrast_cases import near_tie_cases, sky_frame
from recall_cases import ADVERSARIAL
from synthetic import moving_target
from test_golden import random_binary, random_gray, random_shape

ASSET = Path(__file__).resolve().parents[1] / "host" / "assets" / "V_AIRPLANE_012_f100.png"
EDGE_SHAPES = [(1, 1), (1, 40), (40, 1), (3, 5), (2, 2), (17, 9)]


def edge_images(shape, rng):
    """All-0, all-255, random and two-level images of ``shape``."""
    return {"zeros": np.zeros(shape, np.uint8), "full": np.full(shape, 255, np.uint8),
            "random": rng.integers(0, 256, shape, dtype=np.uint8),
            "levels": (rng.integers(0, 2, shape) * 255).astype(np.uint8)}


# --- gray ---------------------------------------------------------------------------------------

def test_gray_on_all_colours():
    b, g, r = np.meshgrid(np.arange(256), np.arange(256), np.arange(256), indexing="ij")
    bgr = np.stack([b, g, r], axis=-1).astype(np.uint8).reshape(4096, 4096, 3)
    np.testing.assert_array_equal(fast_gray(bgr), gray(bgr))


@pytest.mark.parametrize("shape", [(1, 1, 3), (1, 9, 3), (9, 1, 3), (31, 17, 3)])
def test_gray_edge_shapes(shape):
    bgr = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    got = fast_gray(bgr)
    assert got.shape == shape[:2] and np.array_equal(got, gray(bgr))


def test_gray_rejects_as_the_definition():
    for bad, message in ((np.zeros((4, 4), np.uint8), "shape"), (np.zeros((0, 4, 3), np.uint8), "empty"),
                         (np.zeros((4, 4, 3), np.float32), "uint8")):
        with pytest.raises(ValueError, match=message):
            fast_gray(bad)


# --- adaptive threshold -------------------------------------------------------------------------

@pytest.mark.parametrize("k", range(3, 32, 2))
def test_rounded_mean_of_every_box_sum(k):
    """Step 3 of the exactness argument, for every S a k×k window of uint8 pixels can have."""
    s = np.arange(255 * k * k + 1)
    want = (2 * s + k * k) // (2 * k * k)
    got = rounded_mean(s.astype(_sum_depth(k)[1]).reshape(1, -1), k).ravel()
    np.testing.assert_array_equal(got, want)


def test_rounded_mean_next_to_every_tie():
    """Up to the largest fast window, the box sums nearest to each n + 1/2 and the extremes."""
    for k in range(3, FAST_MAX_K + 1, 2):
        k2 = k * k
        n = np.arange(256)
        s = np.concatenate([n * k2 + (k2 - 1) // 2, n * k2 + (k2 + 1) // 2, [0, 255 * k2]])
        s = s[s <= 255 * k2]
        got = rounded_mean(s.astype(_sum_depth(k)[1]).reshape(1, -1), k).ravel()
        np.testing.assert_array_equal(got, (2 * s + k2) // (2 * k2), err_msg=f"k = {k}")


def assert_same_marks(got, want, shape, where, dtype=bool):
    """A fast twin's marks (or scores) equal the definition's; else the first pixel that
    differs."""
    assert got.dtype == dtype and got.shape == shape
    if not np.array_equal(got, want):
        row, col = np.argwhere(got != want)[0]
        pytest.fail(f"{where}: row {row}, column {col}, expected {want[row, col]}, "
                    f"got {got[row, col]}")


def assert_threshold_equal(image, k, c, polarity, where):
    assert_same_marks(fast_adaptive_threshold(image, k, c, polarity),
                      adaptive_threshold(image, k, c, polarity), image.shape,
                      f"{where}: k {k}, c {c}, {polarity!r}")


def test_threshold_random():
    rng = np.random.default_rng(11)
    for case in range(300):
        shape = random_shape(rng)
        image = random_gray(rng, shape)
        k = int(rng.choice([*range(3, 32, 2), 45, 127, 129]))   # 129: beyond the fast windows
        c = int(rng.integers(-300, 301)) if case % 4 == 0 else int(rng.integers(-30, 31))
        assert_threshold_equal(image, k, c, Polarity(int(rng.integers(1, 4))), f"case {case}")


@pytest.mark.parametrize("shape", EDGE_SHAPES)
@pytest.mark.parametrize("k", [3, 15, 17, 31])
def test_threshold_edge_cases(shape, k):
    """1×1, one row, one column, windows larger than the image, all-0, all-255; offsets at
    and past the ends of the uint8 differences."""
    for name, image in edge_images(shape, np.random.default_rng(k)).items():
        for c in (-300, -256, -255, -254, -1, 0, 1, 254, 255, 256, 300):
            for polarity in Polarity:
                assert_threshold_equal(image, k, c, polarity, f"{name} {shape}")


def near_tie_offsets(rng, image, k, pixels=3):
    """Offsets c that put ``pixels`` random pixels at p = mean - c - 1, mean - c, mean - c + 1
    (dark) and at the same distances from mean + c (bright): the edges of both comparisons."""
    mean = (2 * box_sum(image, k) + k * k) // (2 * k * k)
    v = (mean - image.astype(np.int64)).ravel()
    return sorted({int(s * v[i] + d) for i in rng.integers(0, v.size, pixels) for d in (-1, 0, 1)
                   for s in (1, -1)})


def test_threshold_near_ties():
    rng = np.random.default_rng(12)
    for case in range(120):
        shape = (int(rng.integers(1, 40)), int(rng.integers(1, 40)))
        image = random_gray(rng, shape)
        k = int(rng.choice(range(3, 32, 2)))
        for c in near_tie_offsets(rng, image, k):
            for polarity in Polarity:
                assert_threshold_equal(image, k, c, polarity, f"case {case}")


def strips_of(monkeypatch, rows, cols):
    """Make the fast twins that work in strips (the threshold, the local contrast) cut frames
    ``cols`` wide into strips of ``rows`` rows."""
    monkeypatch.setattr(strips_module, "STRIP_PIXELS", rows * cols)


@pytest.mark.parametrize("strip", [1, 2, 3, 5, 8])
def test_threshold_in_strips(strip, monkeypatch):
    """Strips of a few rows: many strip boundaries, a last strip shorter than the others, halos
    (k // 2 rows) longer than a strip and than the frame, the top and bottom replicated into the
    first and last strips; sums in uint16 (k <= 15) and int32 up to the largest fast window,
    every polarity, offsets at near ties and at and past the ends of the differences."""
    rng = np.random.default_rng(50 + strip)
    for case in range(40):
        shape = random_shape(rng, largest=40)
        strips_of(monkeypatch, strip, shape[1])
        image = random_gray(rng, shape)
        k = int(rng.choice([3, 5, 7, 15, 17, 31, 63, FAST_MAX_K]))
        offsets = (near_tie_offsets(rng, image, k, pixels=2)
                   + [int(rng.integers(-300, 301)), int(rng.integers(-30, 31))])
        for c in offsets:
            for polarity in Polarity:
                assert_threshold_equal(image, k, c, polarity, f"case {case}, strips of {strip}")
    for shape in EDGE_SHAPES:
        strips_of(monkeypatch, strip, shape[1])
        for name, image in edge_images(shape, rng).items():
            for k in (3, 15, 17, FAST_MAX_K):
                for c in (-256, -255, -254, 0, 1, 255, 256):
                    for polarity in Polarity:
                        assert_threshold_equal(image, k, c, polarity,
                                               f"{name} {shape}, strips of {strip}")


def test_threshold_near_ties_across_default_strips():
    """A frame of three strips at the default size (the last one short), with offsets at near
    ties."""
    cols = 1100
    rows = 2 * (strips_module.STRIP_PIXELS // cols) + 57
    rng = np.random.default_rng(13)
    images = {"sky": sky_frame(rng, (rows, cols)),
              "noise": rng.integers(0, 256, (rows, cols), dtype=np.uint8)}
    for name, image in images.items():
        for k in (15, 31):
            for c in near_tie_offsets(rng, image, k, pixels=2):
                for polarity in Polarity:
                    assert_threshold_equal(image, k, c, polarity, f"{name} {rows} x {cols}")


@pytest.mark.parametrize("strip", [None, 37])
def test_threshold_on_the_bundled_real_frame(strip, monkeypatch):
    image = gray(cv2.imread(str(ASSET), cv2.IMREAD_COLOR))
    if strip:
        strips_of(monkeypatch, strip, image.shape[1])
    for k, c in ((15, 20), (7, 8), (31, -3), (3, 0)):
        for polarity in Polarity:
            assert_threshold_equal(image, k, c, polarity, ASSET.name)


def test_threshold_rejects_as_the_definition():
    for args, message in (((np.zeros((4, 4), np.int16), 3, 0), "uint8"),
                          ((np.zeros((4, 4), np.uint8), 4, 0), "odd integer"),
                          ((np.zeros((4, 4), np.uint8), 3, 0.5), "integer"),
                          ((np.zeros((4, 4), np.uint8), 3, 0, "sideways"), "polarity")):
        with pytest.raises(ValueError, match=message):
            fast_adaptive_threshold(*args)


# --- local contrast -----------------------------------------------------------------------------

def assert_contrast_equal(image, s, d, c_l, polarity, where):
    """The marks and the scores, alone and from one pass, against the definitions."""
    where = f"{where}: s {s}, d {d}, c_l {c_l}, {polarity!r}"
    marks, scores = contrast(image, s, d, c_l, polarity), score(image, s, d, polarity)
    both = fast_contrast_and_score(image, s, d, c_l, polarity)
    assert_same_marks(fast_contrast(image, s, d, c_l, polarity), marks, image.shape, where)
    assert_same_marks(both[0], marks, image.shape, where)
    for got in (fast_score(image, s, d, polarity), both[1]):
        assert_same_marks(got, scores, image.shape, f"{where}, score", np.uint8)


def test_contrast_random():
    rng = np.random.default_rng(31)
    for case in range(200):
        shape = random_shape(rng)
        s, d = int(rng.choice([1, 3, 5, 7, 9, 13])), int(rng.integers(1, 7))   # 9, 13: int32
        c_l = int(rng.integers(-600, 601)) if case % 5 == 0 else int(rng.integers(-4, 20))
        assert_contrast_equal(random_gray(rng, shape), s, d, c_l,
                              Polarity(int(rng.integers(1, 4))), f"case {case}")


@pytest.mark.parametrize("shape", EDGE_SHAPES)
def test_contrast_edge_cases(shape):
    """1×1, one row, one column, windows larger than the image, all-0, all-255, two levels;
    thresholds at and past the ends of the scores (±510 grey levels·2s²)."""
    for name, image in edge_images(shape, np.random.default_rng(5)).items():
        for s, d in ((1, 1), (3, 3), (5, 2), (11, 1)):
            for c_l in (-511, -510, -1, 0, 1, 7, 510, 511):
                for polarity in Polarity:
                    assert_contrast_equal(image, s, d, c_l, polarity, f"{name} {shape}")


@pytest.mark.parametrize("s, d", [(1, 1), (3, 3), (3, 2), (5, 4)])
def test_contrast_near_ties(s, d):
    """Scores exactly at c_l·s² and one step either side, bright and dark."""
    frames, thresholds = near_tie_cases(np.random.default_rng(s + d), [(17, 20), (21, 16),
                                                                       (9, 40)], s, d)
    for c_l in thresholds:
        for n, frame in enumerate(frames):
            for polarity in Polarity:
                assert_contrast_equal(frame, s, d, c_l, polarity, f"frame {n}")


@pytest.mark.parametrize("strip", [1, 2, 3, 5, 8])
def test_contrast_in_strips(strip, monkeypatch):
    """Strips of a few rows: many strip boundaries, a last strip shorter than the others, halos
    (d + s // 2 rows) longer than a strip and than the frame, the top and bottom replicated into
    the first and last strips; sums in int16 (s <= 7) and int32, every polarity, c_l negative
    too."""
    rng = np.random.default_rng(40 + strip)
    for case in range(40):
        shape = random_shape(rng, largest=40)
        strips_of(monkeypatch, strip, shape[1])
        image = random_gray(rng, shape) if case % 3 else sky_frame(rng, shape)
        s, d = int(rng.choice([1, 3, 5, 7, 9])), int(rng.integers(1, 5))
        c_l = int(rng.integers(-600, 601)) if case % 5 == 0 else int(rng.integers(-4, 20))
        for polarity in Polarity:
            assert_contrast_equal(image, s, d, c_l, polarity, f"case {case}, strips of {strip}")
    for shape in EDGE_SHAPES:
        strips_of(monkeypatch, strip, shape[1])
        for name, image in edge_images(shape, rng).items():
            for c_l in (-511, 0, 1, 511):
                for polarity in Polarity:
                    assert_contrast_equal(image, 3, 3, c_l, polarity,
                                          f"{name} {shape}, strips of {strip}")


def test_contrast_near_ties_across_default_strips():
    """A frame of three strips at the default size (the last one short), with scores at c_l·s²
    and one step either side."""
    cols = 1100
    rows = 2 * (strips_module.STRIP_PIXELS // cols) + 57
    frames, thresholds = near_tie_cases(np.random.default_rng(7), [(rows, cols)], 3, 3)
    for c_l in thresholds:
        for polarity in Polarity:
            assert_contrast_equal(frames[0], 3, 3, c_l, polarity, f"{rows} x {cols}")


def test_contrast_largest_cells():
    """Sums near the top of int32 (s = FAST_MAX_S: 2C = 510·s² on a white frame, the margin
    ±511·s²) and, past it, the definition: 2×3 frames, whose cells reach far past the border."""
    images = {"full": np.full((2, 3), 255, np.uint8),
              "levels": np.array([[255, 0, 255], [0, 0, 255]], np.uint8)}
    for name, image in images.items():
        for c_l in (-511, -1, 0, 511):
            for polarity in Polarity:
                assert_contrast_equal(image, FAST_MAX_S, 1, c_l, polarity, name)
    assert_contrast_equal(images["levels"], FAST_MAX_S + 2, 1, 0, Polarity.BOTH, "levels")


@pytest.mark.parametrize("strip", [None, 37])
def test_contrast_on_the_bundled_real_frame(strip, monkeypatch):
    image = gray(cv2.imread(str(ASSET), cv2.IMREAD_COLOR))
    if strip:
        strips_of(monkeypatch, strip, image.shape[1])
    for s, d, c_l in ((3, 3, 7), (1, 2, 4), (5, 4, 3)):
        for polarity in Polarity:
            assert_contrast_equal(image, s, d, c_l, polarity, ASSET.name)


def test_contrast_rejects_as_the_definition():
    for args, message in (((np.zeros((4, 4), np.int16),), "uint8"),
                          ((np.zeros((4, 4), np.uint8), 2), "odd integer of at least 1"),
                          ((np.zeros((4, 4), np.uint8), 3, 0), "positive integer"),
                          ((np.zeros((4, 4), np.uint8), 3, 3, 0.5), "integer"),
                          ((np.zeros((4, 4), np.uint8), 3, 3, 7, "sideways"), "polarity")):
        with pytest.raises(ValueError, match=message):
            fast_contrast(*args)


# --- sky limit, blob table, gate stage ----------------------------------------------------------

def test_sky_step_limit():
    rng = np.random.default_rng(13)
    shapes = [random_shape(rng) for _ in range(100)] + EDGE_SHAPES
    for shape in shapes:
        stepped = rng.integers(0, 256, shape).astype(np.uint8)
        stepped[shape[0] // 2:] //= 2
        for image in (stepped, np.zeros(shape, np.uint8), np.full(shape, 255, np.uint8)):
            for distance, step in ((1, 0), (8, 5), (3, 40), (8, 255)):
                assert (fast_sky_step_limit(image, distance, step)
                        == sky_step_limit(image, distance, step)), shape


def random_gate(rng, shape):
    if rng.random() < 0.2:
        return None
    return (int(rng.integers(-10, shape[1] + 5)), int(rng.integers(-10, shape[0] + 5)),
            int(rng.integers(0, shape[1] + 15)), int(rng.integers(0, shape[0] + 15)))


def assert_same_blobs(image, gate, score=None):
    """The fast table against the definition's list (with ``score``, peaks too)."""
    want = blobs(gated(image, gate), score)
    table = fast_blobs(image, gate, score)
    got = table.moments() if score is None else table.scored()
    assert got == want, f"shape {image.shape}, gate {gate}"     # order included
    assert table.total() == centroid(gated(image, gate))
    return table, want


def test_blobs_random():
    rng = np.random.default_rng(14)
    for n in range(400):
        shape = random_shape(rng, largest=60)
        image = random_binary(rng, shape, density=float(rng.choice([0.02, 0.2, 0.5, 0.8])))
        # Scores of few levels (peaks tie, the count decides) or of all 256, or none.
        score = (None, rng.integers(0, 3, shape), rng.integers(0, 256, shape))[n % 3]
        score = score if score is None else score.astype(np.uint8)
        table, want = assert_same_blobs(image, random_gate(rng, shape), score)
        for max_side in (1, 2, 5, 64):
            for min_count in (1, 3, 10):
                assert table.select(max_side, min_count) == select(want, max_side, min_count)


@pytest.mark.parametrize("shape", EDGE_SHAPES)
def test_blobs_edge_cases(shape):
    rng = np.random.default_rng(15)
    gates = [None, (0, 0, 0, 0), (-5, -5, 3, 3), (shape[1], shape[0], 4, 4), (1, 0, 1, 99),
             (-3, -3, shape[1] + 6, shape[0] + 6)]
    for image in (np.zeros(shape, bool), np.ones(shape, bool), random_binary(rng, shape)):
        for gate in gates:
            assert_same_blobs(image, gate)


@pytest.mark.parametrize("name", sorted(ADVERSARIAL))
def test_blobs_adversarial_shapes(name):
    """Serpentines, spirals and diagonal chains: long merge chains for the union step."""
    mask, _ = ADVERSARIAL[name]()
    assert_same_blobs(mask, None)
    assert_same_blobs(~mask, None)


def test_blobs_comb_merges_at_the_last_row():
    image = np.zeros((30, 41), bool)
    image[:, ::2] = True
    image[-1] = True
    assert_same_blobs(image, None)
    assert_same_blobs(image[::-1], None)


def table_of(candidates):
    """A BlobTable of Scored candidates (or of Moments, peaks 0)."""
    scored = [c if isinstance(c, Scored) else Scored(c, 0) for c in candidates]
    return BlobTable(*(np.array(column, np.int64) for column in
                       zip(*(tuple(c.moments) + (c.peak,) for c in scored))))


def test_select_ties_in_every_member():
    """Candidates equal but in one member of the key (the peak included), in both orders, and
    random near-ties."""
    base = Scored(Moments(5, 10, 10, 2, 4, 3, 5), 7)
    for member in ("peak", *Moments._fields):
        for delta in (-1, 1):
            other = (base._replace(peak=base.peak + delta) if member == "peak" else
                     base._replace(moments=base.moments._replace(
                         **{member: getattr(base.moments, member) + delta})))
            for candidates in ([base, other], [other, base]):
                assert table_of(candidates).select(8, 1) == select(candidates, 8, 1), member
    rng = np.random.default_rng(16)
    for n in range(300):
        moments = [Moments(*(int(v) for v in rng.integers(0, 3, 7))) for _ in range(8)]
        moments = [m._replace(xmax=m.xmin + m.xmax, ymax=m.ymin + m.ymax, count=m.count + 1)
                   for m in moments]
        candidates = moments if n % 2 else [Scored(m, int(rng.integers(0, 3))) for m in moments]
        for max_side in (1, 2, 3):
            for min_count in (1, 2, 3):
                assert (table_of(candidates).select(max_side, min_count)
                        == select(candidates, max_side, min_count))


def test_gate_stage_random():
    rng = np.random.default_rng(17)
    for _ in range(200):
        shape = random_shape(rng, largest=60)
        image = random_binary(rng, shape, density=float(rng.choice([0.02, 0.3])))
        gate = random_gate(rng, shape) or (0, 0, shape[1], shape[0])
        assert fast_gated_candidate(image, gate, 6, 2) == gated_candidate(image, gate, 6, 2)
        score = rng.integers(0, 4, shape).astype(np.uint8)
        assert (fast_gated_candidate(image, gate, 6, 2, score)
                == gated_candidate(image, gate, 6, 2, score))


def test_union_of_a_long_chain():
    """A path through randomly numbered nodes, which takes the union several rounds: one
    component, rooted at its smallest node."""
    n = 500
    order = np.random.default_rng(18).permutation(n)
    roots = _roots(order[:-1], order[1:], n)
    assert (roots == 0).all()


# --- closing, recall, segmentation --------------------------------------------------------------

def test_close_random_and_edges():
    rng = np.random.default_rng(19)
    shapes = [random_shape(rng) for _ in range(200)] + EDGE_SHAPES
    for shape in shapes:
        for image in (random_binary(rng, shape), np.zeros(shape, bool), np.ones(shape, bool)):
            got = fast_close(image)
            assert got.dtype == bool and got.shape == shape and np.array_equal(got, close(image))


def test_bitset_pass_is_the_forward_pass():
    rng = np.random.default_rng(20)
    for _ in range(300):
        shape = random_shape(rng, largest=140)      # rows wider than 64 and 128 bits
        state, mask = random_binary(rng, shape, 0.05), random_binary(rng, shape)
        np.testing.assert_array_equal(_bitset_forward_pass(state, mask), _forward_pass(state, mask))


def assert_same_recall(marker, mask, max_passes, where):
    got, want = fast_recall(marker, mask, max_passes), recall(marker, mask, max_passes)
    assert (got.passes, got.converged) == (want.passes, want.converged), (
        f"{where}, cap {max_passes}: passes/converged {got.passes}/{got.converged}, "
        f"expected {want.passes}/{want.converged}")
    assert np.array_equal(got.image, want.image), f"{where}, cap {max_passes}"


def test_recall_random_with_caps():
    rng = np.random.default_rng(21)
    for case in range(300):
        shape = random_shape(rng, largest=64)
        mask = random_binary(rng, shape)
        marker = random_binary(rng, shape, density=float(rng.uniform(0, 0.1)))
        for cap in (1, 2, 3, 4, 7, 32):
            assert_same_recall(marker, mask, cap, f"case {case}, shape {shape}")


@pytest.mark.parametrize("name", sorted(ADVERSARIAL))
def test_recall_adversarial_every_cap(name):
    """Many passes: every cap up to convergence gives the same partial wave."""
    mask, (y, x) = ADVERSARIAL[name]()
    marker = np.zeros_like(mask)
    marker[y, x] = True
    passes = recall(marker, mask, 10_000).passes
    for cap in range(1, passes + 2):
        assert_same_recall(marker, mask, cap, name)


def test_recall_empty_and_outside_markers():
    mask = np.zeros((5, 5), bool)
    mask[1:4, 1:4] = True
    outside = np.zeros_like(mask)
    outside[0, 0] = True
    for marker in (outside, np.zeros_like(mask), mask):
        for cap in (1, 2, 3):
            assert_same_recall(marker, mask, cap, "small")
    for shape in EDGE_SHAPES:
        for cap in (1, 2):
            assert_same_recall(np.ones(shape, bool), np.ones(shape, bool), cap, f"full {shape}")
            assert_same_recall(np.zeros(shape, bool), np.zeros(shape, bool), cap, f"empty {shape}")


def test_segment_random():
    rng = np.random.default_rng(22)
    for case in range(200):
        shape = random_shape(rng, largest=64)
        roi = random_gray(rng, shape)
        marker = random_binary(rng, shape, density=float(rng.uniform(0, 0.2)))
        k, c, cap = int(rng.choice([3, 5, 7, 9])), int(rng.integers(-5, 20)), int(rng.choice([2, 3, 32]))
        got, want = fast_segment(roi, marker, k, c, cap), segment(roi, marker, k, c, cap)
        assert got.passes == want.passes and got.converged == want.converged, case
        assert got.moments == want.moments and np.array_equal(got.silhouette, want.silhouette), case


# --- whole sequences, record by record ----------------------------------------------------------

class ReferenceSystem(System):
    stages = REFERENCE


def test_system_runs_the_fast_stages():
    assert System.stages is FAST and ReferenceSystem.stages is REFERENCE
    assert all(fast is not reference for fast, reference in zip(FAST, REFERENCE))


def assert_same_records(frames, where, config=Config(), horizons=None):
    """Fast and reference systems over ``frames``: equal records and equal record bytes."""
    fast, reference = System(config), ReferenceSystem(config)
    horizons = [None] * len(frames) if horizons is None else horizons
    for n, (frame, horizon) in enumerate(zip(frames, horizons, strict=True)):
        got, want = fast.step(frame, horizon), reference.step(frame, horizon)
        if got != want:
            field = next(f for f in got._fields if getattr(got, f) != getattr(want, f))
            pytest.fail(f"{where}: frame {n}, {field}: expected {getattr(want, field)}, "
                        f"got {getattr(got, field)}")
        assert encode_record(got) == encode_record(want), f"{where}: frame {n}"
    return fast


CONFIGS = {
    "defaults": Config(),
    "dark, window 31": Config(polarity=Polarity.DARK, k_g=31, c_g=12),
    "bright, low offsets": Config(polarity=Polarity.BRIGHT, c_g=4, k_r=3, c_r=-2),
    "recall cap 2, no sky limit": Config(max_passes=2, sky_step=0, blob_min=1),
    "small blobs, quick confirmation": Config(blob_max=8, confirm_n=1, confirm_m=1,
                                              kalman=Params(miss_limit=2)),
}


@pytest.mark.parametrize("name", CONFIGS)
def test_records_on_synthetic_sequences(name):
    frames, _ = moving_target(frames=14, hidden={6, 7, 11})
    for frame in frames[4:]:
        frame[100:110, 180:190] = 20                  # a dark distractor
        frame[112:] = np.where(np.arange(200) % 3, 60, 200).astype(np.uint8)   # ground
    assert_same_records(frames, f"synthetic, {name}", CONFIGS[name])
    colour = [np.repeat(f[..., None], 3, axis=2) for f in frames]
    assert_same_records(colour, f"synthetic colour, {name}", CONFIGS[name], horizons=[118] * 14)


def test_records_on_the_bundled_real_frame():
    """The bundled Halmstad frame, moved a few pixels per frame, in colour and in gray."""
    bgr = cv2.imread(str(ASSET), cv2.IMREAD_COLOR)
    frames = [np.roll(bgr, (n, 3 * n), axis=(0, 1)) for n in range(10)]
    for name, config in (("defaults", Config()), ("offset 8", Config(c_g=8, max_passes=3))):
        assert_same_records(frames, f"{ASSET.name}, {name}", config)
    assert_same_records([gray(f) for f in frames], f"{ASSET.name} gray")


@pytest.mark.parametrize("encounter, clouds", [("head-on", "medium"), ("crossing", "high")])
def test_records_on_a_rendered_encounter(encounter, clouds):
    rendered = list(render_sequence(ENCOUNTERS[encounter], Camera(512, 256, 60.0), frames=24,
                                    fps=24 / 27.0, clouds=clouds, seed=0))
    frames = [image for image, _ in rendered]
    assert_same_records(frames, f"{encounter}/{clouds}",
                        horizons=[truth["horizon_row"] for _, truth in rendered])
    assert_same_records(frames, f"{encounter}/{clouds} without horizon", Config(c_g=12))


def test_records_on_a_real_clip(halmstad_frames):
    clip = halmstad_frames[0].parent.parent / "clips" / "V_AIRPLANE_012.mp4"
    if not clip.exists():
        pytest.skip(f"{clip} not found")
    capture = cv2.VideoCapture(str(clip))
    frames = []
    while len(frames) < 40:
        ok, frame = capture.read()
        assert ok, f"cannot read {clip}"
        frames.append(frame)
    capture.release()
    system = assert_same_records(frames, clip.name)
    assert system.frame == 40
    assert_same_records(frames[:20], f"{clip.name}, offset 10, cap 3", Config(c_g=10, max_passes=3))


def test_records_for_any_array_layout():
    """OpenCV takes numpy arrays of every layout a caller may hand over: the same records."""
    bgr = cv2.imread(str(ASSET), cv2.IMREAD_COLOR)
    frames = {"Fortran order": np.asfortranarray(bgr), "crop": bgr[10:300, 5:400],
              "channels reversed twice": np.ascontiguousarray(bgr[..., ::-1])[..., ::-1],
              "gray turned by 180°": gray(bgr)[::-1, ::-1], "gray strided": gray(bgr)[::2, ::3],
              "gray transposed": gray(bgr).T}
    for name, frame in frames.items():
        assert_same_records([frame] * 3, name)
