"""``lanner bench``: speed of each backend on 2200×1100 frames, measured in one run (JSON).

Figures are frames (or megapixels) per second of wall time on this machine, for ratios within one
run, never as absolute promises: the machines are shared. The golden system (its fast stages, and
``reference_*`` its definitions) and the plain OpenCV float pipeline (:mod:`.baseline`) run on
the same rendered frames as gray and as BGR (the OpenCV pipeline then converts with
``cv2.cvtColor`` first, as a user would), measured in turns so that a change of the machine's
load hits them alike. ``sim`` is the gateware top's fast Verilator model (the default build) on
the same gray frames; ``cocotb`` is the same top driven byte by byte by its cocotb testbench,
measured on a small build and a short frame, since its speed per pixel hardly depends on the
frame (``docs/top.md``). ``eval`` is ``lanner eval``'s work, rendered cases scored frame by
frame, on a small fixed workload: in one process, and on a local Dask cluster of two workers
(``docs/eval.md``).
"""

import json
import platform
import time

import cv2

from ..golden.build import Build
from ..golden.system import REFERENCE, System
from .baseline import PaperPipeline
from .scene import ENCOUNTERS, Camera, render_sequence

__all__ = ["run_bench"]

WIDTH, HEIGHT = 2200, 1100      # the paper's FlightGear frames
TURNS = 5                       # measuring turns of the golden and OpenCV figures


def _rates(runs, minimum_s, turns=1):
    """Frames per second of each ``name: (step, frames)``, each measured for at least
    ``minimum_s`` in all and at least one frame per turn, in ``turns`` turns taken in rotation
    (so that a change of the machine's load hits every run alike). Each step sees its frames in
    order, from the first again after the last, across turns."""
    done = dict.fromkeys(runs, 0)
    spent = dict.fromkeys(runs, 0.0)
    for _ in range(turns):
        for name, (step, frames) in runs.items():
            started = time.perf_counter()
            while True:
                step(frames[done[name] % len(frames)])
                done[name] += 1
                elapsed = time.perf_counter() - started
                if elapsed >= minimum_s / turns:
                    spent[name] += elapsed
                    break
    return {name: done[name] / spent[name] for name in runs}


class _Reference(System):
    stages = REFERENCE


def _golden_figures(colour, gray, minimum_s):
    """Golden system and OpenCV pipeline on BGR and gray frames; the golden definitions on gray."""
    paper_gray, paper_bgr = PaperPipeline(), PaperPipeline()
    rates = _rates({
        "golden": (System().step, gray),
        "opencv": (paper_gray.step, gray),
        "golden_bgr": (System().step, colour),
        "opencv_bgr": (lambda bgr: paper_bgr.step(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)), colour),
    }, minimum_s, TURNS)
    reference = _rates({"reference": (_Reference().step, gray)}, minimum_s)["reference"]
    mpix = WIDTH * HEIGHT / 1e6
    return {
        "golden_frames_per_s": rates["golden"],
        "golden_mpix_per_s": rates["golden"] * mpix,
        "opencv_frames_per_s": rates["opencv"],
        "opencv_mpix_per_s": rates["opencv"] * mpix,
        "golden_vs_opencv": rates["golden"] / rates["opencv"],
        "golden_bgr_frames_per_s": rates["golden_bgr"],
        "opencv_bgr_frames_per_s": rates["opencv_bgr"],
        "golden_vs_opencv_bgr": rates["golden_bgr"] / rates["opencv_bgr"],
        "reference_frames_per_s": reference,
        "golden_vs_reference": rates["golden"] / reference,
    }


COCOTB_BUILD = Build(max_width=64, max_height=64, max_roi=32, max_window=9)
COCOTB_FRAME = (40, 64)          # rows, columns


def _sim_rate(images, minimum_s):
    """Megapixels per second of the fast model on gray frame packets."""
    from ..golden.protocol import frame_packet
    from ..sim.fast import FastModel

    model = FastModel()         # built (once, a few minutes) before the clock starts
    packets = [frame_packet(image, n) for n, image in enumerate(images)]
    try:
        pixels = _rates({"sim": (model.feed, packets)}, minimum_s)["sim"] * images[0].size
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


#: The evaluation's fixed workload: rendered cases (each one unit) of this size.
EVAL_WORKLOAD = dict(encounters=["head-on", "crossing"], clouds=["clear", "medium"], width=384,
                     height=192, hfov=60.0, count=16, workers=2)


def _eval_rates():
    """Frames per second of the evaluation (render, golden system, scoring, merge-ready
    results) on :data:`EVAL_WORKLOAD`: in this process, then on a local cluster, whose start-up
    (seconds, also returned) and first imports are left out."""
    import importlib

    from .engine import Engine, EngineError, Unit
    from .evaluate import case_unit, render_case, sweep

    w = EVAL_WORKLOAD
    camera = Camera(w["width"], w["height"], w["hfov"])
    units = [Unit(f"{name}/{level}", render_case,
                  case_unit(sweep(name, level, w["count"]), camera, seed=0))
             for name in w["encounters"] for level in w["clouds"]]
    frames = len(units) * w["count"]
    started = time.perf_counter()
    Engine(workers=0).run(units)
    serial = frames / (time.perf_counter() - started)
    started = time.perf_counter()
    with Engine(workers=w["workers"]) as engine:
        start_s = time.perf_counter() - started
        engine.client.run(importlib.import_module, "lanner.host.evaluate")
        started = time.perf_counter()
        outcome = engine.run(units)
        engine_rate = frames / (time.perf_counter() - started)
    if outcome.failures:
        name, why = next(iter(outcome.failures.items()))
        raise EngineError(f"the evaluation's bench unit {name} failed: {why}")
    return serial, engine_rate, start_s


def run_bench(frames=8, minimum_s=3.0):
    """The benchmark figures as a dict, one section after the other (``docs/eval.md``, Speed)."""
    colour = [image for image, _ in render_sequence(
        ENCOUNTERS["head-on"], Camera(WIDTH, HEIGHT, 60.0), frames=frames, fps=1.0,
        clouds="medium", seed=0)]
    gray = [image[..., 1].copy() for image in colour]
    golden = _golden_figures(colour, gray, minimum_s)
    sim = _sim_rate(gray, minimum_s)
    cocotb = _cocotb_rate()
    eval_serial, eval_engine, eval_start_s = _eval_rates()
    mpix = WIDTH * HEIGHT / 1e6
    return {
        "frame": {"width": WIDTH, "height": HEIGHT},
        **golden,
        "sim_mpix_per_s": sim,
        "sim_frames_per_s": sim / mpix,
        "cocotb_mpix_per_s": cocotb,
        "cocotb_build": {**COCOTB_BUILD.sizes(), "frame": list(COCOTB_FRAME)},
        "sim_vs_cocotb": sim / cocotb,
        "eval_serial_frames_per_s": eval_serial,
        "eval_engine_frames_per_s": eval_engine,
        "eval_engine_vs_serial": eval_engine / eval_serial,
        "eval_engine_start_s": eval_start_s,
        "eval_workload": dict(EVAL_WORKLOAD),
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
    }
