# amaranth: UnusedElaboratable=no
"""The blob and sky-limit kernels in Amaranth's simulator against golden
``select(blobs(gated))`` and ``sky_step_limit``."""

import numpy as np
import pytest
from amaranth.hdl import unsigned
from amaranth.lib import data

from lanner import golden
from lanner.golden.blobs import blobs, select, sky_step_limit
from lanner.golden.centroid import gated
from lanner.rtl.blobs import Blobs, SkyStepLimit
from lanner.rtl.centroid import gate_layout, moments_layout
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import check_record_kernel
from lanner.sim.frames import pack, seed_gaps
from blob_cases import TIE_BREAKS, tie_break_frame
from mismatch import fails_at

EMPTY = dict.fromkeys(golden.Moments._fields, 0)
# The top builds its kernels without the malformed-frame checks (docs/malformed.md): one seed of
# a case runs that build too, bit-exact on the same well-formed frames.
CHECKS = [(1, False), (2, False), (3, False), (2, True)]


def expected(frame, gate, max_side, min_count, score=None):
    best = select(blobs(gated(frame, gate), score), max_side, min_count)
    return best._asdict() if best else EMPTY


def run(frames, gates, params, seed, tmp_path, want=None, max_width=64, max_height=64,
        well_formed=False, scores=None, score_bits=0):
    """The frames through Blobs, each with its gate and (max_side, min_count) and, with
    ``score_bits``, its pixels' ``scores``, against ``want`` (by default golden's)."""
    if want is None:
        want = [expected(f, g, *p, s) for f, g, p, s in
                zip(frames, gates, params, scores or [None] * len(frames))]

    def setup(ctx, dut, n):
        ctx.set(dut.gate_en, gates[n] is not None)
        ctx.set(dut.gate.as_value(), pack(gate_layout(max_width, max_height),
                                          dict(zip("xywh", gates[n] or (0, 0, 0, 0)))))
        ctx.set(dut.max_side, params[n][0])
        ctx.set(dut.min_count, params[n][1])

    pixels = [f.astype(int) for f in frames]
    if scores is not None:
        pixels = [p | s.astype(int) << 1 for p, s in zip(pixels, scores)]
    check_record_kernel(
        lambda: Blobs(max_width=max_width, max_height=max_height, queue=4,
                      score_bits=score_bits, well_formed=well_formed),
        pixels, want, in_layout=pixel_layout(1 + score_bits),
        out_layout=moments_layout(max_width, max_height), seed=seed,
        gaps=seed_gaps(seed, full_rate=True), setup=setup, idle_limit=20_000,
        vcd=tmp_path / "blobs.vcd")


def shapes():
    """Named frames that stress merging: U, W, spiral, comb, diagonal chains."""
    u = np.zeros((6, 9), bool)
    u[0:5, 0] = u[0:5, 8] = u[4, :] = True
    w = np.zeros((5, 13), bool)
    for col in range(0, 13, 4):
        w[0:4, col] = True
    w[4, :] = True
    spiral = np.zeros((11, 11), bool)
    spiral[0, :] = spiral[:, 10] = spiral[10, :] = spiral[2:, 0] = True
    spiral[2, 0:9] = spiral[2:9, 8] = spiral[8, 2:9] = spiral[4:8, 2] = spiral[4, 2:7] = True
    comb = np.zeros((7, 15), bool)
    comb[:, ::2] = True
    comb[6, :] = True
    diagonal = np.eye(9, dtype=bool) | np.eye(9, dtype=bool)[::-1]
    checker = (np.indices((8, 8)).sum(axis=0) % 2).astype(bool)
    staircase = np.zeros((6, 12), bool)
    for row in range(6):
        staircase[row, 2 * row:2 * row + 2] = True
    return [u, w, spiral, comb, diagonal, checker, staircase, w[::-1], u[::-1],
            np.ones((5, 7), bool), np.zeros((3, 5), bool), np.ones((1, 1), bool)]


@pytest.mark.parametrize("well_formed", [False, True])
def test_blobs_named_shapes(well_formed, tmp_path):
    frames = shapes()
    run(frames, [None] * len(frames), [(96, 1)] * len(frames), 1, tmp_path,
        well_formed=well_formed)


@pytest.mark.parametrize("seed", [1, 2])
def test_blobs_tie_breaks(seed, tmp_path):
    """Blobs equal in the key fields before one and different in it, one field after another
    (``blob_cases.py``): the gateware's order picks golden's winner."""
    frames = [tie_break_frame(name)[0] for name in TIE_BREAKS]
    run(frames, [None] * len(frames), [(96, 1)] * len(frames), seed, tmp_path)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_blobs_random(seed, tmp_path):
    rng = np.random.default_rng(seed)
    sizes = [(1, 1), (1, 17), (17, 1), (9, 13), (23, 31), (64, 64), (5, 64)]
    frames = [rng.random(s) < rng.choice([0.05, 0.2, 0.45, 0.6]) for s in sizes]
    gates = [None, (2, 0, 9, 1), None, (-3, 2, 8, 50), None, (5, 7, 40, 30), (0, 0, 64, 3)]
    params = [(int(rng.integers(1, 12)), int(rng.integers(1, 6))) for _ in sizes]
    params[5] = (96, 1)
    run(frames, gates, params, seed, tmp_path)


@pytest.mark.parametrize("seed, well_formed", CHECKS)
def test_blobs_scored(seed, well_formed, tmp_path):
    """With scores (the top's build, 8 bits), the highest peak wins, then the largest: scores
    of few levels, so that peaks tie and the count decides, and of all 256; merges (U, W,
    spiral, comb) whose peak sits in a branch that joins late; the peak at a run's first pixel,
    its last and at a line's end; gates that cut a blob's peak off."""
    rng = np.random.default_rng(seed)
    frames = shapes() + [rng.random(s) < rng.choice([0.1, 0.3])
                         for s in [(9, 13), (23, 31), (40, 64), (5, 64), (1, 17)]]
    levels = [3, 256]
    scores = [rng.integers(0, levels[n % 2], f.shape).astype(np.uint8) for n, f in
              enumerate(frames)]
    gates = [None, (1, 0, 12, 4), None] * 6
    gates = gates[:len(frames)]
    params = [(96, 1)] * len(frames)
    params[-3] = (12, 2)
    want = [expected(f, g, *p, s) for f, g, p, s in zip(frames, gates, params, scores)]
    # The peaks decide somewhere: without them another blob would win.
    assert any(w != expected(f, g, *p) for w, f, g, p in zip(want, frames, gates, params))
    run(frames, gates, params, seed, tmp_path, want, well_formed=well_formed, scores=scores,
        score_bits=8)


def test_blobs_limits_at_their_bounds(tmp_path):
    """A blob of exactly blob_min pixels, or exactly blob_max wide or tall, is a candidate; one
    pixel beyond is not."""
    def bar(length, wide=True):
        frame = np.zeros((10, 12), bool)
        if wide:
            frame[4, 1:1 + length] = True
        else:
            frame[0:length, 6] = True
        return frame
    frames = [bar(4), bar(3), bar(8), bar(9), bar(8, False), bar(9, False)]
    params = [(96, 4), (96, 4), (8, 1), (8, 1), (8, 1), (8, 1)]
    want = [expected(f, None, *p) for f, p in zip(frames, params)]
    assert [w["count"] for w in want] == [4, 0, 8, 0, 8, 0]
    run(frames, [None] * len(frames), params, 2, tmp_path, want)


def test_blobs_gate_edges(tmp_path):
    """A full frame under gates inside it: the one blob is the gate's area, so an edge off by
    one changes it."""
    gates = [(2, 3, 5, 4), (0, 0, 1, 1), (11, 8, 1, 1), (-1, -1, 3, 3), (4, 1, 7, 8)]
    frames = [np.ones((9, 12), bool)] * len(gates)
    run(frames, gates, [(96, 1)] * len(gates), 3, tmp_path)


def test_blobs_amaranth_wrong_expectation_fails(tmp_path):
    frames = shapes()[:3]
    want = [expected(f, None, 96, 1) for f in frames]
    want[1]["sum_y"] += 1
    with fails_at("frame 1, record field sum_y: expected", tmp_path / "blobs.vcd"):
        run(frames, [None] * len(frames), [(96, 1)] * len(frames), 1, tmp_path, want)


@pytest.mark.parametrize("seed, well_formed", CHECKS)
def test_sky_step_limit(seed, well_formed, tmp_path):
    rng = np.random.default_rng(seed)
    sizes = [(1, 1), (7, 20), (20, 7), (13, 33), (1, 40), (30, 64), (12, 1)]
    frames = []
    for shape in sizes:
        frame = (120 + rng.integers(-4, 5, shape)).astype(np.uint8)
        frame[int(rng.integers(0, shape[0])):] -= np.uint8(rng.integers(0, 100))
        frames.append(frame)
    steps = [int(v) for v in rng.integers(0, 60, len(frames))]
    # A line whose sum differs by exactly step · width does not step, one level more does.
    edge = np.full((12, 5), 100, np.uint8)
    edge[9:] = 110
    edge[10, 0] = 111
    frames += [edge, edge, np.full((9, 3), 255, np.uint8)]
    steps += [10, 9, 0]

    def setup(ctx, dut, n):
        ctx.set(dut.step, steps[n])

    check_record_kernel(
        lambda: SkyStepLimit(max_width=64, max_height=64, distance=8, well_formed=well_formed),
        list(frames),
        [{"limit": sky_step_limit(f, 8, t)} for f, t in zip(frames, steps)],
        in_layout=pixel_layout(8), out_layout=data.StructLayout({"limit": unsigned(7)}),
        seed=seed, gaps=seed_gaps(seed, full_rate=True), setup=setup,
        vcd=tmp_path / "sky_step_limit.vcd")
