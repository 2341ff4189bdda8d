"""The adaptive-threshold kernel in Verilator through cocotb, bit-exact against golden."""

import numpy as np
import pytest

from lanner.golden import Polarity
from lanner.host.data import demo_frame_path
from lanner.rtl.threshold import AdaptiveThreshold
from lanner.sim import runner
from threshold_cases import near_tie_frames
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.threshold"
SEEDS = [1, 2, 3]
SMALL_SHAPES = [[1, 1], [7, 3], [3, 7], [1, 17], [17, 1], [37, 23], [23, 37]]

# (k, max_width): small windows, a window far larger than the frames, and a real-frame build.
BUILDS = {"k3": (3, 64), "k31": (31, 64), "k7_w640": (7, 640)}


@pytest.fixture(scope="module", params=sorted(BUILDS))
def threshold_build(request, build_root):
    k, max_width = BUILDS[request.param]
    dut = AdaptiveThreshold(max_width=max_width, k=k)
    name = f"threshold_{request.param}"
    return name, k, max_width, runner.build(dut, "threshold", build_root / name)


def _config(k, max_width, **extra):
    return {"k": k, "max_width": max_width, "seeds": SEEDS, "shapes": SMALL_SHAPES,
            "real_frame": str(demo_frame_path()), **extra}


def test_threshold_cocotb_random_frames(threshold_build, build_root):
    name, k, max_width, build = threshold_build
    runner.run(build, MODULE, "random_frames", _config(k, max_width),
               build_root / name / "random_frames")


def test_threshold_cocotb_malformed(threshold_build, build_root):
    name, k, max_width, build = threshold_build
    runner.run(build, MODULE, "malformed", _config(k, max_width), build_root / name / "malformed")


def test_threshold_cocotb_near_ties(threshold_build, build_root):
    """Pixels at p = mean - c and one step either side, at the build's window and a smaller one."""
    name, k, max_width, build = threshold_build
    rng = np.random.default_rng(k)
    cases = []
    for window, c in {(k, 5), (3, -2)}:
        frames = near_tie_frames(rng, [(9, 13), (17, 33), (40, 60)], window, c)
        cases.append({"frames": [f.tolist() for f, _ in frames], "c": c,
                      "polarity": int(Polarity.BOTH), "window": window})
    runner.run(build, MODULE, "given_frames", _config(k, max_width, cases=cases),
               build_root / name / "near_ties")


@pytest.mark.parametrize("threshold_build", ["k7_w640"], indirect=True)
def test_threshold_cocotb_real_frame(threshold_build, build_root):
    """The real frame needs the 640-wide build."""
    name, k, max_width, build = threshold_build
    runner.run(build, MODULE, "real_frame", _config(k, max_width), build_root / name / "real")


def test_threshold_cocotb_wrong_expectation_fails(threshold_build, build_root):
    """The whole chain (testbench, checker, runner) reports a flipped golden pixel."""
    name, k, max_width, build = threshold_build
    run_dir = build_root / name / "wrong"
    with cocotb_fails_at("frame 0, row 4, column 9: expected", run_dir):
        runner.run(build, MODULE, "deliberately_wrong_expectation",
                   _config(k, max_width, flip=[4, 9]), run_dir)
