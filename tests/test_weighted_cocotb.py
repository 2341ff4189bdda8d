"""The contrast-weighted centroid's sums in Verilator through cocotb: random ROIs, edge cases,
the largest sums, malformed frames, under random backpressure."""

import pytest

from lanner.rtl.weighted import WeightedCentroid
from lanner.sim import runner
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.weighted"
MAX_ROI = 24


@pytest.fixture(scope="module")
def weighted_build(build_root):
    return runner.build(WeightedCentroid(max_roi=MAX_ROI), "weighted", build_root / "weighted")


def _config(**extra):
    return {"max_roi": MAX_ROI, "seeds": [1, 2, 3], **extra}


@pytest.mark.parametrize("testcase", ["random_frames", "largest_sums", "malformed"])
def test_weighted_cocotb(weighted_build, testcase, build_root):
    runner.run(weighted_build, MODULE, testcase, _config(), build_root / "weighted" / testcase)


def test_weighted_cocotb_wrong_expectation_fails(weighted_build, build_root):
    run_dir = build_root / "weighted" / "wrong"
    with cocotb_fails_at("frame 0, record field sum_x: expected", run_dir):
        runner.run(weighted_build, MODULE, "deliberately_wrong_expectation",
                   _config(flip="sum_x"), run_dir)
