"""cocotb testbench of the 3×3 morphology kernels against the golden model.

Configuration: ``operation``, ``max_width``, ``seeds``, ``shapes``, ``real_frame``, ``flip``.
"""

import cocotb
import numpy as np

from lanner import golden
from lanner.sim.cocotb_stream import config

from .kernel import KernelTB, binary_frame, deliberately_wrong, read_real_frame


def make_tb(dut):
    operator = getattr(golden, config()["operation"])

    def reference(frame):
        return operator(frame.astype(bool)).astype(int)

    return KernelTB(dut, golden=reference, setup=lambda dut: None, in_bits=1, out_bits=1, window=3)


@cocotb.test()
async def random_frames(dut):
    """Odd sizes, sparse, dense, empty and full frames, per seed."""
    tb = make_tb(dut)
    async for rng in tb.each_seed():
        frames = [binary_frame(rng, r, c, d) for r, c in tb.cfg["shapes"] for d in (0.1, 0.5, 0.9)]
        rows, cols = tb.cfg["shapes"][-1]
        frames += [np.zeros((rows, cols), np.uint8), np.ones((rows, cols), np.uint8)]
        await tb.run(frames)
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def real_frame(dut):
    """The thresholded real frame (clouds, ground clutter and the aircraft; whole lines)."""
    tb = make_tb(dut)
    image, _ = read_real_frame(tb.cfg)
    binary = golden.adaptive_threshold(image, 7, 10, golden.Polarity.BOTH).astype(np.uint8)
    tb.seed(tb.cfg["seeds"][0])
    await tb.reset()
    await tb.run([binary])


@cocotb.test()
async def malformed(dut):
    """Each malformed input pulses `error`, then the next good frame comes out exact."""
    await make_tb(dut).malformed_per_seed(binary_frame)


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden frame with one pixel flipped: this test must FAIL."""
    tb = make_tb(dut)
    await deliberately_wrong(tb, binary_frame(np.random.default_rng(7), 7, 11), tb.cfg["flip"])
