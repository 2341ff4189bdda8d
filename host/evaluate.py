"""``lanner eval``: the detector measured on rendered encounters and on real clips.

Scoring rules (``docs/eval.md``):

* Rendered frames: a detection is a *hit* when its centroid lies within ``max(1.5, wing/2 + 1)``
  px of the rendered target's centroid; any other detection is a *false alarm*. A target counts
  towards the detection goals once it has been in view (at 2 px or more) for ``SETTLE_S``: a new
  target may take that long to confirm.
* Halmstad clips: a hit when the centroid lies inside a labelled box of that frame (the boxes are
  loose, never IoU); any other detection is a false alarm.
* AOT frames (downscaled): every detection outside the approximate boxes is a false alarm; the
  boxes are not ground truth, so no detection rate is reported.
* AOT flights with their ground truth: AOT's own matching rule (:mod:`lanner.host.metrics`).

Each data set's work comes as independent units, one per frame sequence (``*_units`` lists them,
``render_case``, ``halmstad_clip`` and ``aot_flight`` run one), merged in the units' order
(``merge_*``), so that :mod:`lanner.host.engine` can run them anywhere; ``evaluate_*`` run them
here, one after another.

Every unit runs the golden system of a :class:`~lanner.golden.build.Build` (a board's, ``lanner
eval --board``): its default configuration and ROI, on frames it takes. A suite rendered larger
than the build is rendered at the build's frame size instead, same field of view
(:func:`suite_camera`); real frames larger than the build are shrunk by the least integer factor
that fits (area average, as ``lanner run --downscale``). Units carry the build as plain values
(:func:`build_values`), so that their fingerprints and workers see it.

The rendered suites (:func:`cases`) are groups of sequences (each one unit), each measuring some of
the goals (:func:`targets`): *encounter* (the four encounters in four cloud levels, a sweep from
their start to about 300 m), *far* (head-on from 4 km at 10 frames/s: first detection range and
time to closest approach), *steady* (a target of constant size per wingspan bin, in clear sky,
behind block compression, in low clouds, beside and in front of medium and high-contrast clouds)
and *empty* (cloudy skies without a target: false alarms).
"""

import itertools
import json
import math
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.stats import chi2

from ..golden.build import DEFAULT_BUILD, Build, config_from_values, config_values
from ..golden.risk import AlertRule, closest_approach
from ..golden.sarse import CameraModel
from ..golden.system import System
from .datasets import (aot_flights, check_aot_frames, halmstad_clips, open_clip, read_aot_frame,
                       read_labels)
from .estimate import ThreatEstimator, ownship_of
from .metrics import aot_match, detection_box
from .scene import CLOUDS, ENCOUNTERS, WINGSPAN, Camera, Encounter, render_sequence

__all__ = ["WING_BINS", "Case", "cases", "sweep", "case_unit", "suite_camera", "build_values",
           "evaluate_rendered", "evaluate_halmstad", "evaluate_aot",
           "targets", "write_report", "rendered_units", "render_case", "merge_rendered",
           "halmstad_units", "halmstad_clip", "merge_clips", "aot_units", "aot_flight"]

WING_BINS = [(0, 2), (2, 3), (3, 5), (5, 10), (10, 20), (20, math.inf)]
#: Each suite's camera.
SUITE_CAMERAS = {"small": Camera(512, 256, 60.0), "full": Camera(1024, 512, 60.0)}
#: A new target is given this long (s) to be confirmed before its frames count (issue #18).
SETTLE_S = 0.5
#: The steady targets' wingspans, px: one in each bin from 2 px up.
STEADY_WINGS = (2.5, 4.0, 7.0, 14.0, 28.0)
#: Their skies: (clouds, what is behind the target, JPEG quality).
STEADY_SKIES = (("clear", "any", None), ("clear", "any", 60), ("low", "any", None),
                ("medium", "clear", None), ("medium", "cloud", None),
                ("high", "clear", None), ("high", "cloud", None))


@dataclass(frozen=True)
class Case:
    """One rendered sequence of a suite.

    Members
    -------
    group : str
        encounter, far, steady or empty.
    name : str
        Unique within the suite, e.g. ``steady/4px/medium-clear``.
    encounter : Encounter
    clouds, target_sky : str
    frames : int
    fps, start : float
        Frame rate, and the time of the first frame in the encounter (s).
    quality : int or None
        JPEG quality of the block compression, None for none.
    """
    group: str
    name: str
    encounter: Encounter
    clouds: str
    frames: int
    fps: float
    start: float = 0.0
    target_sky: str = "any"
    quality: int = None


def steady_encounter(wing_px, camera, rng):
    """An intruder at a constant range, so of constant size (``wing_px``), flying beside the own
    aircraft and drifting slowly (0.3°/s) across the sky, somewhere in the upper view."""
    distance = camera.focal * WINGSPAN / wing_px
    half_view = math.degrees(math.atan(camera.width / 2 / camera.focal))
    azimuth = math.radians(rng.uniform(-0.6, 0.6) * half_view)
    elevation = math.radians(rng.uniform(1.5, 0.7 * math.degrees(math.atan(
        camera.height / 2 / camera.focal))))
    drift = math.radians(0.3) * distance * rng.choice([-1.0, 1.0])
    return Encounter(f"steady-{wing_px:g}px", own_velocity=(50.0, 0.0, 0.0),
                     intruder_position=(distance * math.cos(elevation) * math.cos(azimuth),
                                        distance * math.cos(elevation) * math.sin(azimuth),
                                        -300.0 - distance * math.sin(elevation)),
                     intruder_velocity=(50.0, drift * math.cos(azimuth), 0.0))


#: No target in view: it flies behind the own aircraft.
EMPTY = Encounter("empty", intruder_position=(-5000.0, 0.0, -300.0),
                  intruder_velocity=(50.0, 0.0, 0.0))


def sweep(encounter, clouds, frames):
    """The *encounter* case of a named encounter: ``frames`` from its start to about 300 m,
    whatever the closing speed."""
    return Case("encounter", f"{encounter}/{clouds}", ENCOUNTERS[encounter], clouds, frames,
                frames / 27.0)


def cases(suite, seed=0, build=DEFAULT_BUILD):
    """The rendered sequences of ``suite`` (``small`` or ``full``) and its camera
    (:func:`suite_camera`)."""
    if suite not in SUITE_CAMERAS:
        raise ValueError(f"suite must be one of {', '.join(SUITE_CAMERAS)}, not {suite!r}")
    rng = np.random.default_rng(seed)
    small = suite == "small"
    camera = suite_camera(suite, build)
    encounters = ["head-on", "crossing"] if small else sorted(ENCOUNTERS)
    levels = ["clear", "medium"] if small else ["clear", "low", "medium", "high"]
    count = 24 if small else 90
    result = [sweep(name, level, count) for name in encounters for level in levels]
    if not small:
        # Head-on from 4 km to 300 m at 10 frames/s.
        result += [Case("far", f"head-on-4km/{level}", ENCOUNTERS["head-on"], level, 370, 10.0,
                        start=-10.0) for level in levels]
    wings = (4.0, 14.0) if small else STEADY_WINGS
    skies = (("clear", "any", None), ("medium", "clear", None)) if small else STEADY_SKIES
    result += [Case("steady", f"steady/{wing:g}px/{clouds}-{behind}"
                    + (f"-q{quality}" if quality else ""), steady_encounter(wing, camera, rng),
                    clouds, 12 if small else 40, 10.0, target_sky=behind, quality=quality)
               for wing in wings for clouds, behind, quality in skies]
    empty = [("high", 1, 24)] if small else [("high", 12, 150), ("medium", 8, 150)]
    result += [Case("empty", f"empty/{level}/{n}", EMPTY, level, frames, 10.0)
               for level, sequences, frames in empty for n in range(sequences)]
    return result, camera


def suite_camera(suite, build=DEFAULT_BUILD):
    """The suite's camera, or one of the same field of view and aspect shrunk to the build's
    largest frame (even sizes)."""
    camera = SUITE_CAMERAS[suite]
    scale = min(1.0, build.max_width / camera.width, build.max_height / camera.height)
    if scale == 1.0:
        return camera
    return Camera(int(camera.width * scale) // 2 * 2, int(camera.height * scale) // 2 * 2,
                  camera.hfov, camera.mount)


def build_values(build=DEFAULT_BUILD):
    """``build`` as a unit's keyword argument: its sizes and its flat default configuration."""
    return {"sizes": build.sizes(), "config": config_values(build.config)}


def _system(values, detector=None):
    """The golden system of a build given by :func:`build_values` (None: the default build), and
    the build. ``detector``: a class whose instances have the system's ``step`` (and records'
    ``as_json``), run instead (the tests' deliberately bad detectors)."""
    build = DEFAULT_BUILD if values is None else Build(
        **values["sizes"], config=config_from_values(values["config"]))
    return (detector() if detector else System(build.config, build.max_roi)), build


def _fit(image, build):
    """``image`` shrunk by the least integer factor that fits ``build`` (area average)."""
    height, width = image.shape[:2]
    factor = max(-(-width // build.max_width), -(-height // build.max_height))
    if factor == 1:
        return image
    return cv2.resize(image, (width // factor, height // factor), interpolation=cv2.INTER_AREA)


def _bin_name(low, high):
    return f"<{high:g}" if low == 0 else (f">{low:g}" if math.isinf(high) else f"{low:g}-{high:g}")


def _summary(frames, focal=None):
    """Detection rate per wingspan bin, false alarms per frame, centroid and wingspan errors."""
    visible = [f for f in frames if f["wing_px"] is not None]
    bins = {}
    for low, high in WING_BINS:
        chosen = [f for f in visible if low <= f["wing_px"] < high]
        if chosen:
            bins[_bin_name(low, high)] = {
                "frames": len(chosen), "detection_rate": sum(f["hit"] for f in chosen) / len(chosen)}
    hits = [f for f in frames if f["hit"]]
    errors = [f["error_px"] for f in hits]
    report = {
        "frames": len(frames),
        "visible_frames": len(visible),
        "detection_rate": sum(f["hit"] for f in visible) / len(visible) if visible else None,
        "false_alarms_per_frame": sum(f["false_alarm"] for f in frames) / len(frames) if frames else None,
        "detection_rate_per_wing_px": bins,
        "centroid_rms_px": float(np.sqrt(np.mean(np.square(errors)))) if errors else None,
    }
    if focal is not None and hits:
        metres = [f["error_px"] * f["range_m"] / focal for f in hits]
        report["centroid_rms_m"] = float(np.sqrt(np.mean(np.square(metres))))
        report["wing_error_px_mean"] = float(np.mean([f["wing_error_px"] for f in hits]))
        # The mean error vector: a constant offset of the measured centre against the truth's.
        report["centroid_mean_error_px"] = [
            float(mean) for mean in np.mean([_error_vector(f) for f in hits], axis=0)]
        report["detection_range_m"] = _detection_range(visible)
    return report


def _error_vector(frame):
    """A hit's measured centre less the truth's, (x, y) px."""
    return frame["x"] - frame["truth_x"], frame["y"] - frame["truth_y"]


def _detection_range(frames, bin_m=250.0):
    """The farthest range bin (upper edge, m) whose frames are detected at least 90 %."""
    farthest = None
    for low in np.arange(0, max(f["range_m"] for f in frames) + bin_m, bin_m):
        chosen = [f for f in frames if low <= f["range_m"] < low + bin_m]
        if chosen and sum(f["hit"] for f in chosen) / len(chosen) >= 0.9:
            farthest = float(low + bin_m)
    return farthest


def case_seed(case, seed):
    """The render seed of ``case`` in a suite of ``seed``: the same frames in any list of cases."""
    return (seed << 32) + zlib.crc32(case.name.encode())


def rendered_units(suite="small", seed=0, build=DEFAULT_BUILD):
    """The suite's independent units, one per :class:`Case`, as ``build`` runs them: (case
    name, keyword arguments of :func:`render_case`, JSON-ready)."""
    suite_cases, camera = cases(suite, seed, build)
    return [(case.name, case_unit(case, camera, seed, build)) for case in suite_cases]


def case_unit(case, camera, seed, build=DEFAULT_BUILD):
    """The keyword arguments of :func:`render_case` for ``case``, JSON-ready."""
    return {"case": asdict(case), "camera": asdict(camera), "seed": seed,
            "build": build_values(build)}


def _case(spec):
    """A :class:`Case` from its ``asdict`` (tuples may have come back from JSON as lists)."""
    encounter = {key: tuple(value) if isinstance(value, list) else value
                 for key, value in spec["encounter"].items()}
    return Case(**spec | {"encounter": Encounter(**encounter)})


def render_case(case, camera, seed, build=None, crops=32, detector=None):
    """One case (``asdict`` of a :class:`Case`) rendered with the ``camera`` (``asdict`` of a
    :class:`~lanner.host.scene.Camera`), run through the golden system of ``build``
    (:func:`build_values`) or ``detector`` (:func:`_system`) and scored frame by frame:
    ``{"fps", "frames"}``. Only the first ``crops`` hits and misses keep a crop (the report's
    montages show no more)."""
    case, camera = _case(case), Camera(**camera)
    system, _ = _system(build, detector)
    threat = ThreatEstimator(CameraModel(camera.width, camera.height, camera.hfov), case.fps)
    # The sweeps' estimates are scored too (the steady and empty cases have no closing target).
    estimated = case.group in ("encounter", "far")
    frames, kept, settle_from = [], {True: 0, False: 0}, None
    for image, truth in render_sequence(case.encounter, camera, case.frames, case.fps,
                                        case.clouds, case_seed(case, seed), start=case.start,
                                        target_sky=case.target_sky, quality=case.quality):
        # The horizon row and the own ship's motion stand for what the INS reports.
        record = system.step(image, truth["horizon_row"]).as_json()
        frame = _score_rendered(record, truth, case.name.rsplit("/", 1)[0], case.clouds)
        if truth["visible"] and truth["wing_px"] >= 2 and settle_from is None:
            settle_from = truth["t"]
        frame.update(group=case.group, case=case.name, target_sky=case.target_sky, t=truth["t"],
                     background=truth["background"],
                     settled=settle_from is not None and truth["visible"]
                     and truth["t"] >= settle_from + SETTLE_S)
        if estimated:
            frame["threat"] = _score_threat(threat.step(record, ownship_of(truth)), truth)
        if truth["visible"] and kept[frame["hit"]] < crops:
            frame["crop"] = _crop(image, truth["x"], truth["y"])
            kept[frame["hit"]] += 1
        frames.append(frame)
    return {"fps": case.fps, "frames": frames}


def merge_rendered(suite, results, build=DEFAULT_BUILD):
    """The suite's report and frames from its cases' :func:`render_case` results
    ({case name: result}, in the order of :func:`rendered_units`)."""
    camera = suite_camera(suite, build)
    per_frame, summaries = [], {}
    for name, result in results.items():
        frames = result["frames"]
        for frame in frames:
            if "crop" in frame:
                frame["crop"] = np.asarray(frame["crop"], np.uint8)
        summaries[name] = _summary(frames, camera.focal)
        if frames and "threat" in frames[0]:
            summaries[name]["threat"] = _threat_summary(frames)
        per_frame += frames
    groups = {group: _summary([f for f in per_frame if f["group"] == group], camera.focal)
              for group in dict.fromkeys(f["group"] for f in per_frame)}
    return {"suite": suite,
            "camera": {"width": camera.width, "height": camera.height, "hfov": camera.hfov},
            "overall": _summary(per_frame, camera.focal), "groups": groups,
            "cases": summaries}, per_frame


def evaluate_rendered(suite="small", seed=0, build=DEFAULT_BUILD, detector=None):
    """Render the suite's cases, run the golden system of ``build`` (or ``detector``) on each,
    score every frame (here, serially)."""
    return merge_rendered(suite, {name: render_case(**kwargs, detector=detector)
                                  for name, kwargs in rendered_units(suite, seed, build)}, build)


def _score_threat(estimate, truth):
    """The estimate beside the truth of one frame."""
    p = np.subtract(truth["intruder_ned"], truth["own_ned"])
    v = np.subtract(truth["intruder_velocity_ned"], truth["own_velocity_ned"])
    tcpa, miss = closest_approach(p, v)
    return {"t": truth["t"], "range_m": truth["range_m"], "tcpa_s": tcpa, "miss_m": miss,
            "estimate": estimate}


def _threat_summary(frames):
    """Range, wingspan, CPA errors and alert timing of one encounter's estimates."""
    tracked = [f["threat"] for f in frames if f["threat"]["estimate"]["range_m"] is not None]
    last = frames[-1]["threat"]
    # The miss distance of the trajectory as flown (the last frame's straight-line CPA).
    expected = last["miss_m"] < AlertRule().miss_m
    alerts = [f["threat"] for f in frames if f["threat"]["estimate"]["alert"]]
    summary = {"tracked_frames": len(tracked), "alert_expected": expected,
               "first_alert_tcpa_s": alerts[0]["tcpa_s"] if alerts else None,
               "true_miss_m": last["miss_m"]}
    if tracked:
        def relative(key):
            return [f["estimate"][key] / f[key] - 1 for f in tracked if f[key] > 1]
        range_errors, tcpa_errors = relative("range_m"), relative("tcpa_s")

        def tcpa_error_after(seconds):
            later = [f for f in tracked if f["t"] >= tracked[0]["t"] + seconds and f["tcpa_s"] > 1]
            return later[0]["estimate"]["tcpa_s"] / later[0]["tcpa_s"] - 1 if later else None

        summary.update({
            "tcpa_error_rel_5s_after_start": tcpa_error_after(5.0),
            "tcpa_error_rel_10s_after_start": tcpa_error_after(10.0),
            "track_start_s": tracked[0]["t"],
            "range_error_rel_median": float(np.median(np.abs(range_errors))),
            "range_error_rel_last": range_errors[-1] if range_errors else None,
            "tcpa_error_rel_median": float(np.median(np.abs(tcpa_errors))) if tcpa_errors else None,
            "wingspan_error_m_last": tracked[-1]["estimate"]["wingspan_m"] - WINGSPAN,
            "miss_error_m_last": tracked[-1]["estimate"]["miss_m"] - tracked[-1]["miss_m"],
        })
    return summary


def _crop(image, x, y, half=16):
    """A small gray crop around (x, y), edge-padded, for the report's montages."""
    gray = image[..., 1] if image.ndim == 3 else image
    padded = np.pad(gray, half, mode="edge")
    x, y = int(round(x)) + half, int(round(y)) + half
    return padded[y - half:y + half, x - half:x + half]


def _tile_label(frame):
    """The two lines under a montage tile: the case, and the frame with its range."""
    range_text = f", {frame['range_m'] / 1000:.2f} km" if frame.get("range_m") is not None else ""
    return f"{frame['encounter']}/{frame['clouds']}", f"frame {frame['frame']}{range_text}"


def _montage(frames, path, columns=8, scale=4):
    """The crops of ``frames`` side by side, each labelled with its case, frame and range."""
    if not frames:
        return
    rows = -(-len(frames) // columns)
    size = frames[0]["crop"].shape[0] * scale
    band, gap = 26, 4                       # label lines under each tile, px
    tile_w, tile_h = size + gap, size + band + gap
    sheet = np.full((rows * tile_h, columns * tile_w), 255, np.uint8)
    for n, frame in enumerate(frames):
        r, c = divmod(n, columns)
        x, y = c * tile_w, r * tile_h
        sheet[y:y + size, x:x + size] = cv2.resize(frame["crop"], None, fx=scale, fy=scale,
                                                   interpolation=cv2.INTER_NEAREST)
        for line, text in enumerate(_tile_label(frame)):
            cv2.putText(sheet, text, (x + 1, y + size + 10 + 11 * line), cv2.FONT_HERSHEY_PLAIN,
                        0.75, 0, 1, cv2.LINE_AA)
    cv2.imwrite(str(path), sheet)


def _score_rendered(record, truth, encounter, clouds):
    frame = {"encounter": encounter, "clouds": clouds, "frame": truth["frame"],
             "range_m": truth["range_m"], "wing_px": truth["wing_px"] if truth["visible"] else None,
             "hit": False, "false_alarm": False, "x": record["x"], "y": record["y"],
             "truth_x": truth["x"], "truth_y": truth["y"], "status": record["status"]}
    if record["detected"]:
        if truth["visible"]:
            error = math.hypot(record["x"] - truth["x"], record["y"] - truth["y"])
            if error <= max(1.5, truth["wing_px"] / 2 + 1):
                frame.update(hit=True, error_px=error,
                             wing_error_px=record["wing_px"] - truth["wing_px"])
        frame["false_alarm"] = not frame["hit"]
    return frame


def halmstad_units(clips_dir, limit=None, frames_per_clip=None, pattern="V_AIRPLANE_*.mp4",
                   build=DEFAULT_BUILD):
    """The clips of a Halmstad folder (a path or fsspec URL) as independent units: (clip name,
    keyword arguments of :func:`halmstad_clip`)."""
    return [(clip.name, {"video": clip.video, "labels": clip.labels,
                         "frames_per_clip": frames_per_clip, "build": build_values(build)})
            for clip in halmstad_clips(clips_dir, pattern)[:limit]]


def halmstad_clip(video, labels, frames_per_clip=None, build=None, detector=None):
    """One clip through the golden system of ``build`` (:func:`build_values`) or ``detector``
    (:func:`_system`), each frame scored against its labelled boxes: ``{"fps", "frames"}``;
    :class:`~lanner.host.datasets.DatasetError` when a file is unusable."""
    boxes = read_labels(labels)
    name = video.rstrip("/").rsplit("/", 1)[-1].rsplit(".", 1)[0]
    (system, build), frames = _system(build, detector), []
    with open_clip(video) as (fps, images):
        fps = fps or 30.0           # Halmstad's rate, for a video that does not say
        for n, image in enumerate(itertools.islice(images, frames_per_clip)):
            scale = image.shape[1] / (shrunk := _fit(image, build)).shape[1]
            record = system.step(shrunk).as_json()
            if record["detected"]:
                record["x"], record["y"] = record["x"] * scale, record["y"] * scale
            inside = record["detected"] and any(
                x - 1 <= record["x"] <= x + w + 1 and y - 1 <= record["y"] <= y + h + 1
                for x, y, w, h in boxes.get(n, []))
            frames.append({"clip": name, "frame": n, "labelled": n in boxes,
                           "wing_px": 1.0 if n in boxes else None, "range_m": None,
                           "hit": bool(inside), "false_alarm": record["detected"] and not inside,
                           "status": record["status"]})
    return {"fps": fps, "frames": frames}


def merge_clips(clips, what="clips"):
    """The report and frames from clips' (or flights') results ({name: ``{"fps", "frames"}``}):
    per clip and overall, the labelled frames detected and the false alarms per frame."""
    per_frame, cases = [], {}
    for name, result in clips.items():
        cases[name] = _clip_summary(result["frames"])
        per_frame += result["frames"]
    return {what: len(clips), "overall": _clip_summary(per_frame), "cases": cases}, per_frame


def evaluate_halmstad(clips_dir, limit=None, frames_per_clip=None, build=DEFAULT_BUILD,
                      detector=None):
    """Run the AIRPLANE clips of a Halmstad folder through the golden system of ``build`` (or
    ``detector``); score against the labelled boxes (here, serially)."""
    return merge_clips({name: halmstad_clip(**kwargs, detector=detector) for name, kwargs in
                        halmstad_units(clips_dir, limit, frames_per_clip, build=build)})


def aot_units(root, downscale=1, build=DEFAULT_BUILD):
    """The flights of an AOT root (a path or fsspec URL) as independent units: (flight, keyword
    arguments of :func:`aot_flight`)."""
    return [(flight, {"root": str(root), "flight": flight, "fps": data["fps"],
                      "frames": data["frames"], "downscale": downscale,
                      "build": build_values(build)})
            for flight, data in aot_flights(root).items()]


def aot_flight(root, flight, fps, frames, downscale=1, build=None):
    """One AOT flight's frames, in frame order, through the golden system of ``build``
    (:func:`build_values`; frames still larger than it are shrunk to fit); each detection matched
    to the frame's boxes under AOT's rule (:func:`~lanner.host.metrics.aot_match`):
    ``{"fps", "frames"}``. A frame is labelled when it holds an object, a hit when one matches."""
    check_aot_frames(root, flight, frames)
    (system, build), scored = _system(build), []
    for number, image, targets in frames:
        gray = read_aot_frame(root, image)
        height, width = gray.shape
        if downscale > 1:
            gray = cv2.resize(gray, (max(1, width // downscale), max(1, height // downscale)),
                              interpolation=cv2.INTER_AREA)
        gray = _fit(gray, build)
        sx, sy = gray.shape[1] / width, gray.shape[0] / height
        record = system.step(gray).as_json()
        hits, false_alarm = aot_match(detection_box(record), [
            (left * sx, top * sy, w * sx, h * sy) for _, (left, top, w, h), _, _ in targets])
        scored.append({"flight": flight, "frame": number, "labelled": bool(targets),
                       "hit": any(hits), "false_alarm": false_alarm, "status": record["status"],
                       "x": record["x"], "y": record["y"],
                       "targets": [{"id": name, "range_m": range_m, "hit": hit}
                                   for (name, _, range_m, _), hit in zip(targets, hits)]})
    return {"fps": fps, "frames": scored}


def _clip_summary(frames):
    labelled = [f for f in frames if f["labelled"]]
    return {"frames": len(frames), "labelled_frames": len(labelled),
            "detection_rate": sum(f["hit"] for f in labelled) / len(labelled) if labelled else None,
            "false_alarms_per_frame": sum(f["false_alarm"] for f in frames) / max(len(frames), 1)}


#: Frames each AOT still is held for: one second at 10 frames/s, so that acquisition, the ROI
#: and the N-of-M confirmation all get their frames (two frames could never confirm 3 of 4).
STILL_FRAMES = 10


def evaluate_aot(aot_dir, downscale=6, build=None, detector=None):
    """False alarms on the AOT frames, downscaled, through the golden system of ``build``
    (:func:`build_values`) or ``detector`` (:func:`_system`), each held as a still for
    ``STILL_FRAMES``.

    Every detection outside the approximate box is a false alarm; ``false_alarms_per_frame``
    counts them over all the frames shown (stills × ``STILL_FRAMES``).
    """
    aot_dir = Path(aot_dir)
    approx = json.loads((aot_dir / "approx_locations_NOT_GROUND_TRUTH.json").read_text())
    results = []
    for entry in approx["frames"]:
        image = cv2.imread(str(aot_dir / entry["file"]), cv2.IMREAD_GRAYSCALE)
        if image is None:
            continue
        small = cv2.resize(image, None, fx=1 / downscale, fy=1 / downscale,
                           interpolation=cv2.INTER_AREA)
        system, fitted = _system(build, detector)
        small = _fit(small, fitted)
        scale = image.shape[1] / small.shape[1]
        box = entry.get("approx_box")
        false_alarms = in_box = 0
        for _ in range(STILL_FRAMES):
            record = system.step(small).as_json()
            if not record["detected"]:
                continue
            inside = False
            if box:
                x, y, w, h = (v / scale for v in box)
                inside = x - 2 <= record["x"] <= x + w + 2 and y - 2 <= record["y"] <= y + h + 2
            in_box += inside
            false_alarms += not inside
        results.append({"file": entry["file"], "false_alarms": false_alarms,
                        "detections_in_box": in_box})
    shown = len(results) * STILL_FRAMES
    return {"stills": len(results), "frames": shown, "frames_per_still": STILL_FRAMES,
            "downscale": downscale,
            "false_alarms_per_frame": sum(r["false_alarms"] for r in results) / max(shown, 1),
            "stills_with_false_alarms": sum(r["false_alarms"] > 0 for r in results),
            "detections_in_box": sum(r["detections_in_box"] for r in results),
            "per_still": results}


def _poisson_upper(count, frames, confidence=0.95):
    """One-sided upper confidence bound of a rate per frame from ``count`` events in ``frames``."""
    return float(chi2.ppf(confidence, 2 * count + 2) / 2 / frames)


def targets(rendered, rendered_frames, halmstad=None):
    """The goals of issue #18 beside what was reached, each with ``met``.

    A goal whose frames the suite does not hold is ``measured: false`` and ``met: null``. The
    false-alarm goal is ``met`` only when the 95 % upper bound of the rate is within it (enough
    frames to show it), missed when the rate itself is above it, and ``null`` (not shown) between.
    """
    def goal(value, limit, at_most, **details):
        # Unmeasured (the suite has no such frames) is neither met nor missed.
        met = None if value is None else bool(value <= limit if at_most else value >= limit)
        return {"value": value, "goal": limit, "at_most": at_most, "met": met,
                "measured": value is not None} | details

    def rate(frames):
        return sum(f["hit"] for f in frames) / len(frames) if frames else None

    settled = [f for f in rendered_frames if f["settled"] and f["wing_px"] >= 2]
    calm = [f for f in settled if f["clouds"] != "high"]
    per_bin = {_bin_name(low, high): rate([f for f in calm if low <= f["wing_px"] < high])
               for low, high in WING_BINS[1:]}
    measured_bins = [value for value in per_bin.values() if value is not None]
    high = [f for f in settled if f["clouds"] == "high"]
    result = {
        "detection_rate_worst_wing_bin_clear_low_medium": goal(
            min(measured_bins) if measured_bins else None, 0.95, False, per_bin=per_bin),
        "detection_rate_high_clouds": goal(rate(high), 0.80, False, frames=len(high)),
    }
    far = [f for f in rendered_frames if f["group"] == "far" and f["clouds"] == "clear"]
    hits = [f for f in far if f["hit"]]
    result["head_on_first_detection_range_m"] = goal(
        (hits[0]["range_m"] if hits else 0.0) if far else None, 3000.0, False)
    alarms = sum(f["false_alarm"] for f in rendered_frames)
    frames = len(rendered_frames)
    alarm_goal = goal(alarms / frames if frames else None, 1e-4, True, frames=frames,
                      false_alarms=alarms,
                      upper_95=_poisson_upper(alarms, frames) if frames else None)
    if alarm_goal["met"]:
        # A rate of 0 in too few frames shows nothing: the bound must be within the goal.
        alarm_goal["met"] = alarm_goal["upper_95"] <= 1e-4 or None
    result["false_alarms_per_rendered_frame"] = alarm_goal
    # The Halmstad dev clips (``halmstad``: their report, None when they were not run).
    real = halmstad["overall"] if halmstad is not None else {}
    result["real_detection_rate"] = goal(real.get("detection_rate"), 0.9, False)
    result["real_false_alarms_per_frame"] = goal(real.get("false_alarms_per_frame"), 0.01, True)
    centred = [f for f in rendered_frames
               if f["hit"] and f["clouds"] != "high" and 8 <= f["wing_px"] < 15]
    result["centroid_rms_px_wing_8_15px"] = goal(
        float(np.sqrt(np.mean(np.square([f["error_px"] for f in centred])))) if centred else None,
        0.15, True, hits=len(centred), rms_about_case_means_px=_rms_about_case_means(centred))
    result["tcpa_within_10pct_from_5s_after_first_detection"] = goal(
        _tcpa_share(far, within=0.10, after_s=5.0) if far else None, 0.90, False)
    return result


def _rms_about_case_means(frames):
    """The centroid error's RMS (px) once each case's mean error vector is taken out: what is
    left when a constant offset per case (the measured centre's place on the aircraft against
    the truth's, its body origin) is not counted. None without frames."""
    by_case = {}
    for f in frames:
        by_case.setdefault(f["case"], []).append(_error_vector(f))
    if not by_case:
        return None
    residuals = np.concatenate([errors - errors.mean(axis=0)
                                for errors in map(np.array, by_case.values())])
    return float(np.sqrt(np.mean(np.sum(np.square(residuals), axis=1))))


def _tcpa_share(frames, within, after_s):
    """The share of frames from ``after_s`` after the first detection on whose time to closest
    approach is estimated within ``within`` (relative); frames without an estimate miss. 0 when
    nothing is detected."""
    detected = [f for f in frames if f["hit"]]
    if not detected:
        return 0.0
    later = [f["threat"] for f in frames
             if f["t"] >= detected[0]["t"] + after_s and f["threat"]["tcpa_s"] > 1]
    good = [f for f in later if f["estimate"]["tcpa_s"] is not None
            and abs(f["estimate"]["tcpa_s"] / f["tcpa_s"] - 1) <= within]
    return len(good) / len(later) if later else None


def write_report(out_dir, report, rendered_frames):
    """``report.json``, PNG plots of detection rate and centroid error against range, and
    montages of crops of hits and misses."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "report.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    if not rendered_frames:
        return
    visible = [f for f in rendered_frames if "crop" in f]
    # Crops around the rendered target: hits, and visible targets that were missed.
    _montage([f for f in visible if f["hit"]][:32], out_dir / "hits.png")
    _montage([f for f in visible if not f["hit"]][:32], out_dir / "misses.png")
    # Against range: the sweeps (the steady and empty cases hold one range or none).
    rendered_frames = [f for f in rendered_frames if f["group"] in ("encounter", "far")]
    for figure, name in ((detection_figure(plt, rendered_frames), "detection_vs_range.png"),
                         (threat_figure(plt, rendered_frames), "threat_vs_time.png")):
        figure.savefig(out_dir / name, dpi=100)
        plt.close(figure)


def _cases(rendered_frames):
    """(label, frames, style) per rendered case, in order: a colour per encounter and a line
    style per cloud level, so that cases with equal curves stay visible over each other."""
    cases = sorted({(f["encounter"], f["clouds"]) for f in rendered_frames})
    encounters = sorted({encounter for encounter, _ in cases})
    for encounter, clouds in cases:
        level = CLOUDS.index(clouds) % 4
        style = {"color": f"C{encounters.index(encounter) % 10}",
                 "linestyle": ("-", "--", ":", "-.")[level], "marker": "o+x^"[level]}
        yield (f"{encounter}/{clouds}",
               [f for f in rendered_frames if (f["encounter"], f["clouds"]) == (encounter, clouds)],
               style)


def _finish(figure, title, axes):
    """A title over the figure; each axes' legend naming only the cases drawn on it."""
    figure.suptitle(title)
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    figure.tight_layout()
    return figure


def detection_figure(plt, rendered_frames):
    """Detection rate (running over 5 frames) and centroid error of hits against range."""
    figure, (rate_axes, error_axes) = plt.subplots(1, 2, figsize=(11, 4))
    for label, frames, style in _cases(rendered_frames):
        frames = sorted(frames, key=lambda f: f["range_m"])
        ranges = np.array([f["range_m"] for f in frames])
        hits = np.array([f["hit"] for f in frames], float)
        window = min(5, len(hits))
        rate_axes.plot(ranges, np.convolve(hits, np.ones(window) / window, mode="same"),
                       label=label, color=style["color"], linestyle=style["linestyle"])
        hit_frames = [f for f in frames if f["hit"]]
        if hit_frames:
            error_axes.plot([f["range_m"] for f in hit_frames],
                            [f["error_px"] for f in hit_frames], label=label, linestyle="none",
                            color=style["color"], marker=style["marker"], markersize=4)
    rate_axes.set(title="Detection rate", xlabel="range (m)",
                  ylabel="detection rate (running, 5 frames)", ylim=(-0.05, 1.05))
    error_axes.set(title="Centroid error of hits", xlabel="range (m)", ylabel="error (px)")
    return _finish(figure, "Rendered encounters: detection against range", (rate_axes, error_axes))


def threat_figure(plt, rendered_frames):
    """Range and time-to-CPA errors of the estimates over time, per case; the errors reach
    hundreds of per cent at a track's start, so the axes are linear to ±10 %, logarithmic
    beyond, and hold all of it."""
    figure, (range_axes, tcpa_axes) = plt.subplots(1, 2, figsize=(11, 4))
    for label, frames, style in _cases(rendered_frames):
        threat = [f["threat"] for f in frames if f["threat"]["estimate"]["range_m"] is not None]
        t = np.array([f["t"] for f in threat])
        range_error = [100 * (f["estimate"]["range_m"] / f["range_m"] - 1) for f in threat]
        tcpa_error = [100 * (f["estimate"]["tcpa_s"] / f["tcpa_s"] - 1) if f["tcpa_s"] > 1
                      else np.nan for f in threat]
        for axes, error in ((range_axes, range_error), (tcpa_axes, tcpa_error)):
            if np.isfinite(error).any():
                axes.plot(t, error, label=label, markersize=3, **style)
    for axes, what in ((range_axes, "Range"), (tcpa_axes, "Time to closest approach")):
        axes.set_yscale("symlog", linthresh=10)
        axes.axhline(0, color="grey", linewidth=0.5)
        axes.set(title=f"{what} error of the estimate", xlabel="time (s)", ylabel="error (%)")
    return _finish(figure, "Rendered encounters: threat estimates against the truth",
                   (range_axes, tcpa_axes))
