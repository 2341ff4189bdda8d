"""ROI capture in Verilator through cocotb, gray and binary, bit-exact against golden."""

import pytest

from lanner.host.data import DEMO_BAND, demo_frame_path
from lanner.rtl.roi import RoiCapture
from lanner.sim import runner
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.roi"


@pytest.fixture(scope="module", params=[8, 1], ids=["gray", "binary"])
def roi_build(request, build_root):
    bits = request.param
    name = f"roi_{bits}bit"
    build = runner.build(RoiCapture(bits=bits, max_roi=128, max_width=2304, max_height=2048),
                         "roi", build_root / name)
    return name, bits, build


def _config(bits, **extra):
    return {"bits": bits, "max_roi": 128, "max_width": 2304, "max_height": 2048,
            "seeds": [1, 2, 3], "real_frame": str(demo_frame_path()), "real_rows": DEMO_BAND, **extra}


@pytest.mark.parametrize("testcase", ["random_frames", "malformed", "real_frame"])
def test_roi_cocotb(roi_build, testcase, build_root):
    name, bits, build = roi_build
    runner.run(build, MODULE, testcase, _config(bits), build_root / name / testcase)


def test_roi_cocotb_wrong_expectation_fails(roi_build, build_root):
    name, bits, build = roi_build
    run_dir = build_root / name / "wrong"
    with cocotb_fails_at("frame 0, row 2, column 3: expected", run_dir):
        runner.run(build, MODULE, "deliberately_wrong_expectation", _config(bits, flip=[2, 3]),
                   run_dir)
