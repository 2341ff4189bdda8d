"""The blob stage and the sky limit in Verilator through cocotb, bit-exact against golden."""

import pytest

from lanner.golden.system import SKY_DISTANCE
from lanner.rtl.blobs import Blobs, SkyStepLimit
from lanner.sim import runner
from blob_cases import TIE_BREAKS, tie_break_frame
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.blobs"
SHAPES = [[1, 1], [7, 3], [3, 7], [1, 17], [17, 1], [19, 13]]
# "scored": the blob stage as the top builds it with the local contrast, 8-bit scores.
KERNELS = {"blobs": Blobs, "scored": lambda **sizes: Blobs(score_bits=8, **sizes),
           "sky": lambda **sizes: SkyStepLimit(distance=SKY_DISTANCE, **sizes)}


@pytest.fixture(scope="module", params=sorted(KERNELS))
def kernel_build(request, build_root):
    kernel = request.param
    return kernel, runner.build(KERNELS[kernel](max_width=64, max_height=64), kernel,
                                build_root / kernel)


def _config(kernel, **extra):
    return {"kernel": kernel, "max_width": 64, "max_height": 64, "seeds": [1, 2, 3],
            "shapes": SHAPES, **extra}


@pytest.mark.parametrize("testcase", ["random_frames", "malformed"])
def test_blobs_cocotb(kernel_build, testcase, build_root):
    kernel, build = kernel_build
    runner.run(build, MODULE, testcase, _config(kernel), build_root / kernel / testcase)


@pytest.mark.parametrize("kernel_build", ["blobs"], indirect=True)
def test_blobs_cocotb_tie_breaks(kernel_build, build_root):
    """The tie-break key field by field (``blob_cases.py``)."""
    kernel, build = kernel_build
    frames = [tie_break_frame(name)[0].astype(int).tolist() for name in TIE_BREAKS]
    runner.run(build, MODULE, "given_frames", _config(kernel, frames=frames),
               build_root / kernel / "tie_breaks")


@pytest.mark.parametrize("kernel_build", ["blobs", "scored"], indirect=True)
def test_blobs_cocotb_wrong_expectation_fails(kernel_build, build_root):
    kernel, build = kernel_build
    run_dir = build_root / kernel / "wrong"
    with cocotb_fails_at("frame 0, record field sum_y: expected", run_dir):
        runner.run(build, MODULE, "deliberately_wrong_expectation", _config(kernel, flip="sum_y"),
                   run_dir)
