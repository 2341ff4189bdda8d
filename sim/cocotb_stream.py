"""cocotb drivers for ``lib.stream`` ports, with random valid and ready gaps.

One source, one sink and one monitor serve every testbench. A port named ``i`` in Amaranth is
the Verilog signals ``i__valid``, ``i__ready`` and ``i__payload``; payloads are packed and
unpacked with the port's layout (:mod:`lanner.sim.frames`).

Each driver samples the DUT on the falling clock edge, when everything has settled, and acts on
the next rising edge, where the transfer (``valid & ready``) takes place.
"""

import json
import os
import random
from collections import deque

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ClockCycles, FallingEdge, RisingEdge

from .frames import pack, unpack

__all__ = ["config", "start_clock", "reset", "StreamSource", "StreamSink", "StreamMonitor"]


def config():
    """The JSON configuration the runner handed to this testbench."""
    with open(os.environ["LANNER_TB_CONFIG"]) as file:
        return json.load(file)


def start_clock(dut, period_ns=10):
    cocotb.start_soon(Clock(dut.clk, period_ns, unit="ns").start())


async def reset(dut, cycles=2):
    dut.rst.value = 1
    await ClockCycles(dut.clk, cycles)
    dut.rst.value = 0


class _Port:
    def __init__(self, dut, name, layout):
        self.valid = getattr(dut, f"{name}__valid")
        self.ready = getattr(dut, f"{name}__ready")
        self.payload = getattr(dut, f"{name}__payload")
        self.layout = layout
        self.clock = dut.clk


class _Gaps:
    def seed(self, seed):
        self._rng = random.Random(seed)


class StreamSource(_Port, _Gaps):
    """Drives beats into a DUT input; before each beat it idles a cycle with probability ``gap``."""

    def __init__(self, dut, name, layout, *, seed=0, gap=0.0):
        super().__init__(dut, name, layout)
        self.seed(seed)
        self.gap = gap
        self._queue = deque()
        self.valid.value = 0
        cocotb.start_soon(self._run())

    def send(self, beats):
        self._queue.extend(beats)

    def idle(self):
        return not self._queue and not self._busy

    async def wait_idle(self, timeout_cycles):
        for _ in range(timeout_cycles):
            if self.idle():
                return
            await RisingEdge(self.clock)
        raise AssertionError(f"input stalled: {len(self._queue)} beats not accepted "
                             f"after {timeout_cycles} cycles")

    async def _run(self):
        self._busy = False
        ready = False
        while True:
            await RisingEdge(self.clock)
            if self._busy and ready:
                self._busy = False
            if not self._busy and self._queue and self._rng.random() >= self.gap:
                self.payload.value = pack(self.layout, self._queue.popleft())
                self._busy = True
            self.valid.value = int(self._busy)
            await FallingEdge(self.clock)
            ready = bool(self.ready.value)


class StreamMonitor(_Port):
    """Records every transfer on a port without driving it."""

    def __init__(self, dut, name, layout):
        super().__init__(dut, name, layout)
        self.beats = deque()
        cocotb.start_soon(self._run())

    async def _run(self):
        while True:
            await FallingEdge(self.clock)
            if self.valid.value and self.ready.value:
                self.beats.append(unpack(self.layout, self.payload.value))


class StreamSink(_Port, _Gaps):
    """Accepts beats from a DUT output, refusing each cycle with probability ``gap``."""

    def __init__(self, dut, name, layout, *, seed=0, gap=0.0):
        super().__init__(dut, name, layout)
        self.seed(seed)
        self.gap = gap
        self.ready.value = 0
        self.monitor = StreamMonitor(dut, name, layout)
        cocotb.start_soon(self._run())

    def empty(self):
        return not self.monitor.beats

    async def recv(self, count, idle_limit=10_000):
        """Up to ``count`` beats; fewer if none arrives for ``idle_limit`` cycles."""
        beats, idle = [], 0
        while len(beats) < count and idle < idle_limit:
            if self.monitor.beats:
                beats.append(self.monitor.beats.popleft())
                idle = 0
                continue
            await RisingEdge(self.clock)
            idle += 1
        return beats

    async def _run(self):
        while True:
            await RisingEdge(self.clock)
            self.ready.value = int(self._rng.random() >= self.gap)
