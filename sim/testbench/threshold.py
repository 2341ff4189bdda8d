"""cocotb testbench of the adaptive-threshold kernel against the golden model.

Configuration (from :func:`lanner.sim.cocotb_stream.config`): ``k``, ``max_width``, ``seeds``,
``shapes`` (frame sizes as [rows, columns]), ``real_frame`` (a PNG path, optional).
"""

import cocotb
import numpy as np
from cocotb.triggers import ClockCycles, FallingEdge

from lanner.golden import Polarity, adaptive_threshold
from lanner.rtl.stream import pixel_layout
from lanner.sim.cocotb_stream import StreamSink, StreamSource, config, reset, start_clock
from lanner.sim.frames import FrameMismatch, check_beats, frame_beats

# (input gap, output gap) per seed: balanced, starved input, throttled output.
GAPS = [(0.3, 0.3), (0.6, 0.1), (0.1, 0.6)]


class TB:
    def __init__(self, dut):
        self.dut = dut
        self.cfg = config()
        self.k = self.cfg["k"]
        start_clock(dut)
        self.source = StreamSource(dut, "i", pixel_layout(8))
        self.sink = StreamSink(dut, "o", pixel_layout(1))
        self.errors = 0
        cocotb.start_soon(self._count_errors())

    def seed(self, seed):
        """Reseed the gap generators; each seed also has its own input and output gap rates."""
        self.source.gap, self.sink.gap = GAPS[seed % len(GAPS)]
        self.source.seed(seed)
        self.sink.seed(seed + 1000)

    async def _count_errors(self):
        while True:
            await FallingEdge(self.dut.clk)
            self.errors += int(self.dut.error.value)

    async def reset(self):
        self.dut.c.value = 0
        self.dut.polarity.value = int(Polarity.DARK)
        await reset(self.dut)

    def idle_limit(self):
        r = self.k // 2
        return 8 * (r + 1) * (self.cfg["max_width"] + r) + 1000

    async def run(self, frames, c, polarity, expected=None):
        """Send frames with one (c, polarity), receive and compare with golden (or ``expected``)."""
        self.dut.c.value = c
        self.dut.polarity.value = int(polarity)
        if expected is None:
            expected = [adaptive_threshold(f, self.k, c, polarity).astype(int) for f in frames]
        count = sum(f.size for f in frames)
        self.source.send([b for f in frames for b in frame_beats(f)])
        beats = await self.sink.recv(count, idle_limit=self.idle_limit())
        check_beats(expected, beats)
        await ClockCycles(self.dut.clk, 2 * self.k)
        assert self.sink.empty(), "surplus output beats"
        assert self.source.idle()


def make_frames(rng, shapes):
    frames = []
    for rows, cols in shapes:
        frames.append(rng.integers(0, 256, (rows, cols), dtype=np.uint8))
        # Smooth frames give few ties and long runs; flat ones test the exact comparison.
        smooth = np.cumsum(rng.integers(-3, 4, (rows, cols)), axis=1) + rng.integers(60, 200)
        frames.append(np.clip(smooth, 0, 255).astype(np.uint8))
    rows, cols = shapes[-1]
    frames += [np.zeros((rows, cols), np.uint8), np.full((rows, cols), 255, np.uint8)]
    return frames


@cocotb.test()
async def random_frames(dut):
    """Odd sizes, all-0 and all-255 frames, several c and polarities, per seed."""
    cfg = config()
    tb = TB(dut)
    for seed in cfg["seeds"]:
        tb.seed(seed)
        await tb.reset()
        rng = np.random.default_rng(seed)
        frames = make_frames(rng, [tuple(s) for s in cfg["shapes"]])
        for c, polarity in [(5, Polarity.DARK), (0, Polarity.BRIGHT), (-7, Polarity.BOTH),
                            (int(rng.integers(-40, 41)), Polarity.BOTH)]:
            await tb.run(frames, c, polarity)
        assert tb.errors == 0, f"{tb.errors} error strobes on well-formed frames"


@cocotb.test()
async def real_frame(dut):
    """A real 640×512 sky frame with an aircraft, both polarities, under backpressure."""
    import cv2
    cfg = config()
    image = cv2.imread(cfg["real_frame"], cv2.IMREAD_GRAYSCALE)
    assert image is not None, f"cannot read {cfg['real_frame']}"
    tb = TB(dut)
    tb.seed(cfg["seeds"][0])
    await tb.reset()
    await tb.run([image], 10, Polarity.BOTH)


def malformed_sequences(rng, rows, cols, max_width):
    """(name, beats) of malformed input; each is followed by a good frame in the test."""
    good = rng.integers(0, 256, (rows, cols), dtype=np.uint8)
    beats = frame_beats(good)
    early_eol = [dict(b) for b in beats]
    early_eol[cols + 2]["eol"] = 1
    late_eol = [dict(b) for b in beats]
    late_eol[2 * cols - 1]["eol"] = 0
    eof_without_eol = [dict(b) for b in beats]
    eof_without_eol[cols + 1]["eof"] = 1
    wide = frame_beats(rng.integers(0, 256, (2, max_width + 3), dtype=np.uint8))
    return [
        ("early eol", early_eol),
        ("late eol", late_eol),
        ("truncated frame (next sof mid-frame)", beats[: len(beats) // 2]),
        ("missing sof", beats[1:]),
        ("stray beats between frames", [dict(b, sof=0, eol=0, eof=0) for b in beats[:5]]),
        ("eof without eol", eof_without_eol),
        ("frame wider than the maximum", wide),
    ]


@cocotb.test()
async def malformed(dut):
    """Each malformed input raises `error`, then the next good frame comes out exact."""
    cfg = config()
    k = cfg["k"]
    tb = TB(dut)
    for seed in cfg["seeds"]:
        tb.seed(seed)
        await tb.reset()
        rng = np.random.default_rng(seed)
        rows, cols = 9, 13
        for name, bad in malformed_sequences(rng, rows, cols, cfg["max_width"]):
            good = rng.integers(0, 256, (rows, cols), dtype=np.uint8)
            errors = tb.errors
            tb.source.send(bad + frame_beats(good))
            await tb.source.wait_idle(tb.idle_limit() * 4)
            await ClockCycles(dut.clk, tb.idle_limit())
            beats = list(tb.sink.monitor.beats)
            tb.sink.monitor.beats.clear()
            assert tb.errors > errors, f"{name}: no error strobe"
            # The broken frame never completes; the good one is exact from its `sof` on.
            starts = [n for n, b in enumerate(beats) if b["sof"]]
            assert starts, f"{name}: the good frame after it never started"
            assert not any(b["eof"] for b in beats[:starts[-1]]), f"{name}: broken frame completed"
            try:
                check_beats([adaptive_threshold(good, k, 0)], beats[starts[-1]:])
            except FrameMismatch as mismatch:
                raise FrameMismatch(f"good frame after {name}: {mismatch}") from None


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden frame with one pixel flipped: this test must FAIL."""
    cfg = config()
    tb = TB(dut)
    tb.seed(cfg["seeds"][0])
    await tb.reset()
    frame = np.random.default_rng(7).integers(0, 256, (7, 11), dtype=np.uint8)
    expected = adaptive_threshold(frame, cfg["k"], 3).astype(int)
    row, col = cfg["flip"]
    expected[row, col] ^= 1
    await tb.run([frame], 3, Polarity.DARK, expected=[expected])


@cocotb.test()
async def stream_frame(dut):
    """Stream ``input`` (a .npy gray frame) through the kernel; save the binary image to ``output``.

    No comparison here: the caller (``lanner demo``) compares with the golden model itself.
    """
    cfg = config()
    image = np.load(cfg["input"])
    tb = TB(dut)
    tb.seed(cfg["seeds"][0])
    tb.source.gap = tb.sink.gap = cfg.get("gap", 0.0)
    await tb.reset()
    dut.c.value = cfg["c"]
    dut.polarity.value = cfg["polarity"]
    tb.source.send(frame_beats(image))
    beats = await tb.sink.recv(image.size, idle_limit=tb.idle_limit())
    assert len(beats) == image.size, f"{len(beats)} of {image.size} pixels came out"
    assert beats[0]["sof"] and beats[-1]["eof"], "output frame markers missing"
    np.save(cfg["output"], np.array([b["data"][0] for b in beats], np.uint8).reshape(image.shape))
