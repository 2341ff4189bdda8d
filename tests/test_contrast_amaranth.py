# amaranth: UnusedElaboratable=no
"""The local-contrast kernel in Amaranth's simulator: lanes 1, 2 and 4, cell sides 1, 3, 5,
near ties of the comparisons, the runtime threshold and polarity."""

import numpy as np
import pytest

from lanner.golden.contrast import contrast, score
from lanner.golden.threshold import Polarity
from lanner.rtl.contrast import LocalContrast
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import check_stream_kernel
from lanner.sim.frames import seed_gaps
from contrast_cases import near_tie_cases, sky_frame
from mismatch import fails_at

# The default build (3, 3) with every seed, one of them without the malformed-frame checks
# (the top's build); other geometries with one seed each.
CHECKS = [(1, False), (2, False), (3, True)]


def frames_for(rng, lanes, s=3):
    shapes = [(1, 4), (7, 4), (5, 12), (13, 8), (3, 36)] if lanes > 1 else \
             [(1, 1), (7, 3), (3, 7), (1, 9), (9, 1), (13, 11), (20, 17)]
    frames = [rng.integers(0, 256, shape, dtype=np.uint8) for shape in shapes]
    frames.append(sky_frame(rng, shapes[-1], s))
    frames.append(np.zeros(shapes[-1], np.uint8))
    frames.append(np.full(shapes[-1], 255, np.uint8))
    return frames


def run(frames, s, d, c_l, polarity, seed, lanes, tmp_path, expected=None, max_width=64,
        well_formed=False, marked=False, scored=False):
    if expected is None:
        expected = [contrast(f, s, d, c_l, polarity).astype(int) for f in frames]

    def setup(ctx, dut):
        ctx.set(dut.c_l, c_l)
        ctx.set(dut.polarity, int(polarity))

    check_stream_kernel(
        lambda: LocalContrast(max_width=max_width, s=s, d=d, lanes=lanes, marked=marked,
                              scored=scored, well_formed=well_formed),
        frames, expected, lanes=lanes, in_layout=pixel_layout(9 if marked else 8, lanes),
        out_layout=pixel_layout((9 if marked else 1) + 8 * scored, lanes),
        seed=seed, gaps=seed_gaps(seed), setup=setup, vcd=tmp_path / "contrast.vcd",
        idle_limit=4000)


@pytest.mark.parametrize("s, d, seed, well_formed", [
    *((3, 3, seed, well_formed) for seed, well_formed in CHECKS),
    (1, 1, 1, False), (5, 2, 2, False), (3, 4, 3, False), (1, 4, 2, True)])
def test_contrast_amaranth_lanes1(s, d, seed, well_formed, tmp_path):
    rng = np.random.default_rng(seed)
    c_l = int(rng.integers(-4, 12))
    run(frames_for(rng, 1, s), s, d, c_l, Polarity(seed), seed, 1, tmp_path,
        well_formed=well_formed)


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("lanes, s, d", [(2, 3, 3), (2, 1, 2), (4, 3, 3), (4, 5, 1)])
def test_contrast_amaranth_multilane(seed, lanes, s, d, tmp_path):
    rng = np.random.default_rng(seed)
    run(frames_for(rng, lanes, s), s, d, 5, Polarity.BOTH, seed, lanes, tmp_path)


@pytest.mark.parametrize("lanes, seed, well_formed", [(1, 1, True), (1, 2, False),
                                                      (2, 3, False), (4, 2, True)])
def test_contrast_amaranth_marked(lanes, seed, well_formed, tmp_path):
    """``marked``, as the top runs it after the threshold: each pixel's incoming mark (bit 0)
    ORed with the kernel's, its gray value (bits 1 to 8) kept, both aligned with the marks."""
    rng = np.random.default_rng(seed)
    frames = frames_for(rng, lanes)
    marks = [rng.random(f.shape) < 0.2 for f in frames]
    polarity = Polarity(seed)
    inputs = [m | f.astype(int) << 1 for f, m in zip(frames, marks)]
    expected = [(m | contrast(f, 3, 3, 6, polarity)) | f.astype(int) << 1
                for f, m in zip(frames, marks)]
    run(inputs, 3, 3, 6, polarity, seed, lanes, tmp_path, expected, well_formed=well_formed,
        marked=True)


@pytest.mark.parametrize("lanes, s, d, polarity, seed, well_formed", [
    (1, 3, 3, Polarity.BOTH, 1, True), (1, 3, 3, Polarity.DARK, 2, False),
    (1, 1, 2, Polarity.BRIGHT, 3, False), (1, 5, 1, 0, 1, False),
    (2, 3, 3, Polarity.BOTH, 2, False), (4, 3, 2, Polarity.BRIGHT, 3, True)])
def test_contrast_amaranth_scored(lanes, s, d, polarity, seed, well_formed, tmp_path):
    """``scored`` (the top: ``marked`` too): each pixel's score in bits 9 to 16, above its mark
    and gray value; frames with strong dots so that scores saturate at 255 too, polarity 0
    scores 0."""
    rng = np.random.default_rng(seed)
    frames = frames_for(rng, lanes, s)
    dots = np.full((20, 16), 255, np.uint8)       # s×s black squares: scores of 255 from s = 3
    for y, x in zip(range(0, dots.shape[0], 2 * d + s), range(1, dots.shape[1], 3)):
        dots[y:y + s, x:x + s] = 0
    frames += [dots, 255 - dots]
    marks = [rng.random(f.shape) < 0.2 for f in frames]
    inputs = [m | f.astype(int) << 1 for f, m in zip(frames, marks)]
    expected = [m | (contrast(f, s, d, 4, polarity) if polarity else 0) | f.astype(int) << 1
                | (score(f, s, d, polarity).astype(int) << 9 if polarity else 0)
                for f, m in zip(frames, marks)]
    assert any((e >> 9 == 0).any() for e in expected)
    assert any((e >> 9 == 255).any() for e in expected) == (s > 1 and polarity != 0)
    run(inputs, s, d, 4, polarity, seed, lanes, tmp_path, expected, well_formed=well_formed,
        marked=True, scored=True)


@pytest.mark.parametrize("lanes, s, d, seed", [(1, 3, 3, 1), (1, 1, 1, 2), (1, 5, 4, 3),
                                               (2, 3, 2, 2), (4, 3, 3, 3)])
def test_contrast_amaranth_near_ties(lanes, s, d, seed, tmp_path):
    """Scores exactly at c_l·s² and one step either side, bright and dark: a comparison off by
    one step marks some of them wrongly."""
    frames, thresholds = near_tie_cases(np.random.default_rng(s + d), [(17, 20), (21, 16),
                                                                       (9, 40)], s, d)
    for c_l in thresholds:
        run(frames, s, d, c_l, Polarity.BOTH, seed, lanes, tmp_path)


@pytest.mark.parametrize("c_l", [-512, -511, -510, 510, 511])
def test_contrast_amaranth_threshold_extremes(c_l, tmp_path):
    """The ends of the runtime threshold's range: every pixel marked, or none."""
    rng = np.random.default_rng(8)
    frames = [rng.integers(0, 256, (9, 13), dtype=np.uint8), np.zeros((5, 7), np.uint8)]
    run(frames, 3, 2, c_l, Polarity.BOTH, 1, 1, tmp_path)


def test_contrast_amaranth_polarity_zero_marks_nothing(tmp_path):
    rng = np.random.default_rng(9)
    frames = frames_for(rng, 1)
    run(frames, 3, 3, -5, 0, 2, 1, tmp_path,
        expected=[np.zeros(f.shape, int) for f in frames])


def test_contrast_amaranth_wrong_expectation_fails(tmp_path):
    frame = sky_frame(np.random.default_rng(7), (9, 11))
    expected = contrast(frame, 3, 3, 2).astype(int)
    expected[5, 2] ^= 1
    with fails_at(r"frame 0, row 5, column 2: expected \d, got \d", tmp_path / "contrast.vcd"):
        run([frame], 3, 3, 2, Polarity.BOTH, 1, 1, tmp_path, expected=[expected])


@pytest.mark.parametrize("kwargs, message", [
    (dict(max_width=64, s=4), "Cell side must be an odd integer of at least 1, not 4"),
    (dict(max_width=64, s=0), "Cell side must be an odd integer of at least 1, not 0"),
    (dict(max_width=64, d=0), "Cell distance must be a positive integer, not 0"),
    (dict(max_width=0), "Maximum width must be a positive integer, not 0"),
    (dict(max_width=63, lanes=2), "multiple of the lane count 2"),
    (dict(max_width=64, lanes=3), "Lane count must be one of 1, 2, 4, not 3"),
])
def test_contrast_rejects_bad_build_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LocalContrast(**kwargs)
