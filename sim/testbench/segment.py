"""cocotb testbench of the ROI segmentation against the golden model.

Inputs ``gray`` and ``marker`` (ROI frames), outputs ``silhouette``, ``status`` and ``moments``,
each under its own random backpressure. Configuration: ``k``, ``max_roi``, ``seeds``,
``real_frame``, ``label`` (the aircraft's box), ``flip``.
"""

import cocotb
import cv2
import numpy as np

from lanner import golden
from lanner.golden.segment import segment
from lanner.rtl.centroid import moments_layout
from lanner.rtl.recall import status_layout
from lanner.rtl.stream import pixel_layout
from lanner.sim.cocotb_stream import config, reset
from lanner.sim.frames import check_beats, check_records, frame_beats

from .kernel import PortsTB


def make_tb(dut):
    roi = config()["max_roi"]
    return PortsTB(dut, sources={"gray": pixel_layout(8), "marker": pixel_layout(1)},
                   sinks={"silhouette": pixel_layout(1), "status": status_layout,
                          "moments": moments_layout(roi, roi)})


async def run(tb, cases, c, max_passes=32, corrupt=None):
    tb.dut.c.value = c
    tb.dut.max_passes.value = max_passes
    k = tb.cfg["k"]
    results = [segment(g, mk, k, c, max_passes) for g, mk in cases]
    silhouettes = [r.silhouette.astype(int) for r in results]
    if corrupt is not None:
        silhouettes[0][tuple(corrupt)] ^= 1
    tb.sources["gray"].send([b for g, _ in cases for b in frame_beats(g)])
    tb.sources["marker"].send([b for _, mk in cases for b in frame_beats(mk.astype(int))])
    idle = 20 * max(g.size for g, _ in cases) * (max_passes + 4) + 1000
    status = await tb.sinks["status"].recv(len(cases), idle_limit=idle)
    check_records([{"passes": r.passes, "not_converged": int(not r.converged)} for r in results], status)
    beats = await tb.sinks["silhouette"].recv(sum(g.size for g, _ in cases), idle_limit=idle)
    check_beats(silhouettes, beats)
    moments = await tb.sinks["moments"].recv(len(cases), idle_limit=idle)
    check_records([r.moments._asdict() for r in results], moments)
    await tb.settle()


def real_rois(cfg):
    gray = golden.gray(cv2.imread(cfg["real_frame"], cv2.IMREAD_COLOR))
    marker = golden.adaptive_threshold(gray, 7, 20, golden.Polarity.BOTH)
    x, y = int(cfg["label"][0]) + 10, int(cfg["label"][1]) + 4
    roi = cfg["max_roi"]
    return [(gray[y:y + h, x:x + w], marker[y:y + h, x:x + w])
            for w, h in ((min(46, roi), min(30, roi)), (roi, roi))]


def random_rois(rng, count, largest):
    cases = []
    for _ in range(count):
        rows, cols = (int(v) for v in rng.integers(1, largest, 2))
        gray = np.clip(rng.normal(140, 20, (rows, cols)), 0, 255).astype(np.uint8)
        cases.append((gray, rng.random((rows, cols)) < 0.1))
    return cases


@cocotb.test()
async def rois(dut):
    """Real aircraft ROIs, random ROIs of odd sizes (1×1 included), per seed."""
    tb = make_tb(dut)
    async for rng in tb.each_seed():
        cases = real_rois(tb.cfg) + random_rois(rng, 4, 30)
        cases.append((np.full((1, 1), 90, np.uint8), np.ones((1, 1), bool)))
        await run(tb, cases, c=int(rng.integers(4, 12)))
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed ROIs"


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden silhouette with one pixel flipped: this test must FAIL."""
    tb = make_tb(dut)
    tb.seed(tb.cfg["seeds"][0])
    await reset(dut)
    await run(tb, real_rois(tb.cfg)[:1], c=8, corrupt=tb.cfg["flip"])
