# amaranth: UnusedElaboratable=no
"""ROI capture in Amaranth's simulator, against golden: clamping, cutting, replay."""

import random

import numpy as np
import pytest

from lanner.golden.roi import capture, clamp_window
from lanner.rtl.roi import RoiCapture, window_layout
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import receive, run_simulation, send, waveform_on_failure
from lanner.sim.frames import check_beats, check_records, frame_beats, pack, seed_gaps
from mismatch import fails_at

# The top builds its kernels without the malformed-frame checks (docs/malformed.md): one seed of
# each case runs that build too, bit-exact on the same well-formed frames.
CHECKS = [(1, False), (2, False), (3, False), (1, True)]


def simulate(frames, windows, pixels, *, bits=8, max_roi=16, seed=1, max_size=64,
             well_formed=False, vcd=None):
    """The frames through the kernel, each with its window; ``pixels`` ROI pixels expected.
    Returns the ROI beats and the clamped windows."""
    dut = RoiCapture(bits=bits, max_roi=max_roi, max_width=max_size, max_height=max_size,
                     well_formed=well_formed)
    layout = window_layout(max_size, max_size)
    gap_in, gap_out = seed_gaps(seed)
    beats, records = [], []

    async def source(ctx):
        rng = random.Random(seed)
        for frame, window in zip(frames, windows):
            ctx.set(dut.window.as_value(), pack(layout, dict(zip("xywh", window))))
            await send(ctx, dut.i, pixel_layout(bits), frame_beats(frame.astype(int)), rng, gap_in)

    async def roi_sink(ctx):
        beats.extend(await receive(ctx, dut.o, pixel_layout(bits), pixels,
                                   random.Random(seed + 1), gap_out, idle_limit=5000))

    async def record_sink(ctx):
        records.extend(await receive(ctx, dut.captured, layout, len(frames),
                                     random.Random(seed + 2), gap_out, idle_limit=5000))

    run_simulation(dut, record_sink, roi_sink, background=[source], vcd=vcd)
    return beats, records


def check(frames, windows, tmp_path, *, expected=None, max_roi=16, **kwargs):
    """The frames through the kernel against ``expected`` ((crop, window) per frame, by default
    golden's): the clamped windows, then the crops; a waveform on a mismatch."""
    if expected is None:
        expected = [capture(f, w, max_roi) for f, w in zip(frames, windows)]

    def compare(got):
        beats, records = got
        check_records([w._asdict() for _, w in expected], records)
        check_beats([crop for crop, _ in expected if crop.size], beats)

    pixels = sum(crop.size for crop, _ in expected)
    waveform_on_failure(lambda vcd: simulate(frames, windows, pixels, max_roi=max_roi, vcd=vcd,
                                             **kwargs),
                        tmp_path / "roi.vcd", check=compare)


WINDOWS = [(3, 2, 5, 4), (-3, -2, 6, 5), (10, 8, 30, 30), (0, 0, 40, 40), (50, 50, 4, 4),
           (-10, 3, 5, 5), (2, 1, 1, 1), (0, 0, 0, 3)]


@pytest.mark.parametrize("seed, well_formed", CHECKS)
def test_roi_amaranth_gray(seed, well_formed, tmp_path):
    rng = np.random.default_rng(seed)
    frames = [rng.integers(0, 256, tuple(int(v) for v in rng.integers(1, 30, 2)), dtype=np.uint8)
              for _ in WINDOWS]
    check(frames, WINDOWS, tmp_path, seed=seed, well_formed=well_formed)


@pytest.mark.parametrize("seed", [1, 2])
def test_roi_amaranth_binary(seed, tmp_path):
    rng = np.random.default_rng(seed)
    frames = [rng.random((17, 23)) < 0.5 for _ in WINDOWS]
    check(frames, WINDOWS, tmp_path, bits=1, seed=seed)


def test_roi_clamp_window_golden():
    assert clamp_window((-3, -2, 6, 5), (10, 10), 16) == (0, 0, 3, 3)
    assert clamp_window((3, 2, 40, 40), (30, 30), 16) == (3, 2, 16, 16)
    assert clamp_window((50, 0, 4, 4), (30, 30), 16) == (0, 0, 0, 0)
    with pytest.raises(ValueError, match="must not be negative"):
        clamp_window((0, 0, -1, 3), (5, 5))


def test_roi_amaranth_wrong_expectation_fails(tmp_path):
    frame = np.random.default_rng(4).integers(0, 256, (9, 9), dtype=np.uint8)
    crop, window = capture(frame, (2, 2, 4, 4), 16)
    crop = crop.astype(int)
    crop[1, 3] += 1
    with fails_at("frame 0, row 1, column 3: expected", tmp_path / "roi.vcd"):
        check([frame], [(2, 2, 4, 4)], tmp_path, expected=[(crop, window)])
