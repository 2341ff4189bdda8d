"""cocotb testbench of the contrast-weighted centroid's sums against the golden model.

Two input streams (``roi``: mark and gray; ``silhouette``) and one record output, each under its
own random backpressure. Configuration: ``max_roi``, ``seeds``, ``flip``.
"""

import cocotb
import numpy as np

from lanner.golden.weighted import weighted_moments
from lanner.rtl.stream import pixel_layout
from lanner.rtl.weighted import weighted_layout
from lanner.sim.cocotb_stream import config
from lanner.sim.frames import check_records, frame_beats

from .kernel import PortsTB, malformed_sequences


def roi_frame(gray, marker):
    """The ROI input's pixels: the mark in bit 0, the gray level above it."""
    return (gray.astype(int) << 1) | marker.astype(int)


def expected(gray, marker, silhouette):
    return weighted_moments(gray, marker, silhouette)._asdict()


def random_cases(rng, count, largest):
    """(gray, marker, silhouette) triples of odd sizes: a sky level with noise, a bright or dark
    target, marks on most of it, the silhouette around it, pieces of the other polarity."""
    cases = []
    for _ in range(count):
        rows, cols = (int(v) for v in rng.integers(1, largest + 1, 2))
        sky = int(rng.integers(0, 256))
        gray = np.clip(sky + rng.normal(0, rng.choice([0, 3, 40]), (rows, cols)), 0, 255)
        target = rng.random((rows, cols)) < rng.uniform(0, 0.5)
        gray[target] = rng.integers(0, 256)
        gray = gray.astype(np.uint8)
        marker = (target & (rng.random((rows, cols)) < 0.7)) | (rng.random((rows, cols)) < 0.05)
        silhouette = target | (rng.random((rows, cols)) < rng.choice([0.0, 0.1, 1.0]))
        cases.append((gray, marker, silhouette))
    return cases


def edge_cases():
    """Named: every pixel marked (background 0), a silhouette at the background (weight 0), a
    tie (bright wins), an empty and a full silhouette, one pixel, the largest sums."""
    flat = np.full((5, 7), 100, np.uint8)
    tie = flat.copy()
    tie[2, 1], tie[2, 5] = 130, 70
    sil = np.zeros((5, 7), bool)
    sil[2, 1] = sil[2, 5] = True
    none = np.zeros((5, 7), bool)
    return {
        "all marked": (flat, ~none, ~none),
        "at the background": (flat, none, sil),
        "tie": (tie, none, sil),
        "empty silhouette": (tie, none, none),
        "one pixel": (np.array([[255]], np.uint8), np.array([[False]]), np.array([[True]])),
    }


def largest_case(side):
    """A full white ROI on a black unmarked first pixel: the largest Σw·x and Σw·y."""
    gray = np.full((side, side), 255, np.uint8)
    gray[0, 0] = 0
    marker = np.ones((side, side), bool)
    marker[0, 0] = False
    return gray, marker, np.ones((side, side), bool)


class TB(PortsTB):
    def __init__(self, dut):
        super().__init__(dut, sources={"roi": pixel_layout(9), "silhouette": pixel_layout(1)},
                         sinks={"o": weighted_layout(config()["max_roi"])})
        self.roi, self.sil, self.out = (self.sources["roi"], self.sources["silhouette"],
                                        self.sinks["o"])

    async def run(self, cases, want=None):
        """(gray, marker, silhouette) triples in; compare each record."""
        if want is None:
            want = [expected(*case) for case in cases]
        self.roi.send([b for g, k, _ in cases for b in frame_beats(roi_frame(g, k))])
        self.sil.send([b for _, _, s in cases for b in frame_beats(s.astype(int))])
        pixels = max(g.size for g, _, _ in cases)
        records = await self.out.recv(len(cases), idle_limit=20 * pixels + 2000)
        check_records(want, records)
        await self.settle()


@cocotb.test()
async def random_frames(dut):
    """Odd sizes, noisy and flat skies, bright and dark targets, the named edge cases."""
    tb = TB(dut)
    async for rng in tb.each_seed():
        await tb.run(random_cases(rng, 8, 19) + list(edge_cases().values()))
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def largest_sums(dut):
    """A full ROI of the build's largest side, white on one black unmarked pixel."""
    tb = TB(dut)
    tb.seed(tb.cfg["seeds"][0])
    await tb.reset()
    await tb.run([largest_case(tb.cfg["max_roi"])])


@cocotb.test()
async def malformed(dut):
    """Each malformed ROI or silhouette frame pulses `error` and gives no record, as does a
    silhouette of another size than its ROI; the next good pair's record is exact."""
    tb = TB(dut)
    async for rng in tb.each_seed():
        good = random_cases(rng, 1, 9)[0]
        gray, marker, silhouette = good
        for port, frame in ((tb.roi, roi_frame(gray, marker)), (tb.sil, silhouette.astype(int))):
            for name, beats in malformed_sequences(lambda r, h, w: frame[:1, :1].repeat(h, 0)
                                                   .repeat(w, 1), rng, tb.cfg["max_roi"]):
                before = tb.errors
                port.send(beats)
                await tb.run([good])
                assert tb.errors > before, f"{name}: no error pulse"
        before = tb.errors
        tb.roi.send(frame_beats(roi_frame(gray, marker)))
        tb.sil.send(frame_beats(np.ones((gray.shape[0] + 1, gray.shape[1]), int)))
        await tb.run([good])
        assert tb.errors > before, "a silhouette of another size: no error pulse"


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden record with one field off by one: this test must FAIL."""
    tb = TB(dut)
    tb.seed(tb.cfg["seeds"][0])
    await tb.reset()
    case = random_cases(np.random.default_rng(7), 1, 9)[0]
    want = expected(*case)
    want[tb.cfg["flip"]] += 1
    await tb.run([case], want=[want])
