"""``lanner eval``: the small suite's scores, report and plots; the scoring rules."""

import json

from lanner.host.cli import main
from lanner.host.evaluate import _score_rendered, _summary


def test_small_eval_writes_report_and_plots(tmp_path):
    assert main(["eval", "--suite", "small", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    rendered = report["rendered"]["overall"]
    assert rendered["frames"] == 96 and rendered["visible_frames"] > 0
    # Today's scores (detection 0.31, crossing/clear 0.54, no false alarm, centroid RMS 0.52 px,
    # the crossing's first alert 27.6 s before closest approach), with some room.
    assert rendered["detection_rate"] >= 0.25 and rendered["false_alarms_per_frame"] <= 0.01
    assert rendered["centroid_rms_px"] <= 1.0
    assert report["rendered"]["cases"]["crossing/clear"]["detection_rate"] >= 0.4
    assert set(report["rendered"]["cases"]) == {"head-on/clear", "head-on/medium",
                                                "crossing/clear", "crossing/medium"}
    goals = report["targets"]
    assert {"rendered_detection_rate_wing_2px", "centroid_rms_px_at_1km"} <= set(goals)
    for goal in goals.values():
        value = goal["value"]
        assert goal["met"] == (value is not None and (value <= goal["goal"] if goal["at_most"]
                                                      else value >= goal["goal"])), goal
    assert (tmp_path / "detection_vs_range.png").stat().st_size > 0
    assert (tmp_path / "threat_vs_time.png").stat().st_size > 0
    threat = report["rendered"]["cases"]["crossing/clear"]["threat"]
    assert threat["alert_expected"] and threat["first_alert_tcpa_s"] > 10
    assert (tmp_path / "misses.png").stat().st_size > 0 or (tmp_path / "hits.png").stat().st_size > 0


def test_scoring_rules():
    truth = {"frame": 0, "range_m": 1000.0, "visible": True, "wing_px": 4.0, "x": 100.0, "y": 50.0}
    hit = _score_rendered({"detected": True, "x": 101.5, "y": 50.5, "wing_px": 5.0}, truth, "e", "c")
    miss = _score_rendered({"detected": True, "x": 110.0, "y": 50.0, "wing_px": 5.0}, truth, "e", "c")
    none = _score_rendered({"detected": False, "x": None, "y": None, "wing_px": None}, truth, "e", "c")
    assert hit["hit"] and not hit["false_alarm"] and hit["wing_error_px"] == 1.0
    assert not miss["hit"] and miss["false_alarm"]
    assert not none["hit"] and not none["false_alarm"]
    summary = _summary([hit, miss, none], focal=1000.0)
    assert summary["detection_rate"] == 1 / 3 and summary["false_alarms_per_frame"] == 1 / 3
    assert summary["detection_rate_per_wing_px"] == {"3-5": {"frames": 3, "detection_rate": 1 / 3}}
