# amaranth: UnusedElaboratable=no
"""The recall propagation wave in Amaranth's simulator, against golden: image, passes, convergence."""

import random

import numpy as np
import pytest

from lanner import golden
from lanner.rtl.recall import Recall, status_layout
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import receive, run_simulation, send
from lanner.sim.frames import (FrameMismatch, check_beats, check_records, frame_beats,
                               seed_gaps)
from lanner.sim.testbench.recall import random_cases
from recall_cases import ADVERSARIAL, serpentine

# The top builds its kernels without the malformed-frame checks (docs/malformed.md): one seed of
# each case runs that build too, bit-exact on the same well-formed frames.
CHECKS = [(1, False), (2, False), (3, False), (1, True)]
BIT = pixel_layout(1)


def simulate(cases, *, seed=1, max_passes=golden.recall.__defaults__[0], size=(32, 32),
             well_formed=False):
    """Run (marker, mask) pairs through the kernel; return output beats and status records."""
    dut = Recall(max_width=size[1], max_height=size[0], well_formed=well_formed)
    gap_in, gap_out = seed_gaps(seed)
    beats, statuses = [], []
    total = sum(mask.size for _, mask in cases)

    def feeder(port, index, offset):
        async def feed(ctx):
            rng = random.Random(seed + offset)
            ctx.set(dut.max_passes, max_passes)
            for case in cases:
                await send(ctx, port, BIT, frame_beats(case[index].astype(int)), rng, gap_in)
        return feed

    async def sink(ctx):
        beats.extend(await receive(ctx, dut.o, BIT, total, random.Random(seed + 7), gap_out,
                                   idle_limit=200_000))

    async def status(ctx):
        statuses.extend(await receive(ctx, dut.status, status_layout, len(cases),
                                      random.Random(seed + 9), gap_out, idle_limit=200_000))

    run_simulation(dut, status, sink, background=[feeder(dut.marker, 0, 1), feeder(dut.mask, 1, 2)])
    return beats, statuses


def check(cases, seed=1, max_passes=golden.recall.__defaults__[0], size=(32, 32),
          well_formed=False):
    beats, statuses = simulate(cases, seed=seed, max_passes=max_passes, size=size,
                               well_formed=well_formed)
    results = [golden.recall(marker, mask, max_passes) for marker, mask in cases]
    check_records([{"passes": r.passes, "not_converged": int(not r.converged)} for r in results], statuses)
    check_beats([r.image.astype(int) for r in results], beats)


@pytest.mark.parametrize("seed, well_formed", CHECKS)
def test_recall_amaranth_random(seed, well_formed):
    check(random_cases(np.random.default_rng(seed), 6, 20), seed=seed, well_formed=well_formed)


def test_recall_amaranth_cap_and_not_converged():
    mask = serpentine(11, 9)
    marker = np.zeros_like(mask)
    marker[10, 0] = True
    for cap in (1, 2, 3, 5):
        check([(marker, mask)], max_passes=cap)


def test_recall_amaranth_adversarial():
    """Serpentines and spirals that need many passes, diagonal chains, full mask, single pixel,
    a marker outside the mask and an empty marker, in one stream of frames."""
    cases = []
    for name in sorted(ADVERSARIAL):
        mask, (y, x) = ADVERSARIAL[name]()
        marker = np.zeros_like(mask)
        marker[y, x] = True
        cases.append((marker, mask))
    mask = np.zeros((5, 6), bool)
    mask[1:4, 1:4] = True
    outside = np.zeros_like(mask)
    outside[0, 5] = True
    cases += [(outside, mask), (np.zeros_like(mask), mask), (np.ones_like(mask), mask)]
    check(cases, max_passes=100)


def test_recall_amaranth_wrong_expectation_fails():
    rng = np.random.default_rng(5)
    marker, mask = random_cases(rng, 1, 20)[0]
    beats, _ = simulate([(marker, mask)])
    expected = golden.recall(marker, mask).image.astype(int)
    expected[0, 0] ^= 1
    with pytest.raises(FrameMismatch, match=r"frame 0, row 0, column 0: expected \d, got \d"):
        check_beats([expected], beats)
