"""ROI segmentation (thresholds, closing, recall, moments) in Verilator through cocotb."""

import pytest

from lanner.host.data import DEMO_LABEL, demo_frame_path
from lanner.rtl.segment import RoiSegment
from lanner.sim import runner
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.segment"
K, MAX_ROI = 7, 64


@pytest.fixture(scope="module")
def segment_build(build_root):
    return runner.build(RoiSegment(k=K, max_roi=MAX_ROI), "segment", build_root / "segment")


def _config(**extra):
    return {"k": K, "max_roi": MAX_ROI, "seeds": [1, 2, 3], "real_frame": str(demo_frame_path()),
            "label": list(DEMO_LABEL), **extra}


def test_roi_segment_cocotb(segment_build, build_root):
    runner.run(segment_build, MODULE, "rois", _config(), build_root / "segment" / "rois")


def test_roi_segment_cocotb_wrong_expectation_fails(segment_build, build_root):
    run_dir = build_root / "segment" / "wrong"
    with cocotb_fails_at("frame 0, row 12, column 20: expected", run_dir):
        runner.run(segment_build, MODULE, "deliberately_wrong_expectation", _config(flip=[12, 20]),
                   run_dir)
