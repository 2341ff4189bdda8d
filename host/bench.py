"""``lanner bench``: speed of each backend on 2200×1100 frames, measured in one run (JSON).

Figures are frames (or megapixels) per second of wall time on this machine, for ratios within one
run, never as absolute promises: the machines are shared. The gateware top's Verilator model and
its cocotb testbench do not exist yet; their figures are null with the reason beside them.
"""

import platform
import time

from ..golden.system import System
from .baseline import PaperPipeline
from .scene import ENCOUNTERS, Camera, render_sequence

__all__ = ["run_bench"]

WIDTH, HEIGHT = 2200, 1100      # the paper's FlightGear frames


def _rate(step, frames, minimum_s):
    """Frames per second of ``step`` over ``frames``, repeated for at least ``minimum_s``."""
    done, started = 0, time.perf_counter()
    while True:
        for frame in frames:
            step(frame)
            done += 1
        elapsed = time.perf_counter() - started
        if elapsed >= minimum_s:
            return done / elapsed


def run_bench(frames=8, minimum_s=3.0):
    """The benchmark figures as a dict."""
    camera = Camera(WIDTH, HEIGHT, 60.0)
    images = [image[..., 1].copy() for image, _ in render_sequence(
        ENCOUNTERS["head-on"], camera, frames=frames, fps=1.0, clouds="medium", seed=0)]
    system = System()
    golden = _rate(system.step, images, minimum_s)
    paper = PaperPipeline()
    opencv = _rate(paper.step, images, minimum_s)
    mpix = WIDTH * HEIGHT / 1e6
    return {
        "frame": {"width": WIDTH, "height": HEIGHT},
        "golden_frames_per_s": golden,
        "golden_mpix_per_s": golden * mpix,
        "opencv_frames_per_s": opencv,
        "opencv_mpix_per_s": opencv * mpix,
        "golden_vs_opencv": golden / opencv,
        "sim_mpix_per_s": None,
        "cocotb_mpix_per_s": None,
        "not_measured": {"sim_mpix_per_s": "the gateware top's Verilator model is not built yet",
                         "cocotb_mpix_per_s": "the gateware top's cocotb testbench is not built yet"},
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
    }
