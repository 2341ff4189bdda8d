# amaranth: UnusedElaboratable=no
"""The adaptive-threshold kernel in Amaranth's simulator: the fast path, lanes 1, 2 and 4; and
the threshold shared by two streams."""

import random

import numpy as np
import pytest

from lanner.golden import Polarity, adaptive_threshold
from lanner.rtl.stream import pixel_layout
from lanner.rtl.threshold import AdaptiveThreshold, SharedThreshold
from lanner.sim.amaranth_stream import check_stream_kernel, receive, run_simulation, send
from lanner.sim.frames import check_beats, frame_beats, seed_gaps
from mismatch import fails_at
from threshold_cases import near_tie_frames

SEEDS = [1, 2, 3]
# The top builds its kernels without the malformed-frame checks (docs/malformed.md): one seed of
# each case runs that build too, bit-exact on the same well-formed frames.
CHECKS = [(1, False), (2, False), (3, False), (1, True)]


def frames_for(rng, lanes):
    shapes = [(1, 4), (7, 4), (5, 12), (13, 8), (3, 36)] if lanes > 1 else \
             [(1, 1), (7, 3), (3, 7), (1, 9), (9, 1), (13, 11)]
    frames = [rng.integers(0, 256, s, dtype=np.uint8) for s in shapes]
    frames.append(np.zeros(shapes[-1], np.uint8))
    frames.append(np.full(shapes[-1], 255, np.uint8))
    return frames


def run(frames, k, c, polarity, seed, lanes, tmp_path, expected=None, max_width=64, window=None,
        well_formed=False):
    """``k`` is the build's window; ``window`` the runtime one (default: k)."""
    used = k if window is None else window
    if expected is None:
        expected = [adaptive_threshold(f, used, c, polarity).astype(int) for f in frames]

    def setup(ctx, dut):
        ctx.set(dut.c, c)
        ctx.set(dut.polarity, int(polarity))
        if window is not None:
            ctx.set(dut.window, window)

    check_stream_kernel(
        lambda: AdaptiveThreshold(max_width=max_width, k=k, lanes=lanes, well_formed=well_formed),
        frames, expected,
        lanes=lanes, in_layout=pixel_layout(8, lanes), out_layout=pixel_layout(1, lanes),
        seed=seed, gaps=seed_gaps(seed), setup=setup, vcd=tmp_path / "threshold.vcd",
        idle_limit=4000)


@pytest.mark.parametrize("seed, well_formed", CHECKS)
@pytest.mark.parametrize("k", [3, 5, 9])
def test_threshold_amaranth_lanes1(seed, well_formed, k, tmp_path):
    rng = np.random.default_rng(seed)
    c = int(rng.integers(-10, 11))
    run(frames_for(rng, 1), k, c, Polarity.BOTH, seed, 1, tmp_path, well_formed=well_formed)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("lanes, k", [(2, 3), (2, 7), (4, 3), (4, 9)])
def test_threshold_amaranth_multilane(seed, lanes, k, tmp_path):
    rng = np.random.default_rng(seed)
    run(frames_for(rng, lanes), k, 4, Polarity.DARK, seed, lanes, tmp_path)


@pytest.mark.parametrize("window", [3, 5, 7, 9])
@pytest.mark.parametrize("lanes", [1, 2])
def test_threshold_amaranth_runtime_window(window, lanes, tmp_path):
    """A build for k = 9 runs any odd window up to 9 exactly as golden with that window."""
    rng = np.random.default_rng(window)
    run(frames_for(rng, lanes), 9, 3, Polarity.BOTH, 2, lanes, tmp_path, window=window)


@pytest.mark.parametrize("lanes, k, window, seed", [
    (1, 3, None, 1), (1, 9, None, 2), (1, 9, 5, 3), (2, 5, None, 3), (4, 3, None, 1),
    (4, 9, None, 2)])
def test_threshold_amaranth_near_ties(lanes, k, window, seed, tmp_path):
    """Pixels at p = mean - c and one step either side, dark and bright: a comparison off by one
    step marks some of them wrongly."""
    rng = np.random.default_rng(seed)
    c = int(rng.integers(-8, 12))
    frames = near_tie_frames(rng, [(9, 12), (13, 8), (5, 36)], window or k, c)
    run([f for f, _ in frames], k, c, Polarity.BOTH, seed, lanes, tmp_path, window=window)


@pytest.mark.parametrize("window", [0, 1, 4])
def test_threshold_amaranth_unusable_window_counts_as_k(window, tmp_path):
    rng = np.random.default_rng(11)
    frames = frames_for(rng, 1)
    expected = [adaptive_threshold(f, 9, 3, Polarity.BOTH).astype(int) for f in frames]
    run(frames, 9, 3, Polarity.BOTH, 1, 1, tmp_path, expected=expected, window=window)


def test_threshold_amaranth_wrong_expectation_fails(tmp_path):
    frame = np.random.default_rng(7).integers(0, 256, (7, 11), dtype=np.uint8)
    expected = adaptive_threshold(frame, 3, 3).astype(int)
    expected[5, 2] ^= 1
    with fails_at(r"frame 0, row 5, column 2: expected \d, got \d", tmp_path / "threshold.vcd"):
        run([frame], 3, 3, Polarity.DARK, 1, 1, tmp_path, expected=[expected])


@pytest.mark.parametrize("kwargs, message", [
    (dict(max_width=64, k=4), "odd integer of at least 3, not 4"),
    (dict(max_width=64, k=1), "odd integer of at least 3, not 1"),
    (dict(max_width=0, k=3), "Maximum width must be a positive integer, not 0"),
    (dict(max_width=63, k=3, lanes=2), "multiple of the lane count 2"),
    (dict(max_width=64, k=3, lanes=3), "Lane count must be one of 1, 2, 4, not 3"),
])
def test_threshold_rejects_bad_build_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AdaptiveThreshold(**kwargs)


def run_shared(streams, seed, vcd, well_formed=False):
    """Both streams of ``streams`` ((frames, window, c, polarity) each) through one
    SharedThreshold at once, under random gaps on all four ports; the output beats of each."""
    dut = SharedThreshold(max_width=64, k=7, well_formed=well_formed)
    got = [[], []]

    def source(n, frames, window, c, polarity):
        async def run(ctx):
            ctx.set(dut.window[n], window)
            ctx.set(dut.c[n], c)
            ctx.set(dut.polarity[n], int(polarity))
            beats = [b for f in frames for b in frame_beats(f)]
            await send(ctx, dut.i[n], pixel_layout(8), beats, random.Random(seed + n), 0.3)
        return run

    def sink(n, frames):
        async def run(ctx):
            port, bits = (dut.o0, 9) if n == 0 else (dut.o1, 1)
            got[n].extend(await receive(ctx, port, pixel_layout(bits), sum(f.size for f in frames),
                                        random.Random(seed + 10 + n), 0.3, idle_limit=4000))
        return run

    run_simulation(dut, *(sink(n, stream[0]) for n, stream in enumerate(streams)),
                   background=[source(n, *stream) for n, stream in enumerate(streams)], vcd=vcd)
    return got


@pytest.mark.parametrize("seed, well_formed", CHECKS)
def test_shared_threshold_serves_two_streams_with_their_parameters(seed, well_formed, tmp_path):
    """Frames of both streams arrive at once and take turns; each is thresholded exactly with its
    own stream's window, offset and polarity; stream 0's marks come with their gray pixels."""
    rng = np.random.default_rng(seed)
    frames = [[rng.integers(0, 256, shape, dtype=np.uint8) for shape in shapes]
              for shapes in ([(9, 40), (5, 64), (1, 1)], [(7, 7), (3, 12), (13, 5), (1, 9)])]
    streams = [(frames[0], 5, 4, Polarity.DARK), (frames[1], 7, -3, Polarity.BOTH)]
    check_shared(streams, run_shared(streams, seed, tmp_path / "shared.vcd", well_formed))


def check_shared(streams, got):
    for n, (stream_frames, window, c, polarity) in enumerate(streams):
        pixels = 2 if n == 0 else 0         # bits 1 to 8 of stream 0: the gray pixel
        check_beats([adaptive_threshold(f, window, c, polarity).astype(int) + pixels * f.astype(int)
                     for f in stream_frames], got[n])


def test_shared_threshold_near_ties(tmp_path):
    """Near-tie pixels on both streams, each at its own window and offset."""
    rng = np.random.default_rng(4)
    streams = [([f for f, _ in near_tie_frames(rng, [(9, 20)], 5, 6)], 5, 6, Polarity.BOTH),
               ([f for f, _ in near_tie_frames(rng, [(12, 14)], 7, -4)], 7, -4,
                Polarity.BOTH)]
    check_shared(streams, run_shared(streams, 4, tmp_path / "shared.vcd"))
