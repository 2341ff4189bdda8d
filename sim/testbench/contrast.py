"""cocotb testbench of the local-contrast kernel against the golden model.

Configuration (from :func:`lanner.sim.cocotb_stream.config`): ``s``, ``d``, ``max_width``,
``seeds``, ``shapes`` (frame sizes as [rows, columns]), ``real_frame`` (a PNG path), ``flip``,
``cases`` (frames given by the test: a list of ``{"frames": [rows of pixels, ...], "c_l",
"polarity"}``), ``marked`` (the top's build, ``marked`` and ``scored``: each gray frame goes in
with a mark of its own in bit 0, and the expected pixels keep it, ORed with the kernel's, beside
the gray value and the score).
"""

import cocotb
import numpy as np

from lanner.golden.contrast import contrast, score, window_side
from lanner.golden.threshold import Polarity

from lanner.sim.cocotb_stream import config

from .kernel import KernelTB, deliberately_wrong, read_real_frame
from .threshold import make_frames


def make_tb(dut):
    cfg = config()
    s, d, marked = cfg["s"], cfg["d"], cfg.get("marked", False)

    def golden(pixels, c_l=7, polarity=Polarity.BOTH):
        if not marked:
            return contrast(pixels, s, d, c_l, polarity).astype(int)
        frame = (np.asarray(pixels) >> 1).astype(np.uint8)
        hits = contrast(frame, s, d, c_l, polarity) if polarity else 0
        scores = score(frame, s, d, polarity).astype(int) if polarity else 0
        return pixels | hits | scores << 9

    def setup(dut, c_l=7, polarity=Polarity.BOTH):
        dut.c_l.value = c_l
        dut.polarity.value = int(polarity)

    tb = KernelTB(dut, golden=golden, setup=setup, in_bits=9 if marked else 8,
                  out_bits=17 if marked else 1, window=window_side(s, d))
    tb.encode = _marks if marked else (lambda frame: frame)
    return tb


def _marks(frame):
    """A gray frame as the marked kernel takes it: bit 0 a mark of its own (every seventh pixel
    of a hash of value and place), the gray value above."""
    frame = np.asarray(frame).astype(int)
    return frame << 1 | ((frame * 31 + np.arange(frame.size).reshape(frame.shape)) % 7 == 0)


def gray_frame(rng, rows, cols):
    return rng.integers(0, 256, (rows, cols), dtype=np.uint8)


@cocotb.test()
async def random_frames(dut):
    """Odd sizes, smooth, all-0 and all-255 frames, per seed: the default c_l and polarity, and
    one more of each (every polarity over the seeds)."""
    tb = make_tb(dut)
    turn = 0
    async for rng in tb.each_seed():
        frames = [tb.encode(f) for f in make_frames(rng, [tuple(s) for s in tb.cfg["shapes"]])]
        turn += 1
        for c_l, polarity in [(7, Polarity.BOTH), (int(rng.integers(-4, 12)), Polarity(turn % 3 + 1))]:
            await tb.run(frames, c_l=c_l, polarity=polarity)
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def given_frames(dut):
    """The test's own frames (e.g. near ties) with their parameters, per seed."""
    tb = make_tb(dut)
    async for _ in tb.each_seed():
        for case in tb.cfg["cases"]:
            frames = [tb.encode(np.array(f, np.uint8)) for f in case["frames"]]
            await tb.run(frames, c_l=case["c_l"], polarity=Polarity(case["polarity"]))
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def real_frame(dut):
    """A real 640×512 sky frame (or its rows ``real_rows``), both polarities, under
    backpressure."""
    tb = make_tb(dut)
    image, _ = read_real_frame(tb.cfg)
    tb.seed(tb.cfg["seeds"][0])
    await tb.reset()
    await tb.run([tb.encode(image)], c_l=7, polarity=Polarity.BOTH)


@cocotb.test()
async def malformed(dut):
    """Each malformed input pulses `error`, then the next good frame comes out exact."""
    tb = make_tb(dut)
    await tb.malformed_per_seed(lambda rng, rows, cols: tb.encode(gray_frame(rng, rows, cols)),
                                c_l=2)


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden frame with one pixel flipped: this test must FAIL."""
    tb = make_tb(dut)
    await deliberately_wrong(tb, tb.encode(gray_frame(np.random.default_rng(7), 7, 11)),
                             tb.cfg["flip"], c_l=3)
