"""cocotb testbench of the blob stage and the sky limit against their golden twins.

Configuration: ``kernel`` (``blobs``, ``scored``: the blob stage with 8-bit scores above each
mark, as the top on builds with the local contrast, or ``sky``: the sky limit on gray frames with
a step, distance 8), ``max_width``, ``max_height``,
``seeds``, ``shapes``, ``flip``, ``frames`` (binary frames given by the test, as lists of rows).
"""

import cocotb
import numpy as np
from amaranth.hdl import unsigned
from amaranth.lib import data
from amaranth.utils import bits_for

from lanner import golden
from lanner.golden.blobs import blobs, select, sky_step_limit
from lanner.golden.centroid import gated
from lanner.golden.system import SKY_DISTANCE
from lanner.rtl.centroid import gate_layout, moments_layout
from lanner.sim.cocotb_stream import config
from lanner.sim.frames import pack

from .kernel import KernelTB, binary_frame, deliberately_wrong

EMPTY = dict.fromkeys(golden.Moments._fields, 0)


def make_tb(dut):
    cfg = config()
    width, height = cfg["max_width"], cfg["max_height"]
    if cfg["kernel"] == "sky":
        def reference(frame, step=5):
            return {"limit": sky_step_limit(frame.astype(np.uint8), SKY_DISTANCE, step)}

        def setup(dut, step=5):
            dut.step.value = step

        tb = KernelTB(dut, golden=reference, setup=setup, in_bits=8, window=1,
                      out_layout=data.StructLayout({"limit": unsigned(bits_for(height))}))
        tb.frame = _stepped_frame
        return tb

    scored = cfg["kernel"] == "scored"

    def reference(frame, gate=None, max_side=96, min_count=3):
        marks = (frame & 1).astype(bool)
        score = (frame >> 1).astype(np.uint8) if scored else None
        best = select(blobs(gated(marks, gate), score), max_side, min_count)
        return best._asdict() if best else EMPTY

    def setup(dut, gate=None, max_side=96, min_count=3):
        dut.gate_en.value = int(gate is not None)
        dut.gate.value = pack(gate_layout(width, height), dict(zip("xywh", gate or (0, 0, 0, 0))))
        dut.max_side.value = max_side
        dut.min_count.value = min_count

    tb = KernelTB(dut, golden=reference, setup=setup, in_bits=9 if scored else 1, window=1,
                  out_layout=moments_layout(width, height))
    tb.frame = _scored_frame if scored else binary_frame
    return tb


def _stepped_frame(rng, rows, cols, density=0.5):
    """A gray sky with noise whose rows from a random one on are darker, the more so the
    larger ``density``."""
    frame = 120 + rng.integers(-4, 5, (rows, cols))
    frame[int(rng.integers(0, rows)):] -= int(density * 150)
    return frame.astype(np.uint8)


def _scored_frame(rng, rows, cols, density=0.5):
    """A binary frame with a score above each mark: few levels (peaks tie) or all 256."""
    levels = int(rng.choice([3, 256]))
    return binary_frame(rng, rows, cols, density) | rng.integers(0, levels, (rows, cols)) << 1


@cocotb.test()
async def random_frames(dut):
    """Odd sizes and densities from sparse to merged; blob limits, gates or sky steps."""
    tb = make_tb(dut)
    async for rng in tb.each_seed():
        frames = [tb.frame(rng, r, c, d) for r, c in tb.cfg["shapes"]
                  for d in (0.0, 0.05, 0.3, 0.6)]
        if tb.cfg["kernel"] == "sky":
            for step in (0, 1, 5, 20):
                await tb.run(frames, step=step)
        else:
            await tb.run(frames)
            await tb.run(frames[-8:], gate=(2, 1, 9, 7), max_side=5, min_count=1)
            await tb.run(frames[-8:], gate=(-3, -2, 40, 40), max_side=255, min_count=6)
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def given_frames(dut):
    """The test's own frames (e.g. the tie-break cases), every blob a candidate, per seed."""
    tb = make_tb(dut)
    frames = [np.array(f, np.uint8) for f in tb.cfg["frames"]]
    async for _ in tb.each_seed():
        await tb.run(frames, max_side=96, min_count=1)
    assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def malformed(dut):
    """Each malformed input pulses `error` and gives no record; the next good frame's is exact."""
    tb = make_tb(dut)
    await tb.malformed_per_seed(tb.frame)


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden record with one field off by one: this test must FAIL."""
    tb = make_tb(dut)
    await deliberately_wrong(tb, tb.frame(np.random.default_rng(7), 9, 13, 0.4), tb.cfg["flip"])
