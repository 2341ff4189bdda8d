"""The centroid/bbox accumulator in Verilator through cocotb, bit-exact against golden."""

import pytest

from lanner.host.data import DEMO_BAND, demo_frame_path
from lanner.rtl.centroid import Centroid
from lanner.sim import runner
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.centroid"
SHAPES = [[1, 1], [7, 3], [3, 7], [1, 17], [17, 1], [37, 23]]


@pytest.fixture(scope="module")
def centroid_build(build_root):
    """The default build: frames up to 4096 × 4096."""
    return runner.build(Centroid(), "centroid", build_root / "centroid")


def _config(**extra):
    return {"max_width": 4096, "max_height": 4096, "seeds": [1, 2, 3], "shapes": SHAPES,
            "real_frame": str(demo_frame_path()), "real_rows": DEMO_BAND, **extra}


@pytest.mark.parametrize("testcase", ["random_frames", "malformed", "real_frame"])
def test_centroid_cocotb(centroid_build, testcase, build_root):
    runner.run(centroid_build, MODULE, testcase, _config(), build_root / "centroid" / testcase)


def test_centroid_cocotb_wrong_expectation_fails(centroid_build, build_root):
    run_dir = build_root / "centroid" / "wrong"
    with cocotb_fails_at("frame 0, record field sum_y: expected", run_dir):
        runner.run(centroid_build, MODULE, "deliberately_wrong_expectation",
                   _config(flip="sum_y"), run_dir)
