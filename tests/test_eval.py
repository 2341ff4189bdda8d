"""``lanner eval``: its report and plots, the same from a cluster as from a serial run (with a
worker killed on the way), real data in its users' layouts, bad input, resume."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from aot_fixture import crossing_flight, shared_aot_root, write_aot
from lanner.host.cli import main
from lanner.golden.system import System
from lanner.host.engine import Engine
from lanner.host.evaluate import (SUITE_CAMERAS, Case, EMPTY, _rms_about_case_means,
                                  _score_rendered, _summary, case_unit, evaluate_aot,
                                  evaluate_halmstad, merge_rendered, render_case,
                                  steady_encounter, sweep, targets)
from synthetic import halmstad_clip


def kill_a_busy_worker(client, killed, timeout_s=300):
    """SIGKILL the process of the first worker seen running a unit (the test started it)."""
    pids = client.run(os.getpid)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not killed:
        busy = [worker for worker, keys in client.processing().items() if keys]
        if busy:
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(busy[0])
        time.sleep(0.05)


def test_small_eval_on_a_cluster_that_loses_a_worker_equals_the_serial_run(tmp_path):
    serial, remote = tmp_path / "serial", tmp_path / "cluster"
    assert main(["eval", "--suite", "small", "--workers", "0", "--out", str(serial)]) == 0
    with Engine(workers=2) as cluster:
        killed = []
        killer = threading.Thread(target=kill_a_busy_worker, args=(cluster.client, killed))
        killer.start()
        try:
            assert main(["eval", "--suite", "small", "--cluster",
                         cluster.client.scheduler.address, "--out", str(remote)]) == 0
        finally:
            killed.append("stop")
            killer.join()
    assert killed[0] != "stop", "no worker was killed during the run"
    assert (remote / "report.json").read_bytes() == (serial / "report.json").read_bytes()
    for plot in ("detection_vs_range.png", "field_detection_vs_range.png"):
        assert (remote / plot).read_bytes() == (serial / plot).read_bytes()

    report = json.loads((serial / "report.json").read_text())
    assert report["failed_units"] == {}
    rendered = report["rendered"]
    overall = rendered["overall"]
    assert overall["frames"] == 96 + 48 + 24 and overall["visible_frames"] > 0
    # Today's scores (detection 0.14, crossing/clear 0.46, steady 14 px in clear sky 0.75, false
    # alarms 0.125 a frame, nearly all in crossing/medium, centroid RMS 0.49 px, the crossing's
    # first alert 25.4 s before closest approach), with some room.
    assert overall["detection_rate"] >= 0.1 and overall["false_alarms_per_frame"] <= 0.2
    assert overall["centroid_rms_px"] <= 1.0
    assert rendered["cases"]["crossing/clear"]["detection_rate"] >= 0.35
    assert rendered["cases"]["steady/14px/clear-any"]["detection_rate"] >= 0.5
    assert set(rendered["groups"]) == {"encounter", "steady", "empty"}
    assert {"head-on/clear", "crossing/medium", "steady/4px/clear-any", "steady/14px/medium-clear",
            "empty/high/0"} <= set(rendered["cases"])
    goals = report["targets"]
    assert {"detection_rate_worst_wing_bin_clear_low_medium", "detection_rate_high_clouds",
            "head_on_first_detection_range_m", "false_alarms_per_rendered_frame",
            "real_detection_rate", "real_false_alarms_per_frame", "centroid_rms_px_wing_8_15px",
            "tcpa_within_10pct_from_5s_after_first_detection"} == set(goals)
    # The small suite renders no steady target in high clouds and no far head-on: those goals
    # are not measured, neither met nor missed.
    for name in ("detection_rate_high_clouds", "head_on_first_detection_range_m",
                 "tcpa_within_10pct_from_5s_after_first_detection"):
        assert goals[name]["measured"] is False and goals[name]["met"] is None, name
    assert goals["detection_rate_worst_wing_bin_clear_low_medium"]["measured"]
    centroid = goals["centroid_rms_px_wing_8_15px"]
    assert 0 < centroid["rms_about_case_means_px"] <= centroid["value"]
    for name, goal in goals.items():
        value = goal["value"]
        if goal["measured"]:
            assert goal["met"] == (value <= goal["goal"] if goal["at_most"]
                                   else value >= goal["goal"]), name
    # 168 frames cannot show 1e-4 false alarms per frame, whatever the detector does.
    assert goals["false_alarms_per_rendered_frame"]["met"] in (None, False)
    for plot in ("detection_vs_range.png", "threat_vs_time.png", "field_detection_vs_range.png",
                 "field_first_detection.png"):
        assert (serial / plot).stat().st_size > 0
    threat = rendered["cases"]["crossing/clear"]["threat"]
    assert threat["alert_expected"] and threat["first_alert_tcpa_s"] > 10
    assert "tracked_frames" in threat
    assert (serial / "misses.png").stat().st_size > 0 or (serial / "hits.png").stat().st_size > 0
    field = report["field"]["rendered"]
    assert {"edr", "false_alarms_per_hour", "false_alarms_per_frame", "first_detection_range_m",
            "detection_rate_vs_range", "encounter_list"} <= set(field)
    # Every case with a target in view is one target: 4 sweeps and 4 steady targets.
    assert field["frames"] == 168 and field["first_detection_range_m"]["targets"] == 8
    assert sorted((serial / "units" / "rendered").rglob("*.json")) != []


@pytest.fixture(scope="module")
def real_layouts(tmp_path_factory):
    """A Halmstad folder of two clips and an AOT root of two flights, made here."""
    root = tmp_path_factory.mktemp("layouts")
    (root / "halmstad").mkdir()
    for n in range(2):
        halmstad_clip(root / "halmstad", f"V_AIRPLANE_9{n}", seed=n)
    write_aot(root / "aot", {f"flight{n}": crossing_flight(f"flight{n}", seed=n) for n in range(2)})
    return root


def test_real_layouts_on_the_local_cluster_equal_the_serial_run(real_layouts, tmp_path, capsys):
    args = ["eval", "--no-render", "--halmstad", str(real_layouts / "halmstad"),
            "--aot", f"file://{real_layouts / 'aot'}"]
    assert main([*args, "--workers", "0", "--out", str(tmp_path / "serial")]) == 0
    # As a user runs it: a cluster of its own, and nothing of Dask's on stderr.
    engine = subprocess.run([sys.executable, "-m", "lanner.host.cli", *args,
                             "--out", str(tmp_path / "engine")], capture_output=True, text=True)
    assert engine.returncode == 0 and len(engine.stderr.splitlines()) == 1, engine.stderr
    assert engine.stderr.startswith("lanner eval: aot EDR 1.00")
    # Without renders the real data's figures are the line's news, not "no unit finished".
    assert ("; halmstad 80 labelled frames, detection rate 0.900, false alarms per frame 0.0000; "
            "aot 120 labelled frames, detection rate 0.933, false alarms per frame 0.0000; "
            "report in ") in engine.stderr
    report = (tmp_path / "serial" / "report.json").read_text()
    assert (tmp_path / "engine" / "report.json").read_text() == report
    report = json.loads(report)
    assert set(report) == {"board", "build", "halmstad", "aot", "field", "failed_units"}
    assert report["halmstad"]["clips"] == 2 and report["aot"]["flights"] == 2
    assert report["halmstad"]["overall"]["detection_rate"] > 0.8
    aot = report["field"]["aot"]
    # The golden system finds the synthetic crossing aircraft: both encounters, no false alarm.
    assert aot["encounters"] == 2 and aot["edr"] == 1.0 and aot["false_alarms_per_hour"] == 0
    assert aot["first_detection_range_m"]["median"] > 900
    assert report["field"]["halmstad"]["edr"] is None
    assert (tmp_path / "serial" / "field_encounters.png").stat().st_size > 0
    assert "aot EDR 1.00 at 0.0 false alarms per hour" in capsys.readouterr().err


def test_bad_input_is_one_line_per_unit_and_the_rest_goes_on(real_layouts, tmp_path, capsys,
                                                             monkeypatch):
    halmstad, aot = tmp_path / "halmstad", tmp_path / "aot"
    halmstad.mkdir()
    halmstad_clip(halmstad, "V_AIRPLANE_1", frames=8)
    halmstad_clip(halmstad, "V_AIRPLANE_2", frames=8)
    (halmstad / "V_AIRPLANE_2.mp4").write_bytes(b"\0not a video" * 50)
    halmstad_clip(halmstad, "V_AIRPLANE_3", frames=8)
    (halmstad / "V_AIRPLANE_3_LABELS.csv").write_text("frame,label,x,y,width,height\n"
                                                      "0,AIRPLANE,1,2,3\n")
    write_aot(aot, {"good": crossing_flight("good", frames=8),
                    "gappy": crossing_flight("gappy", frames=8)})
    (aot / "Images" / "gappy" / "1550000000200000000gappy.png").unlink()
    monkeypatch.setattr("sys.stderr.isatty", lambda: True)
    code = main(["eval", "--no-render", "--workers", "0", "--halmstad", str(halmstad),
                 "--aot", str(aot), "--out", str(tmp_path / "out")])
    assert code == 1
    err = capsys.readouterr().err
    assert "\r[##############################] 5/5 units\n" in err
    lines = err.split("\n")[1:-1]          # after the bar's line
    assert lines[:3] == [
        "lanner eval: halmstad/V_AIRPLANE_2: V_AIRPLANE_2.mp4: not a readable video or image",
        "lanner eval: halmstad/V_AIRPLANE_3: V_AIRPLANE_3_LABELS.csv: line 2: frame must be an "
        "integer and x, y, width, height numbers, not 0,1,2,3,None",
        "lanner eval: aot/gappy: ImageSets/groundtruth.json names 1 of the flight's 8 frames "
        "that are not there (first: Images/gappy/1550000000200000000gappy.png)"]
    assert lines[3].endswith(f"; 3 of 5 units failed; report in {tmp_path / 'out' / 'report.json'}")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert list(report["failed_units"]) == ["halmstad/V_AIRPLANE_2", "halmstad/V_AIRPLANE_3",
                                            "aot/gappy"]
    assert list(report["halmstad"]["cases"]) == ["V_AIRPLANE_1"]
    assert list(report["aot"]["cases"]) == ["good"]


def test_ctrl_c_stops_the_cluster_with_one_line(tmp_path):
    """Ctrl-C reaches the whole process group: lanner says so in one line, its workers say
    nothing, and no process is left behind."""
    out = tmp_path / "out"
    # As from a terminal: SIGINT at its default (a test runner's worker may ignore it, and an
    # ignored SIGINT is inherited).
    run = subprocess.Popen([sys.executable, "-m", "lanner.host.cli", "eval", "--out", str(out)],
                           stderr=subprocess.PIPE, text=True, start_new_session=True,
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 300
    while not (out / "units").exists() and run.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)            # until the first unit is done: three more are to come
    os.killpg(run.pid, signal.SIGINT)
    _, err = run.communicate(timeout=120)
    assert run.returncode == 130 and err == "lanner eval: interrupted (SIGINT)\n"
    deadline = time.monotonic() + 30        # the workers' resource tracker ends on its own
    while process_group(run.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert process_group(run.pid) == []


def process_group(pgid):
    import psutil

    members = []
    for process in psutil.process_iter():
        try:
            if os.getpgid(process.pid) == pgid:
                members.append(process.pid)
        except ProcessLookupError:
            pass
    return members


def test_resume_keeps_finished_units_and_runs_the_others(tmp_path):
    out = tmp_path / "out"
    write_aot(tmp_path / "aot", {f"flight{n}": crossing_flight(f"flight{n}", frames=8, seed=n)
                                 for n in range(2)})
    args = ["eval", "--no-render", "--workers", "0", "--aot", str(tmp_path / "aot"),
            "--out", str(out)]
    assert main(args) == 0
    first = (out / "report.json").read_bytes()
    kept, redone = out / "units" / "aot" / "flight0.json", out / "units" / "aot" / "flight1.json"
    os.utime(kept, (1_000_000_000, 1_000_000_000))
    redone.unlink()
    assert main([*args, "--resume"]) == 0
    assert (out / "report.json").read_bytes() == first
    assert kept.stat().st_mtime == 1_000_000_000 and redone.exists()
    # Other arguments are other units: nothing is kept from the run before.
    assert main([*args, "--downscale", "2", "--resume"]) == 0
    assert kept.stat().st_mtime != 1_000_000_000


def test_shared_aot_frames_as_an_aot_layout_smoke(aot_frames, tmp_path):
    root = shared_aot_root(tmp_path / "aot", aot_frames)
    assert main(["eval", "--no-render", "--workers", "0", "--aot", str(root), "--downscale", "6",
                 "--out", str(tmp_path / "out")]) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["aot"]["flights"] == 10 and report["aot"]["overall"]["frames"] == 10
    assert report["field"]["aot"]["edr"] is None          # no range: no planned intruders


@pytest.mark.parametrize("args, message", [
    (["--cluster", "tcp://127.0.0.1:9"],
     "cannot reach the Dask cluster at tcp://127.0.0.1:9: OSError: Timed out trying to connect"),
    (["--cluster", "nowhere:port"], "cannot reach the Dask cluster at nowhere:port: ValueError"),
    (["--aot", "memory://lanner-eval-fixture"],
     "memory://lanner-eval-fixture: memory:// data is held by this process alone; run it with "
     "--workers 0"),
    (["--aot", "/nonexistent/aot"],
     "/nonexistent/aot/ImageSets/groundtruth.json: no such ground truth file"),
])
def test_eval_that_cannot_start_is_one_line_and_exit_2(real_layouts, tmp_path, capsys, args,
                                                       message):
    import fsspec
    write_aot("memory://lanner-eval-fixture", {"f": crossing_flight("f", frames=2)})
    if "--aot" not in args:
        args = [*args, "--aot", str(real_layouts / "aot")]
    try:
        assert main(["eval", "--no-render", *args, "--out", str(tmp_path)]) == 2
    finally:
        fsspec.filesystem("memory").rm("/lanner-eval-fixture", recursive=True)
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith(f"lanner eval: error: {message}")


def test_scoring_rules():
    truth = {"frame": 0, "range_m": 1000.0, "visible": True, "wing_px": 4.0, "x": 100.0, "y": 50.0}
    hit = _score_rendered({"detected": True, "x": 101.5, "y": 50.5, "wing_px": 5.0,
                           "status": "tracking"}, truth, "e", "c")
    miss = _score_rendered({"detected": True, "x": 110.0, "y": 50.0, "wing_px": 5.0,
                            "status": "tracking"}, truth, "e", "c")
    none = _score_rendered({"detected": False, "x": None, "y": None, "wing_px": None,
                            "status": "acquiring"}, truth, "e", "c")
    assert hit["hit"] and not hit["false_alarm"] and hit["wing_error_px"] == 1.0
    assert not miss["hit"] and miss["false_alarm"]
    assert not none["hit"] and not none["false_alarm"]
    summary = _summary([hit, miss, none], focal=1000.0)
    assert summary["detection_rate"] == 1 / 3 and summary["false_alarms_per_frame"] == 1 / 3
    assert summary["detection_rate_per_wing_px"] == {"3-5": {"frames": 3, "detection_rate": 1 / 3}}
    assert summary["centroid_mean_error_px"] == [1.5, 0.5]


def test_the_centroid_s_rms_about_each_case_s_mean_leaves_out_constant_offsets_only():
    def frames(case, offsets):
        return [{"case": case, "x": 10.0 + dx, "y": 20.0 + dy, "truth_x": 10.0, "truth_y": 20.0}
                for dx, dy in offsets]
    # Offset by a constant per case: all of its error is that offset, none is left about it.
    offset = frames("a", [(0.3, -0.4)] * 5) + frames("b", [(-0.5, 0.0)] * 3)
    assert _rms_about_case_means(offset) == pytest.approx(0, abs=1e-12)
    # Scatter stays: +-0.2 px in x about a mean of 0.1.
    scatter = frames("a", [(0.3, 0.0), (-0.1, 0.0)] * 4)
    assert _rms_about_case_means(scatter) == pytest.approx(0.2)
    assert _rms_about_case_means([]) is None


def rendered_case(encounter, clouds, errors, hit=True):
    """Frames of one rendered case whose estimates are off by ``errors`` (fractions; None: no
    track in that frame)."""
    frames = []
    for n, error in enumerate(errors):
        truth = {"t": n * 0.5, "range_m": 2000.0 - 50 * n, "tcpa_s": 20.0 - 0.5 * n}
        estimate = {"range_m": None, "tcpa_s": None}
        if error is not None:
            estimate = {"range_m": truth["range_m"] * (1 + error),
                        "tcpa_s": truth["tcpa_s"] * (1 - error)}
        frames.append({"encounter": encounter, "clouds": clouds, "frame": n,
                       "range_m": truth["range_m"], "hit": hit, "error_px": 0.3 * n,
                       "threat": truth | {"estimate": estimate},
                       "crop": np.full((32, 32), 128 + n, np.uint8)})
    return frames


def drawn(axes):
    """Labels of the lines on ``axes`` with at least one finite point."""
    return {line.get_label() for line in axes.get_lines() if not line.get_label().startswith("_")
            and np.isfinite(np.asarray(line.get_ydata(), float)).any()}


def test_plots_have_titles_legends_of_what_is_drawn_and_axes_that_hold_the_data():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from lanner.host.evaluate import detection_figure, threat_figure

    frames = (rendered_case("crossing", "clear", [None, 0.1, 0.5, 5.0, -0.8])   # +500 %: off ±60
              + rendered_case("head-on", "clear", [None] * 5, hit=False)        # never tracked
              + rendered_case("head-on", "medium", [None, None, None, None, 2.0]))  # one point
    for figure in (detection_figure(plt, frames), threat_figure(plt, frames)):
        assert figure.get_suptitle()
        for axes in figure.axes:
            assert axes.get_title()
            legend = axes.get_legend()
            named = {text.get_text() for text in legend.get_texts()} if legend else set()
            assert named == drawn(axes)
            low, high = axes.get_ylim()
            for line in axes.get_lines():
                y = np.asarray(line.get_ydata(), float)
                y = y[np.isfinite(y)]
                assert y.size == 0 or (low <= y.min() and y.max() <= high), (axes.get_title(), y)
        plt.close(figure)
    threat = threat_figure(plt, frames)
    assert drawn(threat.axes[0]) == {"crossing/clear", "head-on/medium"}
    plt.close(threat)


def test_montage_tiles_are_labelled_with_case_frame_and_range(tmp_path):
    from lanner.host.evaluate import _montage, _tile_label
    frames = rendered_case("crossing", "medium", [None] * 3)
    assert _tile_label(frames[1]) == ("crossing/medium", "frame 1, 1.95 km")
    _montage(frames, tmp_path / "m.png")
    sheet = cv2.imread(str(tmp_path / "m.png"), cv2.IMREAD_GRAYSCALE)
    size = 32 * 4
    for n in range(3):
        band = sheet[size:size + 26, n * (size + 4):n * (size + 4) + size]
        assert (band < 128).sum() > 50, f"tile {n} has no label"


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


def test_a_bad_detector_scores_badly_on_aot(aot_frames):
    assert evaluate_aot(aot_frames, detector=_Stuck)["false_alarms_per_frame"] >= 0.9


class _Blind:
    """A deliberately bad detector: never detects."""

    def step(self, image, horizon=None):
        return SimpleNamespace(as_json=lambda: {"detected": False, "x": None, "y": None,
                                                "wing_px": None, "status": "acquiring"})


def _goals(detector, halmstad=None):
    """The targets of a few small rendered cases (a sweep, a steady target, an empty sky)."""
    camera = SUITE_CAMERAS["small"]
    few = [sweep("head-on", "clear", 12),
           Case("steady", "steady/14px/clear-any", steady_encounter(14.0, camera,
                                                                    np.random.default_rng(0)),
                "clear", 10, 10.0),
           Case("empty", "empty/medium/0", EMPTY, "medium", 6, 10.0)]
    report, frames = merge_rendered("small", {
        case.name: render_case(**case_unit(case, camera, seed=0), detector=detector)
        for case in few})
    return targets(report, frames, halmstad)


def test_bad_detectors_miss_the_goals_the_golden_system_meets_better(real_layouts):
    golden, blind, stuck = _goals(System), _goals(_Blind), _goals(_Stuck)
    detection = "detection_rate_worst_wing_bin_clear_low_medium"
    assert blind[detection]["value"] == 0 and blind[detection]["met"] is False
    # The steady 14 px target in clear sky: found by the golden system, by neither bad one.
    assert golden[detection]["per_bin"]["10-20"] > 0.5
    assert blind[detection]["per_bin"]["10-20"] == stuck[detection]["per_bin"]["10-20"] == 0
    alarms = "false_alarms_per_rendered_frame"
    assert stuck[alarms]["value"] > 0.9 and stuck[alarms]["met"] is False
    assert golden[alarms]["value"] < 0.1
    assert blind["centroid_rms_px_wing_8_15px"]["measured"] is False     # no hit to measure
    # On real clips too: the synthetic Halmstad clips' aircraft is found by the golden system.
    clips = real_layouts / "halmstad"
    real = targets({}, [], evaluate_halmstad(clips, detector=_Blind)[0])
    assert real["real_detection_rate"]["value"] == 0 and real["real_detection_rate"]["met"] is False
    real = targets({}, [], evaluate_halmstad(clips, detector=_Stuck)[0])
    assert real["real_false_alarms_per_frame"]["value"] > 0.5      # the aircraft passes the centre


def test_a_board_is_measured_as_it_runs_its_build(tmp_path, monkeypatch, capsys):
    """``--board``: that board's sizes and defaults in every unit, renders shrunk to its frames."""
    from lanner.bitstream.boards import TARGETS
    from lanner.host import cli, evaluate

    cynthion = TARGETS["cynthion"].build
    (_, unit), *_ = evaluate.rendered_units("full", 0, cynthion)
    camera = unit["camera"]
    assert (camera["width"], camera["height"], camera["hfov"]) == (640, 320, 60.0)
    system, build = evaluate._system(unit["build"])
    assert build == cynthion and system.config == cynthion.config
    monkeypatch.setattr(cli, "_shared_data", lambda: None)
    assert main(["eval", "--board", "cynthion", "--workers", "0", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["board"] == "cynthion" and report["build"] == cynthion.as_dict()
    assert capsys.readouterr().err.startswith(
        "lanner eval: cynthion: rendered 168 frames (512x256)")
