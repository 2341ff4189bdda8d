"""cocotb testbench of the Kalman block against the integer model.

Configuration: ``seeds``, ``steps`` (random steps per seed), ``scenarios`` (name → raw steps,
None for a miss), ``flip`` (a field to put off by one, for the must-fail test).
"""

import cocotb
import numpy as np

from lanner.golden.kalman import Kalman, Params
from lanner.rtl.kalman import measurement_layout, prediction_layout
from lanner.sim.cocotb_stream import reset
from lanner.sim.frames import check_records

from .kernel import PortsTB

PARAMS = ("q", "q_wing", "r", "r_wing", "v_var", "miss_limit")


def make_tb(dut):
    return PortsTB(dut, sources={"meas": measurement_layout}, sinks={"pred": prediction_layout})


async def run(tb, steps, params, flip=None):
    for name in PARAMS:
        getattr(tb.dut, name).value = getattr(params, name)
    model = Kalman(params)
    expected = [model.step(None if s is None else tuple(s))._asdict() for s in steps]
    if flip is not None:
        expected[len(expected) // 2][flip] += 1
    tb.sources["meas"].send([{"x": s[0], "y": s[1], "wing": s[2], "valid": 1} if s is not None
                             else {"x": 0, "y": 0, "wing": 0, "valid": 0} for s in steps])
    predictions = await tb.sinks["pred"].recv(len(steps), idle_limit=2000)
    check_records(expected, predictions)
    await tb.settle()


def random_steps(rng, count):
    params = Params(q=int(rng.integers(0, 1 << 12)), q_wing=int(rng.integers(0, 1 << 10)),
                    r=int(rng.integers(0, 1 << 12)), r_wing=int(rng.integers(0, 1 << 12)),
                    v_var=int(rng.integers(0, 1 << 20)), miss_limit=int(rng.integers(0, 8)))
    steps = [None if rng.random() < 0.2 else [int(v) for v in rng.integers(-(1 << 28), 1 << 28, 3)]
             for _ in range(count)]
    return params, steps


@cocotb.test()
async def random_steps_per_seed(dut):
    """At least 1000 random steps per seed (random noise parameters, jumps, misses)."""
    tb = make_tb(dut)
    async for rng in tb.each_seed():
        params, steps = random_steps(rng, tb.cfg["steps"])
        await run(tb, steps, params)


@cocotb.test()
async def scenarios(dut):
    """Approach, crossing, manoeuvre, dropouts, fast motion to the edge, and saturation."""
    tb = make_tb(dut)
    tb.seed(tb.cfg["seeds"][0])
    for name, (params, steps) in tb.cfg["scenarios"].items():
        await reset(dut)
        await run(tb, steps, Params(**params))


@cocotb.test()
async def deliberately_wrong_expectation(dut):
    """Compares against a prediction with one field off by one: this test must FAIL."""
    tb = make_tb(dut)
    tb.seed(tb.cfg["seeds"][0])
    await reset(dut)
    params, steps = random_steps(np.random.default_rng(9), 20)
    await run(tb, steps, params, flip=tb.cfg["flip"])
