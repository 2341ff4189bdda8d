"""``lanner eval``: the small suite runs and writes its report and plots (no targets asserted)."""

import json
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from lanner.host.cli import main
from lanner.host.evaluate import _score_rendered, _summary, evaluate_aot

AOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "aot"


def test_small_eval_writes_report_and_plots(tmp_path):
    assert main(["eval", "--suite", "small", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    rendered = report["rendered"]
    assert rendered["overall"]["frames"] == 96 + 48 + 24 and rendered["overall"]["visible_frames"] > 0
    assert 0 <= rendered["overall"]["false_alarms_per_frame"] <= 1
    assert set(rendered["groups"]) == {"encounter", "steady", "empty"}
    assert {"head-on/clear", "crossing/medium", "steady/4px/clear-any", "steady/14px/medium-clear",
            "empty/high/0"} <= set(rendered["cases"])
    goals = report["targets"]
    assert {"detection_rate_worst_wing_bin_clear_low_medium", "centroid_rms_px_wing_8_15px",
            "false_alarms_per_rendered_frame"} <= set(goals)
    # The small suite renders no steady target in high clouds and no far head-on: those goals
    # are not measured, neither met nor missed.
    for name in ("detection_rate_high_clouds", "head_on_first_detection_range_m",
                 "tcpa_within_10pct_from_5s_after_first_detection"):
        assert goals[name]["measured"] is False and goals[name]["met"] is None, name
    assert goals["detection_rate_worst_wing_bin_clear_low_medium"]["measured"]
    # 168 frames cannot show 1e-4 false alarms per frame, whatever the detector does.
    assert goals["false_alarms_per_rendered_frame"]["met"] in (None, False)
    assert (tmp_path / "detection_vs_range.png").stat().st_size > 0
    assert (tmp_path / "threat_vs_time.png").stat().st_size > 0
    threat = rendered["cases"]["crossing/clear"]["threat"]
    assert threat["alert_expected"] and {"tracked_frames", "first_alert_tcpa_s"} <= set(threat)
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


def _aot_folder(tmp_path, box):
    """One AOT-like still: a dark aircraft-sized blob on a flat sky, and its approximate box."""
    frame = np.full((240, 320), 150, np.uint8)
    frame[100:103, 200:206] = 80
    cv2.imwrite(str(tmp_path / "still.png"), frame)
    (tmp_path / "approx_locations_NOT_GROUND_TRUTH.json").write_text(json.dumps(
        {"frames": [{"file": "still.png", "approx_box": box}]}))
    return tmp_path


def test_aot_stills_are_held_long_enough_to_confirm(tmp_path):
    # Two frames of a still could never confirm 3 of 4, so any detector read 0 false alarms.
    elsewhere = evaluate_aot(_aot_folder(tmp_path, [10, 10, 20, 20]), downscale=1)
    assert elsewhere["false_alarms_per_frame"] > 0.5 and elsewhere["stills_with_false_alarms"] == 1
    around = evaluate_aot(_aot_folder(tmp_path, [195, 95, 16, 12]), downscale=1)
    assert around["false_alarms_per_frame"] == 0 and around["detections_in_box"] > 5


class _Stuck:
    """A deliberately bad detector: always reports the image centre, confirmed."""

    def step(self, image, horizon=None):
        height, width = np.asarray(image).shape[:2]
        return SimpleNamespace(as_json=lambda: {"detected": True, "x": width / 2, "y": height / 2,
                                                "wing_px": 5.0, "status": "tracking"})


@pytest.mark.skipif(not AOT.is_dir(), reason="no ../shared real data beside the checkout")
def test_a_bad_detector_scores_badly_on_aot():
    assert evaluate_aot(AOT, detector=_Stuck)["false_alarms_per_frame"] >= 0.9
