"""cocotb testbench of the ROI capture against the golden model.

Input ``i`` with its runtime ``window``; outputs ``captured`` (the stored window) and ``o`` (the
replayed ROI), each under random backpressure. Configuration: ``bits``, ``max_roi``,
``max_width``, ``max_height``, ``seeds``, ``real_frame``, ``flip``.
"""

import cocotb
import numpy as np

from lanner.golden.roi import capture
from lanner.rtl.roi import window_layout
from lanner.rtl.stream import pixel_layout
from lanner.sim.cocotb_stream import config, reset
from lanner.sim.frames import check_beats, check_records, frame_beats, pack

from .kernel import PortsTB, malformed_sequences, read_real_frame

WINDOWS = [(3, 2, 5, 4), (-3, -2, 6, 5), (10, 8, 300, 300), (0, 0, 400, 400), (500, 500, 4, 4),
           (-10, 3, 5, 5), (2, 1, 1, 1), (0, 0, 0, 3)]


class TB(PortsTB):
    def __init__(self, dut):
        cfg = config()
        self.bits = cfg["bits"]
        self.layout = window_layout(cfg["max_width"], cfg["max_height"])
        super().__init__(dut, sources={"i": pixel_layout(self.bits)},
                         sinks={"o": pixel_layout(self.bits), "captured": self.layout})
        self.source = self.sources["i"]
        self.out, self.captured = self.sinks["o"], self.sinks["captured"]

    def frame(self, rng, rows, cols):
        if self.bits == 1:
            return (rng.random((rows, cols)) < 0.5).astype(int)
        return rng.integers(0, 1 << self.bits, (rows, cols))

    async def run(self, frames, windows, corrupt=None):
        """Frames with their windows in one after another; compare windows and ROI pixels."""
        expected = [capture(f, w, self.cfg["max_roi"]) for f, w in zip(frames, windows)]
        crops = [crop.astype(int) for crop, _ in expected if crop.size]
        if corrupt is not None:
            crops[0][tuple(corrupt)] ^= 1
        for frame, window in zip(frames, windows):
            self.dut.window.value = pack(self.layout, dict(zip("xywh", window)))
            self.source.send(frame_beats(frame))
            await self.source.wait_idle(8 * frame.size + 1000)
        idle = 8 * max(f.size for f in frames) + 1000
        records = await self.captured.recv(len(frames), idle_limit=idle)
        check_records([w._asdict() for _, w in expected], records)
        beats = await self.out.recv(sum(c.size for c in crops), idle_limit=idle)
        check_beats(crops, beats)
        await self.settle()


@cocotb.test()
async def random_frames(dut):
    """Windows inside, across every edge, larger than the maximum ROI, outside, empty."""
    tb = TB(dut)
    async for rng in tb.each_seed():
        for window in WINDOWS:
            shape = tuple(int(v) for v in rng.integers(1, 40, 2))
            await tb.run([tb.frame(rng, *shape)], [window])
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def real_frame(dut):
    """The ROI around the aircraft of the real frame (whole lines; the ROI larger than the
    maximum ROI)."""
    tb = TB(dut)
    tb.seed(3)
    await reset(dut)
    image, top = read_real_frame(tb.cfg)
    image = image.astype(int)
    if tb.bits == 1:
        image = (image < 120).astype(int)
    await tb.run([image], [(372, 308 - top, 160, 90)])


@cocotb.test()
async def malformed(dut):
    """A malformed frame pulses `error`, stores nothing and reports nothing; the next is exact."""
    tb = TB(dut)
    async for rng in tb.each_seed():
        for name, bad in malformed_sequences(tb.frame, rng, tb.cfg["max_width"]):
            errors = tb.errors
            tb.source.send(bad)
            await tb.source.wait_idle(100_000)
            # A truncated frame shows only when the next one starts.
            await tb.run([tb.frame(rng, 9, 13)], [(2, 3, 6, 4)])
            assert tb.errors > errors, f"{name}: no error pulse"


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden ROI with one pixel changed: this test must FAIL."""
    tb = TB(dut)
    tb.seed(tb.cfg["seeds"][0])
    await reset(dut)
    rng = np.random.default_rng(7)
    await tb.run([tb.frame(rng, 9, 11)], [(1, 1, 6, 5)], corrupt=tb.cfg["flip"])
