"""The 3×3 morphology kernels in Verilator through cocotb, bit-exact against golden."""

import pytest

from lanner.host.data import DEMO_BAND, demo_frame_path
from lanner.rtl.morph import OPERATIONS, Morph
from lanner.sim import runner
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.morph"
SEEDS = [1, 2, 3]
SHAPES = [[1, 1], [7, 3], [3, 7], [1, 17], [17, 1], [37, 23]]


@pytest.fixture(scope="module", params=OPERATIONS)
def morph_build(request, build_root):
    name = f"morph_{request.param}"
    dut = Morph(operation=request.param, max_width=640)
    return name, request.param, runner.build(dut, "morph", build_root / name)


def _config(operation, **extra):
    return {"operation": operation, "max_width": 640, "seeds": SEEDS, "shapes": SHAPES,
            "real_frame": str(demo_frame_path()), "real_rows": DEMO_BAND, **extra}


@pytest.mark.parametrize("testcase", ["random_frames", "malformed", "real_frame"])
def test_morph_cocotb(morph_build, testcase, build_root):
    name, operation, build = morph_build
    runner.run(build, MODULE, testcase, _config(operation), build_root / name / testcase)


def test_morph_cocotb_wrong_expectation_fails(morph_build, build_root):
    name, operation, build = morph_build
    run_dir = build_root / name / "wrong"
    with cocotb_fails_at("frame 0, row 2, column 6: expected", run_dir):
        runner.run(build, MODULE, "deliberately_wrong_expectation",
                   _config(operation, flip=[2, 6]), run_dir)
