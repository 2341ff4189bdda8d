"""The field's metrics beside lanner's: AOT's encounter detection rate (EDR) and false alarms per
hour, false alarms per frame, the range at first confirmed detection, detection rate against range.

AOT's rules are those of its own evaluation code, ``airborne_metrics`` (Amazon, 2020), shipped in
the challenge's starter kit under ``core/metrics/airborne_metrics/`` (``docs/eval.md`` cites it):

* **Match** (``match_groundtruth_results.py``): a detection matches a ground-truth box when their
  *extended* IoU is at least 0.2; it is a false detection when its IoU with every box of its frame
  is below 0.02 (in between it is neither). Extended: a ground-truth box under 100 px² is grown to
  100 px² about its centre, keeping its aspect ratio, and so is a detection compared with it that
  is under 100 px² too. A detection's box is centred on its x, y.
* **Encounters** (``calculate_encounters.py``): the frames in which one object is a planned
  intruder (its range is known) at 700 m or nearer, split where consecutive frames are more than
  3 apart; valid when it has at least 30 frames and comes within 1.1 × 300 m.
* **Detected** (``calculate_airborne_metrics.py``): the object is matched in at least half of a
  moving window of 30 of the encounter's frames; the detection range is the range at the frame
  where that first holds, the latency that frame's distance from the encounter's first. It
  counts for the EDR (AOT's ``detected_before_300``) when detected at 300 m or farther, or with a
  latency under 30 frames. EDR = encounters that count / valid encounters.
* **False alarms per hour** (AOT's strict FAR): distinct tracks with at least one false detection,
  per hour. AOT takes every flight as 2 minutes; here the hours are each sequence's frames over
  its frame rate. **False alarms per frame** (AOT's FPPI): false detections over frames.

AOT's frame counts are at its 10 frames/s; on data at another rate they are scaled to the same
seconds (:meth:`Rule.frames`). Data without ranges (Halmstad) get encounters from their labelled
frames alone and no EDR; the moving-window test still tells whether each was detected.

The per-frame rows these functions take are dicts: ``sequence`` (a clip, flight or rendered case),
``frame``, ``targets`` (a list of ``{"id", "range_m" (None when unknown), "hit"}``),
``false_alarm`` and ``track`` (the detector's track at that frame, None when it has none).
"""

import math
from collections import Counter
from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = ["Rule", "AOT", "extended_iou", "aot_match", "detection_box", "track_ids",
           "encounters", "field_summary", "field_figures", "write_field_plots"]


class Rule(NamedTuple):
    """AOT's constants (its defaults), with the frame rate its frame counts are for.

    Members
    -------
    max_range_m : an encounter holds the frames at this range or nearer.
    min_detection_range_m, end_range_scale : a valid encounter comes within their product; it
        counts for the EDR when detected at ``min_detection_range_m`` or farther.
    max_gap, min_length, window, fast : frames (at ``fps``): the largest step between an
        encounter's consecutive frames, its fewest frames, the moving window, the latency under
        which a detection counts whatever its range.
    min_rate : the moving window's fraction of matched frames that detects.
    min_area, match_iou, no_match_iou : the matching rule's box area (px²) and IoU thresholds.
    far_per_hour : AOT's working point, false alarms per hour.
    """
    max_range_m: float = 700.0
    min_detection_range_m: float = 300.0
    end_range_scale: float = 1.1
    max_gap: int = 3
    min_length: int = 30
    window: int = 30
    fast: int = 30
    min_rate: float = 0.5
    min_area: float = 100.0
    match_iou: float = 0.2
    no_match_iou: float = 0.02
    far_per_hour: float = 0.5
    fps: float = 10.0

    def frames(self, count, fps):
        """``count`` frames at the rule's rate as frames at ``fps`` (at least one)."""
        return max(1, round(count * fps / self.fps))


AOT = Rule()


def _extend(box, area):
    left, top, width, height = box
    if width <= 0 or height <= 0 or width * height >= area:
        return box
    new_width = math.sqrt(area * width / height)
    new_height = area / new_width
    return (left - (new_width - width) / 2, top - (new_height - height) / 2, new_width, new_height)


def _iou(a, b):
    width = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    height = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    inter = max(width, 0.0) * max(height, 0.0)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 1e-12 else 0.0


def extended_iou(detection, truth, min_area=AOT.min_area):
    """AOT's extended IoU of two boxes ``(left, top, width, height)``."""
    if truth[2] * truth[3] >= min_area or truth[2] * truth[3] <= 0:
        return _iou(detection, truth)
    return _iou(_extend(detection, min_area), _extend(truth, min_area))


def aot_match(detection, truths, rule=AOT):
    """Which ground-truth boxes a detection box matches, and whether it is a false detection."""
    if detection is None:
        return [False] * len(truths), False
    ious = [extended_iou(detection, truth, rule.min_area) for truth in truths]
    return [iou >= rule.match_iou for iou in ious], all(iou < rule.no_match_iou for iou in ious)


def detection_box(record):
    """A record's detection as a box ``(left, top, width, height)`` centred on its centroid:
    the silhouette's bounding box size; None without a detection."""
    if not record["detected"]:
        return None
    silhouette = record["silhouette"]
    width = record["wing_px"]
    height = silhouette["ymax"] - silhouette["ymin"] + 1
    return (record["x"] - width / 2, record["y"] - height / 2, width, height)


def track_ids(statuses):
    """Each frame's track number from a sequence of record statuses (None without a track): a
    new track starts at a frame that is tracking or coasting after one that was neither."""
    ids, current, count = [], None, 0
    for status in statuses:
        if status in ("tracking", "coasting"):
            if current is None:
                count += 1
                current = count
        else:
            current = None
        ids.append(current)
    return ids


def _ranged(rows):
    return any(t["range_m"] is not None for row in rows for t in row["targets"])


def _encounter(sequence, target, frames, rule, fps, ranged):
    """One encounter's record: ``frames`` are its (frame, range, hit) in frame order."""
    window, fast = rule.frames(rule.window, fps), rule.frames(rule.fast, fps)
    ranges = [r for _, r, _ in frames]
    hits = np.cumsum([0] + [bool(h) for _, _, h in frames])
    rates = [(hits[end + 1] - hits[end + 1 - window]) / window
             for end in range(window - 1, len(frames))]
    first = next((n + window - 1 for n, rate in enumerate(rates) if rate >= rule.min_rate), None)
    near = min(ranges) if ranged else None
    valid = len(frames) >= rule.frames(rule.min_length, fps) and (
        not ranged or near <= rule.end_range_scale * rule.min_detection_range_m)
    detected = first is not None
    detection_range = ranges[first] if detected and ranged else None
    latency = frames[first][0] - frames[0][0] if detected else None
    in_time = None if not ranged else bool(detected and (
        detection_range >= rule.min_detection_range_m or latency < fast))
    return {"sequence": sequence, "target": target, "first_frame": frames[0][0],
            "last_frame": frames[-1][0], "frames": len(frames), "valid": bool(valid),
            "min_range_m": near, "max_range_m": max(ranges) if ranged else None,
            "max_moving_rate": float(max(rates)) if rates else None, "detected": detected,
            "detection_range_m": detection_range, "latency_frames": latency,
            "counts_for_edr": in_time}


def encounters(rows, fps, rule=AOT):
    """Every encounter of the rows (valid or not), in order of first appearance.

    ``fps`` maps each sequence to its frame rate. An encounter is one target's: AOT's code splits
    its frame list where the frame number steps back or jumps, which separates targets too.
    """
    ranged = _ranged(rows)
    frames = {}
    for row in rows:
        for target in row["targets"]:
            if ranged and (target["range_m"] is None or target["range_m"] > rule.max_range_m):
                continue
            frames.setdefault((row["sequence"], target["id"]), []).append(
                (row["frame"], target["range_m"], target["hit"]))
    found = []
    for (sequence, target), seen in frames.items():
        seen.sort(key=lambda item: item[0])
        gap, start = rule.frames(rule.max_gap, fps[sequence]), 0
        for n in range(1, len(seen) + 1):
            if n == len(seen) or seen[n][0] - seen[n - 1][0] > gap:
                found.append(_encounter(sequence, target, seen[start:n], rule,
                                        fps[sequence], ranged))
                start = n
    return found


def _first_detections(rows):
    """Per ranged target: the range at its first hit (None when never hit)."""
    first = {}
    for row in sorted(rows, key=lambda row: (row["sequence"], row["frame"])):
        for target in row["targets"]:
            if target["range_m"] is None:
                continue
            key = (row["sequence"], target["id"])
            entry = first.setdefault(key, {"sequence": key[0], "target": key[1],
                                           "range_m": None, "max_range_m": 0.0})
            entry["max_range_m"] = max(entry["max_range_m"], target["range_m"])
            if target["hit"] and entry["range_m"] is None:
                entry["range_m"] = target["range_m"]
    return list(first.values())


def _by_range(rows, bin_m):
    counts = {}
    for row in rows:
        for target in row["targets"]:
            if target["range_m"] is not None:
                seen = counts.setdefault(int(target["range_m"] // bin_m), [0, 0])
                seen[0] += 1
                seen[1] += bool(target["hit"])
    return [{"range_m": [k * bin_m, (k + 1) * bin_m], "frames": n, "detection_rate": hit / n}
            for k, (n, hit) in sorted(counts.items())]


def field_summary(rows, fps, rule=AOT, bin_m=250.0):
    """The field's metrics of one data set's rows (``fps``: each sequence's frame rate)."""
    frames = Counter(row["sequence"] for row in rows)
    hours = sum(count / fps[sequence] / 3600 for sequence, count in frames.items())
    false = [row for row in rows if row["false_alarm"]]
    tracks = {(row["sequence"], row["track"]) if row["track"] is not None
              else (row["sequence"], "frame", row["frame"]) for row in false}
    found = encounters(rows, fps, rule)
    valid = [e for e in found if e["valid"]]
    ranged = _ranged(rows)
    counted = sum(bool(e["counts_for_edr"]) for e in valid) if ranged else None
    firsts = _first_detections(rows)
    reached = [f["range_m"] for f in firsts if f["range_m"] is not None]
    return {
        "frames": len(rows),
        "hours": hours,
        "false_alarms": len(false),
        "false_alarms_per_frame": len(false) / len(rows) if rows else None,
        "false_alarm_tracks": len(tracks),
        "false_alarms_per_hour": len(tracks) / hours if hours else None,
        "far_per_hour_goal": rule.far_per_hour,
        "encounters": len(valid),
        "encounters_detected": sum(e["detected"] for e in valid),
        "encounters_counting_for_edr": counted,
        "edr": counted / len(valid) if ranged and valid else None,
        "encounter_list": found,
        "first_detection_range_m": {
            "targets": len(firsts), "detected": len(reached),
            "median": float(np.median(reached)) if reached else None,
            "per_target": firsts},
        "detection_rate_vs_range": _by_range(rows, bin_m),
    }


def field_figures(field):
    """The field's plots of ``field`` ({data set: :func:`field_summary`}) as Matplotlib figures,
    by file name; data sets without ranges have nothing to draw and are left out."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = {}
    ranged = {name: s for name, s in field.items() if s["detection_rate_vs_range"]}
    if not ranged:
        return figures
    figure, axes = plt.subplots(figsize=(7, 4))
    for name, summary in ranged.items():
        bins = summary["detection_rate_vs_range"]
        axes.plot([sum(b["range_m"]) / 2 for b in bins], [b["detection_rate"] for b in bins],
                  "o-", label=f"{name} ({sum(b['frames'] for b in bins)} frames)")
    width = ranged[next(iter(ranged))]["detection_rate_vs_range"][0]["range_m"]
    axes.set(title=f"Detection rate against range (bins of {width[1] - width[0]:g} m)",
             xlabel="range to the target (m)", ylabel="fraction of its frames detected",
             ylim=(-0.05, 1.05))
    axes.legend(fontsize=8)
    figure.tight_layout()
    figures["field_detection_vs_range.png"] = figure

    figure, axes = plt.subplots(figsize=(7, 4))
    for name, summary in ranged.items():
        first = summary["first_detection_range_m"]
        reached = [f["range_m"] for f in first["per_target"] if f["range_m"] is not None]
        if not reached:
            continue
        drawn = axes.hist(reached, bins=np.arange(0, max(reached) + 250, 250), histtype="step",
                          label=f"{name}: {len(reached)} of {first['targets']} detected")[2]
        axes.axvline(first["median"], linestyle="--", color=drawn[0].get_edgecolor(),
                     label=f"{name}: median {first['median']:.0f} m")
    axes.set(title="Range at first confirmed detection", xlabel="range (m)",
             ylabel="targets (encounters)")
    if axes.get_legend_handles_labels()[1]:
        axes.legend(fontsize=8)
    figure.tight_layout()
    figures["field_first_detection.png"] = figure

    valid = [(name, e) for name, s in ranged.items() for e in s["encounter_list"] if e["valid"]]
    if valid:
        figure, axes = plt.subplots(figsize=(7, max(3.0, 0.25 * len(valid) + 2.0)))
        for row, (name, e) in enumerate(valid):
            axes.plot([e["min_range_m"], e["max_range_m"]], [row, row], color="0.6", lw=3,
                      label="the encounter's ranges" if row == 0 else None)
        counted = [(e["detection_range_m"], row) for row, (_, e) in enumerate(valid)
                   if e["counts_for_edr"]]
        late = [(e["detection_range_m"], row) for row, (_, e) in enumerate(valid)
                if e["detected"] and not e["counts_for_edr"]]
        for points, style, label in ((counted, "go", "detected in time (counts for the EDR)"),
                                     (late, "rx", "detected too late")):
            if points:
                axes.plot(*zip(*points), style, label=label)
        axes.axvline(AOT.min_detection_range_m, color="k", linestyle=":",
                     label=f"{AOT.min_detection_range_m:g} m, the range to detect by")
        axes.set_yticks(range(len(valid)),
                        [f"{name}: {e['sequence']} {e['target']}" for name, e in valid],
                        fontsize=6)
        edr = ", ".join(f"{name} {s['edr']:.2f}" for name, s in ranged.items()
                        if s["edr"] is not None)
        axes.set(title=f"Encounters under AOT's rule\nEDR: {edr}", xlabel="range (m)",
                 ylabel="encounter")
        axes.legend(fontsize=7)
        figure.tight_layout()
        figures["field_encounters.png"] = figure
    return figures


def write_field_plots(out_dir, field):
    """Write :func:`field_figures` into ``out_dir``; return the file names."""
    import matplotlib.pyplot as plt

    figures = field_figures(field)
    for name, figure in figures.items():
        figure.savefig(Path(out_dir) / name, dpi=100)
        plt.close(figure)
    return list(figures)
