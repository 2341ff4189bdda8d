"""The Kalman block in Verilator through cocotb, bit for bit against the integer model."""

import numpy as np
import pytest

from lanner.golden.kalman import Params
from lanner.rtl.kalman import KalmanFilter
from lanner.sim import runner
from kalman_tracks import saturating_steps, scenario_tracks
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.kalman"


@pytest.fixture(scope="module")
def kalman_build(build_root):
    return runner.build(KalmanFilter(), "kalman", build_root / "kalman")


def _config(**extra):
    scenarios = {name: (Params()._asdict(), steps) for name, steps in scenario_tracks().items()}
    params, steps = saturating_steps(np.random.default_rng(4), 120)
    scenarios["saturation"] = (params._asdict(), steps)
    return {"seeds": [1, 2, 3], "steps": 1000, "scenarios": scenarios, **extra}


@pytest.mark.parametrize("testcase", ["random_steps_per_seed", "scenarios"])
def test_kalman_cocotb(kalman_build, testcase, build_root):
    runner.run(kalman_build, MODULE, testcase, _config(), build_root / "kalman" / testcase)


def test_kalman_cocotb_wrong_expectation_fails(kalman_build, build_root):
    run_dir = build_root / "kalman" / "wrong"
    with cocotb_fails_at("frame 10, record field var_y: expected", run_dir):
        runner.run(kalman_build, MODULE, "deliberately_wrong_expectation", _config(flip="var_y"),
                   run_dir)
