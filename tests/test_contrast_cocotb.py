"""The local-contrast kernel in Verilator through cocotb, bit-exact against golden."""

import numpy as np
import pytest

from lanner.golden.threshold import Polarity
from lanner.host.data import demo_frame_path
from lanner.rtl.contrast import LocalContrast
from lanner.sim import runner
from contrast_cases import near_tie_cases
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.contrast"
SEEDS = [1, 2, 3]
SMALL_SHAPES = [[1, 1], [7, 3], [3, 7], [1, 17], [17, 1], [37, 23], [23, 37]]

# (s, d, max_width, top), one lane as the builds run: the default cells at the Cynthion's width,
# a large window and the top's build (`top`: marked and scored, its marks ORed into incoming
# ones, the scores beside) in the default run; the smallest window and the default cells on a
# small build in the slow one (Amaranth's simulator runs those geometries by default).
BUILDS = {"s3d3_w640": (3, 3, 640, False), "s5d4": (5, 4, 64, False),
          "s3d3_top": (3, 3, 64, True), "s1d1": (1, 1, 64, False), "s3d3": (3, 3, 64, False)}
SLOW_BUILDS = {"s1d1", "s3d3"}
# The real frame's rows streamed in the default run (the whole frame in the slow one).
REAL_ROWS = (240, 264)


@pytest.fixture(scope="module", params=[
    pytest.param(name, marks=pytest.mark.slow) if name in SLOW_BUILDS else name
    for name in BUILDS])
def contrast_build(request, build_root):
    s, d, max_width, top = BUILDS[request.param]
    name = f"contrast_{request.param}"
    build = runner.build(LocalContrast(max_width=max_width, s=s, d=d, marked=top, scored=top),
                         "contrast", build_root / name)
    return name, (s, d, max_width, top), build


def _config(geometry, **extra):
    s, d, max_width, top = geometry
    return {"s": s, "d": d, "max_width": max_width, "marked": top, "seeds": SEEDS,
            "shapes": SMALL_SHAPES, "real_frame": str(demo_frame_path()), **extra}


def test_contrast_cocotb_random_frames(contrast_build, build_root):
    name, geometry, build = contrast_build
    runner.run(build, MODULE, "random_frames", _config(geometry),
               build_root / name / "random_frames")


def test_contrast_cocotb_malformed(contrast_build, build_root):
    name, geometry, build = contrast_build
    runner.run(build, MODULE, "malformed", _config(geometry),
               build_root / name / "malformed")


def test_contrast_cocotb_near_ties(contrast_build, build_root):
    """Scores exactly at c_l·s² and one step either side, bright and dark."""
    name, geometry, build = contrast_build
    s, d = geometry[:2]
    frames, thresholds = near_tie_cases(np.random.default_rng(s + d), [(17, 20), (21, 16),
                                                                       (9, 40)], s, d)
    cases = [{"frames": [f.tolist() for f in frames], "c_l": c_l, "polarity": int(Polarity.BOTH)}
             for c_l in thresholds]
    runner.run(build, MODULE, "given_frames", _config(geometry, cases=cases),
               build_root / name / "near_ties")


@pytest.mark.parametrize("contrast_build", ["s3d3_w640"], indirect=True)
def test_contrast_cocotb_real_frame_rows(contrast_build, build_root):
    """A band of the real frame's rows, full width: it needs the 640-wide build."""
    name, geometry, build = contrast_build
    runner.run(build, MODULE, "real_frame", _config(geometry, real_rows=REAL_ROWS),
               build_root / name / "real_rows")


@pytest.mark.slow
@pytest.mark.parametrize("contrast_build", ["s3d3_w640"], indirect=True)
def test_contrast_cocotb_real_frame(contrast_build, build_root):
    """The whole real frame (about two minutes)."""
    name, geometry, build = contrast_build
    runner.run(build, MODULE, "real_frame", _config(geometry), build_root / name / "real")


def test_contrast_cocotb_wrong_expectation_fails(contrast_build, build_root):
    """The whole chain (testbench, checker, runner) reports a flipped golden pixel."""
    name, geometry, build = contrast_build
    run_dir = build_root / name / "wrong"
    with cocotb_fails_at("frame 0, row 4, column 9: expected", run_dir):
        runner.run(build, MODULE, "deliberately_wrong_expectation",
                   _config(geometry, flip=[4, 9]), run_dir)
