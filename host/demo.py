"""``lanner demo``: gateware against golden on a real frame, then a rendered encounter to threat.

1. The first operator of the detector on the bundled real 640×512 sky frame with an aircraft:
   the golden adaptive threshold in NumPy and the gateware kernel compiled by Verilator, streamed
   through cocotb under backpressure. Both must agree bit for bit.
2. A built-in head-on encounter (rendered, clear sky) over the frame protocol through the golden
   device and, at the same time, through the gateware top compiled by Verilator (the ``sim``
   backend); their records must be equal. The records then go through the SARSE estimator: the
   track, range, time to closest approach and the alert, an annotated video and a plot.
"""

import json
import time
from concurrent.futures import ThreadPoolExecutor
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
    out_dir = Path(out_dir).resolve()     # the cocotb run works in a folder of its own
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
    summary["encounter"] = _encounter(out_dir, log)
    summary["agree"] = agree and summary["encounter"]["agree"]
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    log(f"wrote {out_dir / 'threshold.png'}, {out_dir / 'encounter.mp4'}, "
        f"{out_dir / 'threat.png'} and {out_dir / 'summary.json'}")
    return summary


#: The demo encounter: head-on, 30 m above, closing at 100 m/s from 3 km; 5 frames/s for 27 s.
ENCOUNTER, FPS, FRAMES = "head-on", 5.0, 135


def _encounter(out_dir, log):
    """Render the encounter, run it through the golden device and the estimator; the summary."""
    from ..golden.risk import closest_approach
    from ..golden.sarse import CameraModel
    from .annotate import VideoAnnotator
    from .estimate import ThreatEstimator, ownship_of
    from .scene import ENCOUNTERS, Camera, render_sequence
    from .session import ProtocolError, Session
    from .transport import GoldenTransport, SimTransport, TransportError

    camera = Camera()
    log(f"encounter: {ENCOUNTER}, {camera.width}x{camera.height} at {camera.hfov:g} deg, "
        f"{FRAMES} frames at {FPS:g} frames/s, clear sky; over the frame protocol through the "
        f"golden device and the gateware top in Verilator (its first build takes a few minutes)")
    rendered = list(render_sequence(ENCOUNTERS[ENCOUNTER], camera, FRAMES, FPS, "clear", seed=0))
    frames = [cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) for image, _ in rendered]
    horizons = [truth["horizon_row"] for _, truth in rendered]

    def records(transport):
        with transport:
            session = Session(transport)
            session.configure()
            return list(session.run(frames, horizons))

    started = time.monotonic()
    try:
        with ThreadPoolExecutor(1) as pool:     # the model runs outside the GIL, beside golden
            simulated = pool.submit(lambda: records(SimTransport()))
            golden = records(GoldenTransport())
            gateware = simulated.result()
    except (TransportError, ProtocolError) as error:
        raise DemoError(f"encounter: {error}") from None
    agree = gateware == golden
    if agree:
        log(f"agreement: golden and gateware records equal for all {FRAMES} frames "
            f"({time.monotonic() - started:.0f} s)")
    else:
        n = next(n for n, (a, b) in enumerate(zip(golden, gateware)) if a != b)
        field = next(f for f in golden[n]._fields
                     if getattr(golden[n], f) != getattr(gateware[n], f))
        log(f"DISAGREEMENT: frame {n}, field {field}: expected {getattr(golden[n], field)}, "
            f"got {getattr(gateware[n], field)}")
    threat = ThreatEstimator(CameraModel(camera.width, camera.height, camera.hfov), FPS)
    video = VideoAnnotator(out_dir / "encounter.mp4", FPS)
    track, first, alert = [], None, None
    try:
        for (image, truth), result in zip(rendered, golden):
            record = result.as_json()
            record.update(threat.step(record, ownship_of(truth)))
            video.add(image, record)
            tcpa_true, _ = closest_approach(
                np.subtract(truth["intruder_ned"], truth["own_ned"]),
                np.subtract(truth["intruder_velocity_ned"], truth["own_velocity_ned"]))
            row = {"t": round(truth["t"], 2), "status": record["status"],
                   "detected": record["detected"], "range_true_m": round(truth["range_m"], 1),
                   "tcpa_true_s": round(tcpa_true, 2)}
            if record["range_m"] is not None:
                row.update(range_m=round(record["range_m"], 1), tcpa_s=round(record["tcpa_s"], 2),
                           miss_m=round(record["miss_m"], 1), alert=record["alert"])
            if record["detected"] and first is None:
                first = row
            if record["alert"] and alert is None:
                alert = row
            track.append(row)
    finally:
        video.close()
    for row in track[::int(2 * FPS)]:
        estimate = (f"range {row['range_m']:6.0f} m (true {row['range_true_m']:6.0f}), t_cpa "
                    f"{row['tcpa_s']:5.1f} s (true {row['tcpa_true_s']:4.1f}), miss "
                    f"{row['miss_m']:4.0f} m{'  ALERT' if row['alert'] else ''}"
                    if "range_m" in row else f"true range {row['range_true_m']:6.0f} m")
        log(f"  t={row['t']:5.1f} s  {row['status']:<9}  {estimate}")
    if first is None:
        log("encounter: the intruder was never detected")
    else:
        log(f"encounter: first reported detection at {first['range_true_m']:.0f} m "
            f"({first['tcpa_true_s']:.1f} s before closest approach)"
            + (f"; alert at {alert['range_true_m']:.0f} m, {alert['tcpa_true_s']:.1f} s before "
               f"closest approach" if alert else "; no alert"))
    _plot_track(track, out_dir / "threat.png")
    return {"name": ENCOUNTER, "frames": FRAMES, "fps": FPS, "agree": agree,
            "first_detection": first,
            "first_alert": alert, "track": track}


def _plot_track(track, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (range_axes, tcpa_axes) = plt.subplots(1, 2, figsize=(11, 4))
    t = [row["t"] for row in track]
    range_axes.plot(t, [row["range_true_m"] for row in track], label="true")
    tcpa_axes.plot(t, [row["tcpa_true_s"] for row in track], label="true")
    estimated = [row for row in track if "range_m" in row]
    range_axes.plot([r["t"] for r in estimated], [r["range_m"] for r in estimated], ".",
                    label="estimated")
    tcpa_axes.plot([r["t"] for r in estimated], [r["tcpa_s"] for r in estimated], ".",
                   label="estimated")
    alerts = [r["t"] for r in estimated if r["alert"]]
    if alerts:
        tcpa_axes.axvline(alerts[0], color="red", linestyle=":", label="first alert")
    range_axes.set(title="Range", xlabel="time (s)", ylabel="range (m)")
    tcpa_axes.set(title="Time to closest approach", xlabel="time (s)", ylabel="t_cpa (s)")
    tcpa_axes.set_ylim(bottom=0)
    range_axes.legend()
    tcpa_axes.legend()
    figure.suptitle(f"Demo encounter ({ENCOUNTER}): estimated threat against the truth")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
