"""The testbench shared by every one-input, one-output pixel kernel.

A kernel's cocotb module supplies its golden function and its runtime-input setup; this module
drives frames under random backpressure, checks every output bit and the markers, and runs the
malformed-frame and deliberately-wrong checks the same way for every kernel.
"""

import cocotb
import numpy as np
from cocotb.triggers import ClockCycles, FallingEdge

from lanner.rtl.stream import pixel_layout
from lanner.sim.cocotb_stream import StreamSink, StreamSource, config, reset, start_clock
from lanner.sim.frames import FrameMismatch, check_beats, check_records, frame_beats, seed_gaps


class PortsTB:
    """Sources and sinks on any set of stream ports, each with its own gaps, and a counter of
    ``error`` pulses (if the kernel has that port): the testbench of kernels with several
    inputs or outputs.

    Parameters
    ----------
    sources, sinks : dict
        Port name to payload layout.
    """

    def __init__(self, dut, *, sources, sinks):
        self.dut = dut
        self.cfg = config()
        start_clock(dut)
        self.sources = {name: StreamSource(dut, name, layout) for name, layout in sources.items()}
        self.sinks = {name: StreamSink(dut, name, layout) for name, layout in sinks.items()}
        self.errors = 0
        if hasattr(dut, "error"):
            cocotb.start_soon(self._count_errors())

    async def _count_errors(self):
        while True:
            await FallingEdge(self.dut.clk)
            self.errors += int(self.dut.error.value)

    def seed(self, seed):
        """Reseed the gap generators; each seed also has its own input and output gap rates."""
        gap_in, gap_out = seed_gaps(seed)
        for n, driver in enumerate(self.sources.values()):
            driver.gap = gap_in
            driver.seed(seed * 10 + n)
        for n, driver in enumerate(self.sinks.values()):
            driver.gap = gap_out
            driver.seed(seed * 10 + 5 + n)

    async def reset(self):
        await reset(self.dut)

    async def each_seed(self):
        """For every configured seed: reseed the gaps, reset the kernel, yield a NumPy generator
        of that seed for the test data."""
        for seed in self.cfg["seeds"]:
            self.seed(seed)
            await self.reset()
            yield np.random.default_rng(seed)

    async def settle(self, cycles=10):
        """Wait, then check that no sink holds a surplus beat and every source is drained."""
        await ClockCycles(self.dut.clk, cycles)
        for name, sink in self.sinks.items():
            assert sink.empty(), f"surplus output on {name}"
        for name, source in self.sources.items():
            assert source.idle(), f"input {name} not consumed"


class KernelTB(PortsTB):
    """A :class:`PortsTB` with a source on ``i`` and a sink (with its monitor) on ``o``.

    Parameters
    ----------
    golden : callable
        ``golden(frame, **runtime)``: the expected frame (ints), or with ``out_layout`` the
        expected record (a dict).
    setup : callable
        ``setup(dut, **runtime)`` drives the kernel's runtime inputs.
    in_bits : int
        Bits per pixel of the input stream.
    out_bits : int
        Bits per pixel of the output stream, for kernels that output frames.
    out_layout : Layout
        Layout of the output records, for kernels that output one record per frame.
    window : int
        The kernel's largest window, for the idle timeouts.
    """

    def __init__(self, dut, *, golden, setup, in_bits, window, out_bits=None, out_layout=None):
        self.golden = golden
        self.setup = setup
        self.window = window
        self.records = out_layout is not None
        super().__init__(dut, sources={"i": pixel_layout(in_bits)},
                         sinks={"o": out_layout if self.records else pixel_layout(out_bits)})
        self.source, self.sink = self.sources["i"], self.sinks["o"]

    async def reset(self, **runtime):
        self.setup(self.dut, **runtime)
        await reset(self.dut)

    def idle_limit(self):
        r = self.window // 2
        return 8 * (r + 1) * (self.cfg["max_width"] + r) + 1000

    async def run(self, frames, expected=None, **runtime):
        """Send frames with one runtime setting, receive and compare with golden (or ``expected``)."""
        self.setup(self.dut, **runtime)
        if expected is None:
            expected = [self.golden(f, **runtime) for f in frames]
        count = len(frames) if self.records else sum(f.size for f in frames)
        self.source.send([b for f in frames for b in frame_beats(f)])
        # A record kernel is silent for a whole frame before its record.
        idle = max(self.idle_limit(), 8 * max(f.size for f in frames) if self.records else 0)
        beats = await self.sink.recv(count, idle_limit=idle)
        self.check(expected, beats)
        await ClockCycles(self.dut.clk, 2 * self.window)
        assert self.sink.empty(), "surplus output beats"
        assert self.source.idle()

    def check(self, expected, beats):
        if self.records:
            check_records(expected, beats)
        else:
            check_beats(expected, beats)

    async def malformed_per_seed(self, make_frame, **runtime):
        """:meth:`malformed` for every configured seed, each from a reset."""
        async for rng in self.each_seed():
            await self.malformed(make_frame, rng, **runtime)

    async def malformed(self, make_frame, rng, **runtime):
        """Each malformed input pulses ``error``; the good frame after it comes out exact."""
        self.setup(self.dut, **runtime)
        for name, bad in malformed_sequences(make_frame, rng, self.cfg["max_width"]):
            good = make_frame(rng, 9, 13)
            errors = self.errors
            self.source.send(bad + frame_beats(good))
            await self.source.wait_idle(self.idle_limit() * 4)
            # The broken frame never completes, so the first `eof` (or record) is the good frame's.
            beats = []
            while not (beats and (self.records or beats[-1]["eof"])):
                more = await self.sink.recv(1, idle_limit=self.idle_limit())
                if not more:
                    break
                beats += more
            await ClockCycles(self.dut.clk, 2 * self.window)
            assert self.sink.empty(), f"{name}: surplus output beats"
            assert self.errors > errors, f"{name}: no error pulse"
            if self.records:
                try:
                    check_records([self.golden(good, **runtime)], beats)
                except FrameMismatch as mismatch:
                    raise FrameMismatch(f"good frame after {name}: {mismatch}") from None
                continue
            # The broken frame never completes; the good one is exact from its `sof` on.
            starts = [n for n, b in enumerate(beats) if b["sof"]]
            assert starts, f"{name}: the good frame after it never started"
            assert not any(b["eof"] for b in beats[:starts[-1]]), f"{name}: broken frame completed"
            try:
                check_beats([self.golden(good, **runtime)], beats[starts[-1]:])
            except FrameMismatch as mismatch:
                raise FrameMismatch(f"good frame after {name}: {mismatch}") from None


def read_real_frame(cfg):
    """The gray real frame ``cfg["real_frame"]`` and the first row kept: all of it, or the rows
    ``cfg["real_rows"]`` (start, stop) when the configuration gives them."""
    import cv2
    image = cv2.imread(cfg["real_frame"], cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise FileNotFoundError(f"cannot read {cfg['real_frame']}")
    top, bottom = cfg.get("real_rows", (0, len(image)))
    return image[top:bottom], top


def binary_frame(rng, rows, cols, density=0.5):
    """A random binary frame (ints), for the binary kernels' testbenches."""
    return (rng.random((rows, cols)) < density).astype(np.uint8)


def malformed_sequences(make_frame, rng, max_width, rows=9, cols=13):
    """(name, beats) of each kind of malformed input of ``docs/malformed.md``."""
    beats = frame_beats(make_frame(rng, rows, cols))
    early_eol = [dict(b) for b in beats]
    early_eol[cols + 2]["eol"] = 1
    late_eol = [dict(b) for b in beats]
    late_eol[2 * cols - 1]["eol"] = 0
    eof_without_eol = [dict(b) for b in beats]
    eof_without_eol[cols + 1]["eof"] = 1
    return [
        ("early eol", early_eol),
        ("late eol", late_eol),
        ("truncated frame (next sof mid-frame)", beats[: len(beats) // 2]),
        ("missing sof", beats[1:]),
        ("stray beats between frames", [dict(b, sof=0, eol=0, eof=0) for b in beats[:5]]),
        ("eof without eol", eof_without_eol),
        ("frame wider than the maximum", frame_beats(make_frame(rng, 2, max_width + 3))),
    ]


async def deliberately_wrong(tb, frame, flip, **runtime):
    """From a reset, compare against golden with the pixel at ``flip`` (row, column) inverted, or
    for a record the field ``flip`` off by one: must FAIL."""
    tb.seed(tb.cfg["seeds"][0])
    await tb.reset(**runtime)
    expected = tb.golden(frame, **runtime)
    if tb.records:
        expected[flip] += 1
    else:
        expected[tuple(flip)] ^= 1
    await tb.run([frame], expected=[expected], **runtime)

