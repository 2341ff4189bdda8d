# amaranth: UnusedElaboratable=no
"""The recall propagation wave in Amaranth's simulator, against golden: image, passes, convergence."""

import random

import numpy as np
import pytest

from lanner import golden
from lanner.rtl.recall import Recall, status_layout
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import receive, run_simulation, send, waveform_on_failure
from lanner.sim.frames import check_beats, check_records, frame_beats, seed_gaps
from lanner.sim.testbench.recall import random_cases
from mismatch import fails_at
from recall_cases import ADVERSARIAL, serpentine

# The top builds its kernels without the malformed-frame checks (docs/malformed.md): one seed of
# each case runs that build too, bit-exact on the same well-formed frames.
CHECKS = [(1, False), (2, False), (3, False), (1, True)]
BIT = pixel_layout(1)


def simulate(cases, *, seed=1, max_passes=golden.recall.__defaults__[0], size=(32, 32),
             well_formed=False, vcd=None):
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

    run_simulation(dut, status, sink, background=[feeder(dut.marker, 0, 1), feeder(dut.mask, 1, 2)],
                   vcd=vcd)
    return beats, statuses


def check(cases, tmp_path, *, results=None, max_passes=golden.recall.__defaults__[0], **kwargs):
    """The cases through the kernel against ``results`` (by default golden's): each frame's
    status, then its image; a waveform on a mismatch."""
    if results is None:
        results = [golden.recall(marker, mask, max_passes) for marker, mask in cases]

    def compare(got):
        beats, statuses = got
        check_records([{"passes": r.passes, "not_converged": int(not r.converged)}
                       for r in results], statuses)
        check_beats([r.image.astype(int) for r in results], beats)

    waveform_on_failure(lambda vcd: simulate(cases, max_passes=max_passes, vcd=vcd, **kwargs),
                        tmp_path / "recall.vcd", check=compare)


@pytest.mark.parametrize("seed, well_formed", CHECKS)
def test_recall_amaranth_random(seed, well_formed, tmp_path):
    check(random_cases(np.random.default_rng(seed), 6, 20), tmp_path, seed=seed,
          well_formed=well_formed)


def test_recall_amaranth_cap_and_not_converged(tmp_path):
    mask = serpentine(11, 9)
    marker = np.zeros_like(mask)
    marker[10, 0] = True
    for cap in (1, 2, 3, 5):
        check([(marker, mask)], tmp_path, max_passes=cap)


def test_recall_amaranth_adversarial(tmp_path):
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
    check(cases, tmp_path, max_passes=100)


def test_recall_amaranth_wrong_expectation_fails(tmp_path):
    marker, mask = random_cases(np.random.default_rng(5), 1, 20)[0]
    result = golden.recall(marker, mask)
    image = result.image.copy()
    image[0, 0] ^= True
    with fails_at(r"frame 0, row 0, column 0: expected \d, got \d", tmp_path / "recall.vcd"):
        check([(marker, mask)], tmp_path, results=[result._replace(image=image)])
