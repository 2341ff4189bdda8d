"""The ``lanner`` command line as a user runs it."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from lanner.host.cli import main


@pytest.mark.slow     # three to four minutes; its parts run in test_top_sim and test_threshold_cocotb
def test_demo_runs_and_agrees(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "golden and gateware agree on all 327680 pixels" in out
    assert "golden and gateware records equal for all 135 frames" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["agree"] and summary["mismatches"] == 0 and summary["encounter"]["agree"]
    target = summary["target"]
    assert target is not None and 399 <= target["x"] <= 465 and 338 <= target["y"] <= 374
    assert (tmp_path / "threshold.png").stat().st_size > 0
    # The rendered head-on encounter: detected, tracked, and alerted before closest approach.
    encounter = summary["encounter"]
    assert encounter["first_detection"] is not None and encounter["first_alert"] is not None
    assert encounter["first_alert"]["tcpa_true_s"] > 5
    assert "alert at" in out
    for name in ("encounter.mp4", "threat.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_unknown_command_is_a_one_line_error():
    result = subprocess.run([sys.executable, "-m", "lanner.host.cli", "fly"],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert "invalid choice: 'fly'" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize("args, message", [
    (["run", "x.png", "--hfov", "0"], "argument --hfov: must be between 0.001 and 179 degrees, not '0'"),
    (["run", "x.png", "--hfov", "1e-300"],
     "argument --hfov: must be between 0.001 and 179 degrees, not '1e-300'"),
    (["run", "x.png", "--fps", "-3"],
     "argument --fps: must be between 0.001 and 1000000 frames/s, not '-3'"),
    (["run", "x.png", "--video", "out"],
     "argument --video: must be a file name ending in .mp4, not 'out'"),
    (["scene", "--seed", "-1"], "argument --seed: must be a non-negative integer, not '-1'"),
    (["eval", "--seed", "-1"], "argument --seed: must be a non-negative integer, not '-1'"),
    (["scene", "--fps", "1e-300"],
     "argument --fps: must be between 0.001 and 1000000 frames/s, not '1e-300'"),
    (["scene", "--frames", "0"], "argument --frames: must be a positive integer, not '0'"),
    (["scene", "--width", "3x"], "argument --width: must be a positive integer, not '3x'"),
    (["bench", "--seconds", "nan"], "argument --seconds: must be a positive number, not 'nan'"),
    (["resources", "--max-roi", "-1"], "argument --max-roi: must be a positive integer, not '-1'"),
])
def test_numbers_out_of_range_are_usage_errors(args, message, capsys):
    with pytest.raises(SystemExit) as exit:
        main(args)
    assert exit.value.code == 2
    assert capsys.readouterr().err.splitlines() == [f"lanner {args[0]}: error: {message}"]


@pytest.mark.parametrize("command", [
    ["scene", "--frames", "1", "--width", "64", "--height", "32"],
    ["demo"],
    ["eval"],
    ["run", "IMAGE"],
])
def test_an_output_path_that_cannot_be_written_is_one_line(tmp_path, capsys, command):
    """A file where the output folder should be: one line before any work, exit 1."""
    in_the_way = tmp_path / "taken"
    in_the_way.write_text("")
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), np.zeros((16, 16), np.uint8))
    command = [str(image) if part == "IMAGE" else part for part in command]
    out = in_the_way / "results.jsonl" if command[0] == "run" else in_the_way
    assert main([*command, "--out", str(out)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith(f"lanner {command[0]}: error: ") and \
        err[-1].endswith(": a file is where a folder should be")


def test_eval_names_a_real_data_folder_it_cannot_use(tmp_path, capsys):
    assert main(["eval", "--real", str(tmp_path), "--out", str(tmp_path / "eval")]) == 2
    assert capsys.readouterr().err == \
        f"lanner eval: error: {tmp_path}: holds neither halmstad/dev/clips/ nor aot/\n"


def test_bench_prints_one_json_object(capsys):
    assert main(["bench", "--json", "--seconds", "0.1"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["frame"] == {"width": 2200, "height": 1100}
    # Every derived figure is its primary figures' ratio (2200 × 1100 = 2.42 Mpixel a frame),
    # and in one run the fast model outruns the cocotb testbench.
    mpix = 2.42
    for name in ("golden", "opencv"):
        frames_per_s = figures[f"{name}_frames_per_s"]
        assert figures[f"{name}_mpix_per_s"] == pytest.approx(frames_per_s * mpix)
    assert figures["sim_frames_per_s"] == pytest.approx(figures["sim_mpix_per_s"] / mpix)
    for ratio, (over, under) in {"golden_vs_opencv": ("golden", "opencv"),
                                 "golden_vs_opencv_bgr": ("golden_bgr", "opencv_bgr"),
                                 "golden_vs_reference": ("golden", "reference"),
                                 "eval_engine_vs_serial": ("eval_engine", "eval_serial")}.items():
        assert figures[ratio] == pytest.approx(
            figures[f"{over}_frames_per_s"] / figures[f"{under}_frames_per_s"])
    assert figures["sim_vs_cocotb"] == pytest.approx(
        figures["sim_mpix_per_s"] / figures["cocotb_mpix_per_s"])
    assert figures["sim_vs_cocotb"] > 1 and figures["cocotb_mpix_per_s"] > 0
    assert figures["eval_workload"]["workers"] == 2 and figures["eval_engine_start_s"] > 0


def test_paper_pipeline_baseline_finds_a_lone_target():
    import numpy as np
    from lanner.host.baseline import PaperPipeline
    from synthetic import moving_target
    frames, truth = moving_target(frames=4)
    pipeline = PaperPipeline()
    found = [pipeline.step(f) for f in frames]
    assert found[0] is None
    for (x, y, wing), (tx, ty) in zip(found[1:], truth[1:]):
        assert abs(x - tx) < 1.5 and abs(y - ty) < 1.5 and 9 <= wing <= 15
    assert np.isfinite(found[-1]).all()


def test_bench_failure_is_a_one_line_error(monkeypatch, capsys):
    from lanner.host import bench
    from lanner.sim.runner import SimulationFailed

    def broken(**_):
        raise SimulationFailed("Command failed with return code: 127 (see sim.log)")
    monkeypatch.setattr(bench, "run_bench", broken)
    assert main(["bench", "--json"]) == 2
    assert capsys.readouterr().err == "lanner bench: Command failed with return code: 127 (see sim.log)\n"


def test_every_option_says_what_it_is_and_its_default():
    from lanner.host.cli import _parser
    commands = next(a for a in _parser()._actions if a.dest == "command").choices
    for name, parser in commands.items():
        for action in parser._actions:
            if action.dest == "help":
                continue
            assert action.help, f"lanner {name} {action.option_strings or action.dest}: no help"
            if action.default not in (None, False):
                assert "%(default)s" in action.help, \
                    f"lanner {name} {action.option_strings}: default {action.default!r} not shown"


def test_ctrl_c_while_the_parser_loads_is_one_line(monkeypatch, capsys):
    """A KeyboardInterrupt in the imports of the parser's set-up (OpenCV, Amaranth: lanner's
    first ~0.3 s) ended in a 55-line traceback."""
    from lanner.host import cli

    def interrupted():
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "_parser", interrupted)
    assert main(["scene"]) == 130
    assert capsys.readouterr().err == "lanner scene: interrupted (SIGINT)\n"
