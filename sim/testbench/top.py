"""cocotb testbench of the gateware top: host bytes in, record bytes out, under backpressure.

Configuration: ``seeds``, ``input`` (a file of host bytes), ``expected`` (the golden device's
record bytes for them), and for ``throughput`` ``output`` (a JSON file for the figures).
"""

import json
import time
from pathlib import Path

import cocotb
from cocotb.triggers import ClockCycles

from lanner.sim.fast import first_difference

from .kernel import PortsTB


def make_tb(dut):
    return PortsTB(dut, sources={"i": 8}, sinks={"o": 8})


@cocotb.test()
async def byte_streams(dut):
    """The golden device's record bytes, for every seed's input and output gaps."""
    tb = make_tb(dut)
    data = Path(tb.cfg["input"]).read_bytes()
    expected = Path(tb.cfg["expected"]).read_bytes()
    async for _ in tb.each_seed():
        tb.sources["i"].send(list(data))
        got = bytes(await tb.sinks["o"].recv(len(expected), idle_limit=20_000))
        difference = first_difference(expected, got)
        assert difference is None, difference
        await tb.sources["i"].wait_idle(20_000)
        await tb.settle(200)


@cocotb.test()
async def throughput(dut):
    """Host bytes at full rate, no gaps: cycles and wall time per byte."""
    tb = make_tb(dut)
    data = Path(tb.cfg["input"]).read_bytes()
    tb.seed(0)
    for driver in (*tb.sources.values(), *tb.sinks.values()):
        driver.gap = 0.0
    await tb.reset()
    started = time.monotonic()
    tb.sources["i"].send(list(data))
    cycles = 0
    while not tb.sources["i"].idle():
        await ClockCycles(dut.clk, 100)
        cycles += 100
    Path(tb.cfg["output"]).write_text(json.dumps({
        "bytes": len(data), "cycles": cycles, "seconds": time.monotonic() - started}))
