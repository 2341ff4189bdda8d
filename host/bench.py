"""``lanner bench``: speed of each backend on 2200×1100 frames, measured in one run (JSON).

Figures are frames (or megapixels) per second of wall time on this machine, for ratios within one
run, never as absolute promises: the machines are shared. ``sim`` is the gateware top's fast
Verilator model (the default build) on the same frames; ``cocotb`` is the same top driven
byte by byte by its cocotb testbench, measured on a small build and a short frame, since its
speed per pixel hardly depends on the frame (``docs/top.md``).
"""

import json
import platform
import time

from ..golden.build import Build
from ..golden.system import System
from .baseline import PaperPipeline
from .scene import ENCOUNTERS, Camera, render_sequence

__all__ = ["run_bench"]

WIDTH, HEIGHT = 2200, 1100      # the paper's FlightGear frames


def _rate(step, frames, minimum_s):
    """Frames per second of ``step`` over ``frames`` (in order, from the first again after the
    last), for at least ``minimum_s`` and at least one frame."""
    done, started = 0, time.perf_counter()
    while True:
        step(frames[done % len(frames)])
        done += 1
        elapsed = time.perf_counter() - started
        if elapsed >= minimum_s:
            return done / elapsed


COCOTB_BUILD = Build(max_width=64, max_height=64, max_roi=32, max_window=9)
COCOTB_FRAME = (40, 64)          # rows, columns


def _sim_rate(images, minimum_s):
    """Megapixels per second of the fast model on gray frame packets."""
    from ..golden.protocol import frame_packet
    from ..sim.fast import FastModel

    model = FastModel()         # built (once, a few minutes) before the clock starts
    packets = [frame_packet(image, n) for n, image in enumerate(images)]
    try:
        pixels = _rate(model.feed, packets, minimum_s) * images[0].size
    finally:
        model.close()
    return pixels / 1e6


def _cocotb_rate():
    """Megapixels per second of the top's cocotb testbench at full rate."""
    import numpy as np

    from ..golden.protocol import frame_packet
    from ..rtl.top import Top
    from ..sim import runner

    build = runner.cached_build(Top, "top", COCOTB_BUILD)
    build_dir = build.build_dir
    image = np.random.default_rng(0).integers(0, 256, COCOTB_FRAME, dtype=np.uint8)
    run_dir = build_dir / "throughput"
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "input.bin").write_bytes(frame_packet(image, 0) * 2)
    runner.run(build, "lanner.sim.testbench.top", "throughput",
               {"seeds": [0], "input": str(run_dir / "input.bin"),
                "output": str(run_dir / "result.json")}, run_dir)
    result = json.loads((run_dir / "result.json").read_text())
    return 2 * image.size / result["seconds"] / 1e6


def run_bench(frames=8, minimum_s=3.0):
    """The benchmark figures as a dict."""
    camera = Camera(WIDTH, HEIGHT, 60.0)
    images = [image[..., 1].copy() for image, _ in render_sequence(
        ENCOUNTERS["head-on"], camera, frames=frames, fps=1.0, clouds="medium", seed=0)]
    system = System()
    golden = _rate(system.step, images, minimum_s)
    paper = PaperPipeline()
    opencv = _rate(paper.step, images, minimum_s)
    sim = _sim_rate(images, minimum_s)
    cocotb = _cocotb_rate()
    mpix = WIDTH * HEIGHT / 1e6
    return {
        "frame": {"width": WIDTH, "height": HEIGHT},
        "golden_frames_per_s": golden,
        "golden_mpix_per_s": golden * mpix,
        "opencv_frames_per_s": opencv,
        "opencv_mpix_per_s": opencv * mpix,
        "golden_vs_opencv": golden / opencv,
        "sim_mpix_per_s": sim,
        "sim_frames_per_s": sim / mpix,
        "cocotb_mpix_per_s": cocotb,
        "cocotb_build": {**COCOTB_BUILD.sizes(), "frame": list(COCOTB_FRAME)},
        "sim_vs_cocotb": sim / cocotb,
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
    }
