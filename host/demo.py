"""``lanner demo``: the bundled real frame through the golden and the simulated gateware threshold.

Until the whole per-frame system exists, the demo runs the first operator of the detector on a
real 640×512 sky frame with an aircraft: the golden adaptive threshold in NumPy and the gateware
kernel compiled by Verilator, streamed through cocotb under backpressure. It checks that both
agree bit for bit and reports the blob that the threshold found on the aircraft.
"""

import json
import time
from pathlib import Path

import cv2
import numpy as np

from ..golden import Polarity, adaptive_threshold, centroid, gray
from .data import DEMO_FRAME, DEMO_LABEL, demo_frame_path

#: The demo's threshold: a 7×7 window, both polarities, offset 20 (a target of 5-30 px).
K, C, POLARITY = 7, 20, Polarity.BOTH
MAX_WIDTH = 640


class DemoError(Exception):
    """A demo step failed; the message says which and where its log is."""


def _gateware_threshold(image, out_dir):
    from ..rtl.threshold import AdaptiveThreshold
    from ..sim import runner

    build_dir = out_dir / "build" / f"threshold_k{K}_w{MAX_WIDTH}"
    try:
        build = runner.build(AdaptiveThreshold(max_width=MAX_WIDTH, k=K), "threshold", build_dir)
    except Exception as error:   # the runner raises bare RuntimeErrors on compiler failures
        raise DemoError(f"Verilator build failed ({error}); see {build_dir / 'build.log'}") from None
    run_dir = out_dir / "run"
    run_dir.mkdir(parents=True, exist_ok=True)
    np.save(run_dir / "input.npy", image)
    config = {"k": K, "max_width": MAX_WIDTH, "seeds": [1], "c": C, "polarity": int(POLARITY),
              "gap": 0.1, "input": str(run_dir / "input.npy"), "output": str(run_dir / "output.npy")}
    try:
        runner.run(build, "lanner.sim.testbench.threshold", "stream_frame", config, run_dir)
    except runner.SimulationFailed as error:
        raise DemoError(f"gateware simulation failed: {error}") from None
    return np.load(run_dir / "output.npy").astype(bool)


def _blob_on_target(binary):
    """The 8-connected blob whose centroid lies in the labelled box, and the blob count."""
    count, labels, stats, centres = cv2.connectedComponentsWithStats(binary.astype(np.uint8),
                                                                     connectivity=8)
    x, y, w, h = DEMO_LABEL
    inside = [n for n in range(1, count)
              if x <= centres[n][0] <= x + w and y <= centres[n][1] <= y + h]
    if not inside:
        return None, count - 1
    best = max(inside, key=lambda n: stats[n][cv2.CC_STAT_AREA])
    return centroid(labels == best), count - 1


def _montage(bgr, binary, blob, path):
    view = bgr.copy()
    x, y, w, h = (int(round(v)) for v in DEMO_LABEL)
    cv2.rectangle(view, (x, y), (x + w, y + h), (0, 200, 255), 1)
    if blob is not None:
        cv2.rectangle(view, (blob.xmin - 2, blob.ymin - 2), (blob.xmax + 2, blob.ymax + 2),
                      (0, 0, 255), 1)
    mask = np.repeat((binary * 255).astype(np.uint8)[..., None], 3, axis=2)
    cv2.imwrite(str(path), np.hstack([view, mask]))


def run_demo(out_dir, log=print):
    """Run the demo, writing into ``out_dir``; return the summary dict (also saved as JSON)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    bgr = cv2.imread(str(demo_frame_path()), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DemoError(f"cannot read the bundled frame {demo_frame_path()}")
    image = gray(bgr)
    log(f"input: {DEMO_FRAME} ({image.shape[1]}x{image.shape[0]}, Halmstad drone-detection "
        f"dataset, CC0)")
    log(f"threshold: k={K}, c={C}, polarity={POLARITY.name.lower()}")

    started = time.monotonic()
    expected = adaptive_threshold(image, K, C, POLARITY)
    log(f"golden model: {int(expected.sum())} pixels marked ({time.monotonic() - started:.2f} s)")

    started = time.monotonic()
    log("gateware: building with Verilator and streaming through cocotb under backpressure ...")
    got = _gateware_threshold(image, out_dir)
    log(f"gateware: {int(got.sum())} pixels marked ({time.monotonic() - started:.1f} s)")

    mismatches = np.argwhere(got != expected)
    agree = len(mismatches) == 0
    blob, blobs = _blob_on_target(got)
    summary = {
        "input": DEMO_FRAME, "k": K, "c": C, "polarity": POLARITY.name.lower(),
        "pixels": int(image.size), "marked": int(expected.sum()), "agree": agree,
        "mismatches": int(len(mismatches)), "blobs": blobs,
        "target": None if blob is None else {
            "x": round(blob.centroid[0], 2), "y": round(blob.centroid[1], 2),
            "wing_px": blob.width, "count": blob.count,
            "bbox": [blob.xmin, blob.ymin, blob.xmax, blob.ymax]},
    }
    if agree:
        log(f"agreement: golden and gateware agree on all {image.size} pixels")
    else:
        y, x = mismatches[0]
        log(f"DISAGREEMENT: {len(mismatches)} pixels differ, first at row {y}, column {x}: "
            f"expected {int(expected[y, x])}, got {int(got[y, x])}")
    if blob is None:
        log(f"target: no blob inside the labelled aircraft box ({blobs} blobs in the frame)")
    else:
        log(f"target: blob of {blob.count} px at x={blob.centroid[0]:.1f}, y={blob.centroid[1]:.1f}, "
            f"{blob.width} px wide, inside the labelled aircraft box "
            f"({blobs} blobs in the frame, most of them ground clutter below the horizon)")
    _montage(bgr, got, blob, out_dir / "threshold.png")
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    log(f"wrote {out_dir / 'threshold.png'} and {out_dir / 'summary.json'}")
    return summary
