"""``lanner run`` on frame folders, images and videos, and its one-line errors."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from lanner.host.cli import main
from synthetic import moving_target


def lanner(*args):
    return subprocess.run([sys.executable, "-m", "lanner.host.cli", *map(str, args)],
                          capture_output=True, text=True)


def read_results(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture
def frame_folder(tmp_path):
    frames, truth = moving_target(frames=8)
    folder = tmp_path / "frames"
    folder.mkdir()
    for n, frame in enumerate(frames):
        cv2.imwrite(str(folder / f"f{n:03d}.png"), frame)
    return folder, truth


def test_run_on_a_frame_folder(frame_folder, tmp_path):
    folder, truth = frame_folder
    out = tmp_path / "results.jsonl"
    assert main(["run", str(folder), "--backend", "golden", "--out", str(out), "--hfov", "60"]) == 0
    results = read_results(out)
    assert [r["frame"] for r in results] == list(range(8))
    # Frame 0 places the ROI, frames 1-3 confirm the track (3 of 4): reported from frame 3 on.
    for result, (x, y) in zip(results[3:], truth[3:]):
        assert result["detected"] and abs(result["x"] - x) < 1 and abs(result["y"] - y) < 1
        assert result["status"] == "tracking" and 9 <= result["wing_px"] <= 15
        assert result["bearing_deg"] is not None


def test_run_on_one_image(frame_folder, tmp_path):
    folder, _ = frame_folder
    out = tmp_path / "one.jsonl"
    assert main(["run", str(folder / "f000.png"), "--out", str(out)]) == 0
    assert len(read_results(out)) == 1


def test_run_on_a_video(tmp_path):
    frames, _ = moving_target(frames=10)
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 25, frames[0].shape[::-1])
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    out, annotated = tmp_path / "video.jsonl", tmp_path / "annotated.mp4"
    assert main(["run", str(video), "--out", str(out), "--video", str(annotated)]) == 0
    results = read_results(out)
    assert len(results) == 10 and sum(r["detected"] for r in results) >= 6
    # The annotated video has every frame, at the input's size, with the detection drawn.
    capture = cv2.VideoCapture(str(annotated))
    written = []
    while (frame := capture.read()[1]) is not None:
        written.append(frame)
    assert len(written) == 10 and written[0].shape[:2] == frames[0].shape
    last = results[-1]
    x, y = int(round(last["x"])), int(round(last["y"]))
    green = written[-1][y - 4:y + 5, x - 4:x + 5]
    assert ((green[..., 1] > 150) & (green[..., 2] < 100)).any()


@pytest.mark.parametrize("make, message", [
    (lambda tmp: tmp / "missing.mp4", "no such file or folder"),
    (lambda tmp: (tmp / "empty").mkdir() or tmp / "empty", "holds no image"),
    (lambda tmp: (tmp / "bad.png").write_bytes(b"not a png") and tmp / "bad.png", "not a readable image"),
    (lambda tmp: (tmp / "bad.mp4").write_bytes(b"\0" * 100) and tmp / "bad.mp4", "not a readable video"),
])
def test_run_errors_are_one_line(tmp_path, make, message):
    result = lanner("run", make(tmp_path), "--out", tmp_path / "r.jsonl")
    assert result.returncode == 1
    assert message in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_run_rejects_a_folder_of_mixed_sizes(tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), np.zeros((10, 12), np.uint8))
    cv2.imwrite(str(folder / "b.png"), np.zeros((11, 12), np.uint8))
    result = lanner("run", folder, "--out", tmp_path / "r.jsonl")
    assert result.returncode == 1 and "differs from the first frame" in result.stderr


def test_run_backends_not_built_yet_say_so(frame_folder, tmp_path):
    folder, _ = frame_folder
    result = lanner("run", folder, "--backend", "sim", "--out", tmp_path / "r.jsonl")
    assert result.returncode == 2 and "not built yet" in result.stderr
