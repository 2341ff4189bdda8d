"""cocotb testbench of the recall propagation wave against the golden model.

Two input streams (``mask``, ``marker``) and two outputs (``o``, ``status``), each under its own
random backpressure. Configuration: ``max_width``, ``max_height``, ``seeds``, ``flip``.
"""

import cocotb
import numpy as np
from cocotb.triggers import ClockCycles

from lanner import golden
from lanner.rtl.recall import status_layout
from lanner.rtl.stream import pixel_layout
from lanner.sim.cocotb_stream import reset
from lanner.sim.frames import check_beats, check_records, frame_beats

from .kernel import PortsTB, malformed_sequences


class TB(PortsTB):
    def __init__(self, dut):
        bit = pixel_layout(1)
        super().__init__(dut, sources={"mask": bit, "marker": bit},
                         sinks={"o": bit, "status": status_layout})
        self.mask, self.marker = self.sources["mask"], self.sources["marker"]
        self.out, self.status = self.sinks["o"], self.sinks["status"]

    async def reset(self, max_passes=golden.recall.__defaults__[0]):
        self.dut.max_passes.value = max_passes
        await reset(self.dut)

    def patience(self, cases, max_passes):
        pixels = max(mask.size for _, mask in cases)
        return 8 * pixels * (max_passes + 2) + 1000

    async def run(self, cases, max_passes=golden.recall.__defaults__[0], expected=None):
        """(marker, mask) pairs in; compare every output bit, the pass counts and convergence."""
        self.dut.max_passes.value = max_passes
        results = [golden.recall(marker, mask, max_passes) for marker, mask in cases]
        if expected is None:
            expected = [r.image.astype(int) for r in results]
        self.marker.send([b for marker, _ in cases for b in frame_beats(marker.astype(int))])
        self.mask.send([b for _, mask in cases for b in frame_beats(mask.astype(int))])
        idle = self.patience(cases, max_passes)
        statuses = await self.status.recv(len(cases), idle_limit=idle * len(cases))
        check_records([{"passes": r.passes, "not_converged": int(not r.converged)} for r in results],
                      statuses)
        beats = await self.out.recv(sum(mask.size for _, mask in cases), idle_limit=idle)
        check_beats(expected, beats)
        await self.settle()


def random_cases(rng, count, largest):
    cases = []
    for _ in range(count):
        shape = tuple(int(v) for v in rng.integers(1, largest, 2))
        mask = rng.random(shape) < rng.uniform(0.3, 0.9)
        marker = rng.random(shape) < rng.uniform(0.0, 0.1)
        cases.append((marker, mask))
    return cases


@cocotb.test()
async def random_frames(dut):
    """Random masks and markers of odd sizes, up to the build's maximum, per seed."""
    tb = TB(dut)
    async for rng in tb.each_seed():
        cases = random_cases(rng, 8, 24)
        full = (tb.cfg["max_height"], tb.cfg["max_width"])
        cases.append((rng.random(full) < 0.01, rng.random(full) < 0.6))
        await tb.run(cases, max_passes=64)
        assert tb.errors == 0, f"{tb.errors} error pulses on well-formed frames"


@cocotb.test()
async def adversarial(dut):
    """Cases from ``adversarial_cases`` (serpentines, spirals, chains...) and every cap up to
    past convergence on a serpentine, so that `not_converged` is checked both ways."""
    tb = TB(dut)
    tb.seed(tb.cfg["seeds"][0])
    await tb.reset()
    cases = [(np.array(marker, bool), np.array(mask, bool)) for marker, mask in tb.cfg["cases"]]
    await tb.run(cases, max_passes=200)
    serpentine = cases[tb.cfg["serpentine"]]
    needed = golden.recall(*serpentine, 1000).passes
    for cap in (1, 2, needed - 1, needed, needed + 1):
        await tb.run([serpentine], max_passes=cap)


@cocotb.test()
async def malformed(dut):
    """A malformed mask, or a marker of another size, pulses `error` and is dropped; the next
    good pair comes out exact."""
    tb = TB(dut)
    async for rng in tb.each_seed():

        def bits(rng, rows, cols):
            return (rng.random((rows, cols)) < 0.6).astype(int)

        for name, bad in malformed_sequences(bits, rng, tb.cfg["max_width"]):
            errors = tb.errors
            tb.mask.send(bad)
            await tb.mask.wait_idle(100_000)
            # A truncated frame shows only when the next one starts.
            await tb.run(random_cases(rng, 1, 12))
            assert tb.errors > errors, f"{name}: no error pulse"
        errors = tb.errors
        tb.mask.send(frame_beats(bits(rng, 5, 6)))
        tb.marker.send(frame_beats(bits(rng, 6, 5)))
        await tb.mask.wait_idle(10_000)
        await tb.marker.wait_idle(10_000)
        await ClockCycles(dut.clk, 20)
        assert tb.errors > errors, "sizes differ: no error pulse"
        assert tb.out.empty() and tb.status.empty(), "sizes differ: output produced"
        await tb.run(random_cases(rng, 2, 12))


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a golden reconstruction with one pixel flipped: this test must FAIL."""
    tb = TB(dut)
    tb.seed(tb.cfg["seeds"][0])
    await tb.reset()
    marker, mask = random_cases(np.random.default_rng(7), 1, 12)[0]
    expected = golden.recall(marker, mask).image.astype(int)
    expected[tuple(tb.cfg["flip"])] ^= 1
    await tb.run([(marker, mask)], expected=[expected])
