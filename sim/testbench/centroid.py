"""cocotb testbench of the centroid/bbox accumulator against the golden model.

Configuration: ``max_width``, ``max_height``, ``seeds``, ``shapes``, ``real_frame``, ``flip``.
"""

import cocotb
import numpy as np

from lanner import golden
from lanner.rtl.centroid import gate_layout, moments_layout
from lanner.sim.cocotb_stream import config
from lanner.sim.frames import pack

from .kernel import KernelTB, binary_frame, deliberately_wrong, read_real_frame


def make_tb(dut):
    cfg = config()
    width, height = cfg["max_width"], cfg["max_height"]

    def reference(frame, gate=None):
        return golden.centroid(frame.astype(bool), gate)._asdict()

    def setup(dut, gate=None):
        dut.gate_en.value = int(gate is not None)
        dut.gate.value = pack(gate_layout(width, height), dict(zip("xywh", gate or (0, 0, 0, 0))))

    return KernelTB(dut, golden=reference, setup=setup, in_bits=1, window=1,
                    out_layout=moments_layout(width, height))


@cocotb.test()
async def random_frames(dut):
    """Odd sizes, empty to full frames, with and without gates (inside, across and outside)."""
    tb = make_tb(dut)
    async for rng in tb.each_seed():
        frames = [binary_frame(rng, r, c, d) for r, c in tb.cfg["shapes"]
                  for d in (0.0, 0.01, 0.3, 1.0)]
        await tb.run(frames)
        for gate in [(2, 1, 5, 4), (-4, -3, 9, 7), (30, 30, 5, 5), (0, 0, 0, 0), (1, 2, 1, 1)]:
            await tb.run(frames[-8:], gate=gate)
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def real_frame(dut):
    """The thresholded real frame (whole lines), ungated and gated around the aircraft."""
    tb = make_tb(dut)
    image, top = read_real_frame(tb.cfg)
    binary = golden.adaptive_threshold(image, 7, 20, golden.Polarity.BOTH).astype(np.uint8)
    tb.seed(3)   # input mostly flowing: a record kernel is paced by its input
    await tb.reset()
    await tb.run([binary], gate=None)
    await tb.run([binary], gate=(400, 330 - top, 70, 45))


@cocotb.test()
async def malformed(dut):
    """Each malformed input pulses `error` and gives no record; the next good frame's is exact."""
    await make_tb(dut).malformed_per_seed(binary_frame)


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden record with one field off by one: this test must FAIL."""
    tb = make_tb(dut)
    await deliberately_wrong(tb, binary_frame(np.random.default_rng(7), 7, 11), tb.cfg["flip"])
