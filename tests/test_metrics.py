"""The field's metrics: AOT's matching, encounters, EDR and false alarms per hour, range at first
detection, detection rate against range, and bad detectors that each of them scores badly."""

import math

import pytest

from aot_fixture import flight_frames
from lanner.host.metrics import (AOT, aot_match, detection_box, encounters, extended_iou,
                                 field_figures, field_summary, track_ids)

TRUTH = flight_frames(frames=80, far=900.0, near=200.0)[1]     # 10 frames/s, 8 s


def rows_of(detector, truth=TRUTH, sequence="f1"):
    """Rows of a detector ``(frame, box, range) -> (box or None, track or None)`` on one flight,
    matched under AOT's rule."""
    rows = []
    for n, (box, range_m) in enumerate(truth):
        detection, track = detector(n, box, range_m)
        [hit], false_alarm = aot_match(detection, [box])
        rows.append({"sequence": sequence, "frame": n, "false_alarm": false_alarm,
                     "targets": [{"id": "Airplane1", "range_m": range_m, "hit": hit}],
                     "track": track})
    return rows


DETECTORS = {
    "good": lambda n, box, r: (box, 1) if n >= 2 else (None, None),
    "never": lambda n, box, r: (None, None),
    "fixed pixel": lambda n, box, r: ((4.5, 4.5, 1.0, 1.0), 1),
    "late": lambda n, box, r: (box, 1) if r < 420 else (None, None),
}


@pytest.fixture(scope="module")
def summaries():
    return {name: field_summary(rows_of(detector), {"f1": 10.0})
            for name, detector in DETECTORS.items()}


def test_a_good_detector_scores_well(summaries):
    good = summaries["good"]
    assert good["encounters"] == 1 and good["edr"] == 1.0
    assert good["false_alarms_per_frame"] == 0 and good["false_alarms_per_hour"] == 0
    assert good["first_detection_range_m"]["median"] == pytest.approx(TRUTH[2][1])
    assert all(b["detection_rate"] == 1 for b in good["detection_rate_vs_range"][:-1])
    assert good["hours"] == pytest.approx(8 / 3600)


def test_a_detector_that_never_detects_scores_badly(summaries):
    never = summaries["never"]
    assert never["edr"] == 0 and never["encounters_detected"] == 0
    assert never["first_detection_range_m"] == {"targets": 1, "detected": 0, "median": None,
                                                "per_target": [{"sequence": "f1",
                                                                "target": "Airplane1",
                                                                "range_m": None,
                                                                "max_range_m": 900.0}]}
    assert {b["detection_rate"] for b in never["detection_rate_vs_range"]} == {0.0}
    # It raises no false alarm: those metrics cannot see it; the EDR and the range metrics do.
    assert never["false_alarms_per_hour"] == 0


def test_a_detector_that_reports_a_fixed_pixel_scores_badly(summaries):
    fixed = summaries["fixed pixel"]
    assert fixed["edr"] == 0 and fixed["first_detection_range_m"]["median"] is None
    assert fixed["false_alarms_per_frame"] == 1.0 and fixed["false_alarm_tracks"] == 1
    assert fixed["false_alarms_per_hour"] == pytest.approx(3600 / 8)
    assert fixed["false_alarms_per_hour"] > AOT.far_per_hour
    assert {b["detection_rate"] for b in fixed["detection_rate_vs_range"]} == {0.0}


def test_a_detector_that_finds_the_target_only_close_in_is_too_late(summaries):
    late = summaries["late"]
    [encounter] = [e for e in late["encounter_list"] if e["valid"]]
    assert encounter["detected"] and encounter["detection_range_m"] < AOT.min_detection_range_m
    assert encounter["latency_frames"] >= AOT.fast and not encounter["counts_for_edr"]
    assert late["edr"] == 0 and late["first_detection_range_m"]["median"] < 420


def test_extended_iou_grows_small_boxes_to_100_square_pixels():
    # Both 2 x 2 boxes become 10 x 10 about their centres: overlap 6 x 10 of a 140 px² union.
    assert extended_iou((14, 10, 2, 2), (10, 10, 2, 2)) == pytest.approx(60 / 140)
    # A large ground-truth box is not extended, nor is the detection compared with it.
    assert extended_iou((0, 0, 10, 20), (5, 0, 10, 20)) == pytest.approx(100 / 300)
    # The aspect ratio is kept: a 1 x 4 box becomes 5 x 20.
    assert extended_iou((8, 8, 1, 4), (8, 8, 1, 4)) == 1.0
    # Centres (11, 12) and (8.5, 10): the 5 x 20 boxes overlap 2.5 x 18.
    assert extended_iou((10.5, 10, 1, 4), (8, 8, 1, 4)) == pytest.approx(45 / (200 - 45))


def test_matching_thresholds():
    truth = (0, 0, 20, 20)
    assert aot_match((0, 0, 20, 20), [truth]) == ([True], False)
    assert aot_match((16, 0, 20, 20), [truth]) == ([False], False)     # IoU 0.11: neither
    assert aot_match((19.5, 0, 20, 20), [truth]) == ([False], True)    # IoU 0.013: false
    assert aot_match((50, 50, 4, 4), []) == ([], True)
    assert aot_match(None, [truth]) == ([False], False)


def test_detection_box_is_centred_on_the_centroid():
    record = {"detected": True, "x": 10.0, "y": 20.0, "wing_px": 6.0,
              "silhouette": {"ymin": 3, "ymax": 5}}
    assert detection_box(record) == (7.0, 18.5, 6.0, 3)
    assert detection_box({"detected": False}) is None


def test_track_ids_follow_the_record_status():
    assert track_ids(["acquiring", "tracking", "coasting", "lost", "tracking", "tracking",
                      "acquiring", "coasting"]) == [None, 1, 1, None, 2, 2, None, 3]


def encounter_rows(frames, hits, range_m=500.0, sequence="s"):
    return [{"sequence": sequence, "frame": f, "false_alarm": False, "track": None,
             "targets": [{"id": "A", "range_m": range_m, "hit": h}]}
            for f, h in zip(frames, hits)]


@pytest.mark.parametrize("hits_in_first_window, detected", [(15, True), (14, False)])
def test_half_of_a_30_frame_window_detects(hits_in_first_window, detected):
    hits = [True] * hits_in_first_window + [False] * (40 - hits_in_first_window)
    [encounter] = encounters(encounter_rows(range(40), hits, range_m=250.0), {"s": 10.0})
    assert encounter["detected"] is detected
    if detected:
        assert encounter["latency_frames"] == 29 and encounter["counts_for_edr"]  # fast, at 250 m
        assert encounter["max_moving_rate"] == 0.5


@pytest.mark.parametrize("step, count", [(3, 1), (4, 2)])
def test_encounters_split_where_frames_are_more_than_3_apart(step, count):
    frames = [*range(30), *range(29 + step, 59 + step)]
    found = encounters(encounter_rows(frames, [False] * 60, range_m=250.0), {"s": 10.0})
    assert len(found) == count and all(e["valid"] for e in found)


def test_valid_encounters_are_long_and_come_within_330_m():
    rows = [*encounter_rows(range(29), [True] * 29, sequence="short"),
            *encounter_rows(range(40), [True] * 40, range_m=340.0, sequence="far"),
            *encounter_rows(range(40), [True] * 40, range_m=800.0, sequence="beyond"),
            *encounter_rows(range(40), [True] * 40, range_m=330.0, sequence="close")]
    fps = {name: 10.0 for name in ("short", "far", "beyond", "close")}
    found = {e["sequence"]: e["valid"] for e in encounters(rows, fps)}
    assert found == {"short": False, "far": False, "close": True}     # 800 m: in no encounter
    summary = field_summary(rows, fps)
    assert summary["encounters"] == 1 and summary["edr"] == 1.0


def test_frame_counts_scale_to_the_frame_rate():
    assert AOT.frames(30, 10.0) == 30 and AOT.frames(30, 30.0) == 90
    assert AOT.frames(3, 30.0) == 9 and AOT.frames(30, 0.9) == 3 and AOT.frames(3, 1.0) == 1
    # At 30 frames/s the window is 90 frames: 45 hits in it detect, 44 do not.
    for hits, detected in ((45, True), (44, False)):
        [encounter] = encounters(encounter_rows(range(100), [True] * hits + [False] * (100 - hits),
                                                range_m=250.0), {"s": 30.0})
        assert encounter["detected"] is detected


def test_data_without_ranges_has_encounters_but_no_edr():
    # 30 frames/s: the window is 90 frames, a valid encounter at least 90 long.
    rows = [{"sequence": "clip", "frame": n, "false_alarm": n == 130, "track": 4 if n == 130
             else None, "targets": [{"id": "box", "range_m": None, "hit": n < 60}]
             if n < 120 or 140 <= n < 200 else []}
            for n in range(200)]
    summary = field_summary(rows, {"clip": 30.0})
    assert summary["edr"] is None and summary["encounters_counting_for_edr"] is None
    assert summary["encounters"] == 1 and summary["encounters_detected"] == 1
    first, second = summary["encounter_list"]
    assert first["detected"] and first["frames"] == 120 and first["counts_for_edr"] is None
    assert not second["valid"] and not second["detected"]       # 60 frames: under 3 s
    assert summary["false_alarms_per_hour"] == pytest.approx(3600 / (200 / 30))
    assert summary["detection_rate_vs_range"] == [] and summary["first_detection_range_m"][
        "targets"] == 0


def test_false_alarms_per_hour_count_distinct_tracks():
    rows = rows_of(lambda n, box, r: ((4.5, 4.5, 1.0, 1.0), n // 20) if n % 20 < 5
                   else (None, None))
    summary = field_summary(rows, {"f1": 10.0})
    assert summary["false_alarms"] == 20 and summary["false_alarm_tracks"] == 4
    assert summary["false_alarms_per_frame"] == 0.25
    assert summary["false_alarms_per_hour"] == pytest.approx(4 / (8 / 3600))


def test_plots_have_titles_axis_labels_and_legends_for_what_they_draw(summaries):
    figures = field_figures({"good": summaries["good"], "late": summaries["late"],
                             "never": summaries["never"]})
    assert set(figures) == {"field_detection_vs_range.png", "field_first_detection.png",
                            "field_encounters.png"}
    for name, figure in figures.items():
        [axes] = figure.axes
        assert axes.get_title() and axes.get_xlabel() and axes.get_ylabel(), name
        handles, labels = axes.get_legend_handles_labels()
        assert [t.get_text() for t in axes.get_legend().get_texts()] == labels, name
        assert len(handles) == len(labels) > 0
    curves = figures["field_detection_vs_range.png"].axes[0].get_lines()
    assert [line.get_label() for line in curves] == ["good (80 frames)", "late (80 frames)",
                                                     "never (80 frames)"]
    assert "EDR: good 1.00, late 0.00, never 0.00" in \
        figures["field_encounters.png"].axes[0].get_title()
    first = figures["field_first_detection.png"].axes[0].get_legend_handles_labels()[1]
    assert first[0] == "good: 1 of 1 detected" and first[1].startswith("good: median ")
    assert not any(label.startswith("never") for label in first)   # nothing of it to draw
    for figure in figures.values():
        figure.clf()
    assert math.isclose(AOT.end_range_scale * AOT.min_detection_range_m, 330.0)
