"""cocotb testbench of the adaptive-threshold kernel against the golden model.

Configuration (from :func:`lanner.sim.cocotb_stream.config`): ``k``, ``max_width``, ``seeds``,
``shapes`` (frame sizes as [rows, columns]), ``real_frame`` (a PNG path), ``flip``, ``cases``
(frames given by the test: a list of ``{"frames": [rows of pixels, ...], "c", "polarity",
"window"}``).
"""

import cocotb
import numpy as np

from lanner.golden import Polarity, adaptive_threshold
from lanner.sim.cocotb_stream import config
from lanner.sim.frames import frame_beats

from .kernel import KernelTB, deliberately_wrong, read_real_frame


def make_tb(dut):
    k = config()["k"]

    def golden(frame, c=0, polarity=Polarity.DARK, window=k):
        return adaptive_threshold(frame, window, c, polarity).astype(int)

    def setup(dut, c=0, polarity=Polarity.DARK, window=k):
        dut.c.value = c
        dut.polarity.value = int(polarity)
        dut.window.value = window

    return KernelTB(dut, golden=golden, setup=setup, in_bits=8, out_bits=1, window=k)


def gray_frame(rng, rows, cols):
    return rng.integers(0, 256, (rows, cols), dtype=np.uint8)


def make_frames(rng, shapes):
    frames = []
    for rows, cols in shapes:
        frames.append(gray_frame(rng, rows, cols))
        # Smooth frames give long runs; flat ones test the exact comparison at its ties.
        smooth = np.cumsum(rng.integers(-3, 4, (rows, cols)), axis=1) + rng.integers(60, 200)
        frames.append(np.clip(smooth, 0, 255).astype(np.uint8))
    rows, cols = shapes[-1]
    frames += [np.zeros((rows, cols), np.uint8), np.full((rows, cols), 255, np.uint8)]
    return frames


@cocotb.test()
async def random_frames(dut):
    """Odd sizes, all-0 and all-255 frames, several c, polarities and runtime windows, per seed."""
    tb = make_tb(dut)
    async for rng in tb.each_seed():
        frames = make_frames(rng, [tuple(s) for s in tb.cfg["shapes"]])
        for c, polarity in [(5, Polarity.DARK), (0, Polarity.BRIGHT), (-7, Polarity.BOTH),
                            (int(rng.integers(-40, 41)), Polarity.BOTH)]:
            await tb.run(frames, c=c, polarity=polarity)
        # Smaller runtime windows on the same build.
        for window in (w for w in (3, 5, 15) if w < tb.cfg["k"]):
            await tb.run(frames, c=4, polarity=Polarity.BOTH, window=window)
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def given_frames(dut):
    """The test's own frames (e.g. near ties) with their parameters, per seed."""
    tb = make_tb(dut)
    async for _ in tb.each_seed():
        for case in tb.cfg["cases"]:
            frames = [np.array(f, np.uint8) for f in case["frames"]]
            await tb.run(frames, c=case["c"], polarity=Polarity(case["polarity"]),
                         window=case["window"])
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def real_frame(dut):
    """A real 640×512 sky frame with an aircraft, both polarities, under backpressure."""
    tb = make_tb(dut)
    image, _ = read_real_frame(tb.cfg)
    tb.seed(tb.cfg["seeds"][0])
    await tb.reset()
    await tb.run([image], c=10, polarity=Polarity.BOTH)


@cocotb.test()
async def malformed(dut):
    """Each malformed input pulses `error`, then the next good frame comes out exact."""
    await make_tb(dut).malformed_per_seed(gray_frame, c=0)


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden frame with one pixel flipped: this test must FAIL."""
    tb = make_tb(dut)
    await deliberately_wrong(tb, gray_frame(np.random.default_rng(7), 7, 11), tb.cfg["flip"], c=3)


@cocotb.test()
async def stream_frame(dut):
    """Stream ``input`` (a .npy gray frame) through the kernel; save the binary image to ``output``.

    No comparison here: the caller (``lanner demo``) compares with the golden model itself.
    """
    tb = make_tb(dut)
    image = np.load(tb.cfg["input"])
    tb.seed(tb.cfg["seeds"][0])
    tb.source.gap = tb.sink.gap = tb.cfg.get("gap", 0.0)
    await tb.reset(c=tb.cfg["c"], polarity=tb.cfg["polarity"])
    tb.source.send(frame_beats(image))
    beats = await tb.sink.recv(image.size, idle_limit=tb.idle_limit())
    assert len(beats) == image.size, f"{len(beats)} of {image.size} pixels came out"
    assert beats[0]["sof"] and beats[-1]["eof"], "output frame markers missing"
    np.save(tb.cfg["output"], np.array([b["data"][0] for b in beats], np.uint8).reshape(image.shape))
