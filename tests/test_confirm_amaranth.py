# amaranth: UnusedElaboratable=no
"""The gateware N-of-M confirmation in Amaranth's simulator against its golden twin
(``golden/confirm.py``): every (n, m) the configuration allows, random measured and tracking
sequences, idle cycles between frames (nothing may change without ``step``) and a restart
(reset) before each sequence."""

import random

import pytest
from amaranth.hdl import ResetInserter, Signal

from lanner.golden.confirm import MAX_M, Confirmation as GoldenConfirmation
from lanner.rtl.confirm import Confirmation
from lanner.sim.amaranth_stream import run_simulation

PAIRS = [(n, m) for m in range(1, MAX_M + 1) for n in range(1, m + 1)]


def sequences(rng, count, frames):
    """``count`` random (measured, tracking) sequences: sparse to dense measurements, tracks
    that are lost now and then or never."""
    out = []
    for _ in range(count):
        density, lost = rng.random(), rng.choice([0.0, 0.1, 0.3])
        out.append([(rng.random() < density, rng.random() >= lost) for _ in range(frames)])
    return out


def simulate(cases, seed, vcd=None):
    """``cases``: (n, m, sequence) run in turn, each after a restart. Returns the detections
    per case."""
    restart = Signal()
    dut = Confirmation()
    top = ResetInserter(restart)(dut)
    rng = random.Random(seed)
    got = []

    async def bench(ctx):
        for n, m, frames in cases:
            ctx.set(restart, 1)
            await ctx.tick()
            ctx.set(restart, 0)
            ctx.set(dut.n, n)
            ctx.set(dut.m, m)
            detected = []
            for measured, tracking in frames:
                for _ in range(rng.choice([0, 0, 1, 3])):
                    # Another frame's inputs come and go: without a step nothing changes.
                    ctx.set(dut.measured, rng.getrandbits(1))
                    ctx.set(dut.tracking, rng.getrandbits(1))
                    await ctx.tick()
                ctx.set(dut.measured, measured)
                ctx.set(dut.tracking, tracking)
                detected.append(bool(ctx.get(dut.detected)))
                ctx.set(dut.step, 1)
                await ctx.tick()
                ctx.set(dut.step, 0)
            got.append(detected)

    run_simulation(top, bench, vcd=vcd)
    return got


@pytest.mark.parametrize("seed", [1, 2])
def test_confirmation_follows_golden(seed, tmp_path):
    rng = random.Random(seed)
    cases = [(n, m, frames) for n, m in PAIRS for frames in sequences(rng, 3, 24)]
    got = simulate(cases, seed)
    for case, ((n, m, frames), have) in enumerate(zip(cases, got)):
        golden = GoldenConfirmation(n, m)
        want = [golden.step(measured, tracking) for measured, tracking in frames]
        if have != want:
            frame = next(t for t, (a, b) in enumerate(zip(want, have)) if a != b)
            vcd = tmp_path / "confirm.vcd"
            simulate(cases, seed, vcd)
            pytest.fail(f"seed {seed}, case {case} (n={n}, m={m}), frame {frame}: expected "
                        f"detected={want[frame]}, got {have[frame]} (measured, tracking: "
                        f"{frames[:frame + 1]}; waveform: {vcd})")


def test_confirmation_sees_the_whole_history():
    # The smallest cases that tell the rules apart: n of m counted over exactly m frames, this
    # one included; a confirmed track stays so until it is lost; history runs on across losses.
    cases = [
        (3, 4, [(True, True), (False, True), (True, True), (True, True)]),
        (3, 3, [(True, True), (False, True), (True, True), (True, True)]),
        (8, 8, [(True, True)] * 9),
        (2, 2, [(True, True), (True, True), (False, True), (False, True), (True, True)]),
        (2, 4, [(True, False), (True, False), (True, True), (True, True)]),
    ]
    want = []
    for n, m, frames in cases:
        golden = GoldenConfirmation(n, m)
        want.append([golden.step(*frame) for frame in frames])
    assert want == [[False, False, False, True], [False, False, False, False],
                    [False] * 7 + [True, True], [False, True, False, False, True],
                    [False, False, True, True]]
    assert simulate(cases, seed=0) == want
