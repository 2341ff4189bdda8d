"""``lanner run`` on frame folders, images and videos, and its one-line errors."""

import json
import re
import subprocess
import sys

import cv2
import numpy as np
import pytest

from lanner.host.cli import main
from encounter_measurements import true_cpa_time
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
    # Frame 0 has no sky rows (no horizon, no estimate yet), frame 1 places the ROI, frames 2-4
    # confirm the track (3 of 4): reported from frame 4 on.
    assert [(r["status"], r["measured"], r["detected"]) for r in results[:5]] == [
        ("acquiring", False, False), ("acquiring", False, False), ("tracking", True, False),
        ("tracking", True, False), ("tracking", True, True)]
    assert all(r["x"] is r["y"] is r["wing_px"] is r["bearing_deg"] is None for r in results[:4])
    for result, (x, y) in zip(results[4:], truth[4:]):
        assert result["detected"] and abs(result["x"] - x) < 1 and abs(result["y"] - y) < 1
        assert result["status"] == "tracking" and 9 <= result["wing_px"] <= 15
        assert result["bearing_deg"] is not None


def test_run_on_one_image(frame_folder, tmp_path):
    folder, _ = frame_folder
    out = tmp_path / "one.jsonl"
    assert main(["run", str(folder / "f000.png"), "--out", str(out)]) == 0
    assert len(read_results(out)) == 1


def write_video(path, frames):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, frames[0].shape[::-1])
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()


def test_run_on_a_video(tmp_path):
    frames, _ = moving_target(frames=10)
    video = tmp_path / "clip.avi"
    write_video(video, frames)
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


def test_run_on_a_cut_video_fails_and_keeps_the_frames_before(tmp_path):
    """The container announces 10 frames, the file ends after a few: an error, not a silently
    shorter results file, and every frame read has its result."""
    video = tmp_path / "cut.avi"
    write_video(video, moving_target(frames=10)[0])
    video.write_bytes(video.read_bytes()[:video.stat().st_size * 3 // 4])
    result = lanner("run", video, "--out", tmp_path / "r.jsonl")
    assert result.returncode == 1 and "Traceback" not in result.stderr
    error = result.stderr.strip().splitlines()[-1]
    match = re.search(r"frame (\d+) cannot be decoded, the file is corrupt or cut short "
                      r"\(\1 of its 10 frames read\); before it: \1 frames, .*; results in ", error)
    assert match, error
    assert [r["frame"] for r in read_results(tmp_path / "r.jsonl")] == list(range(int(match[1])))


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


def test_run_names_the_size_of_a_frame_the_device_rejects(tmp_path):
    cv2.imwrite(str(tmp_path / "wide.png"), np.zeros((10, 5000), np.uint8))
    result = lanner("run", tmp_path / "wide.png", "--out", tmp_path / "r.jsonl")
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "oversize: a 5000x10 frame is empty or larger than" in result.stderr


def test_run_rejects_a_folder_of_mixed_sizes(tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), np.zeros((10, 12), np.uint8))
    cv2.imwrite(str(folder / "b.png"), np.zeros((11, 12), np.uint8))
    result = lanner("run", folder, "--out", tmp_path / "r.jsonl")
    assert result.returncode == 1 and "differs from the first frame" in result.stderr


def test_run_sim_and_golden_give_identical_results(frame_folder, tmp_path):
    folder, _ = frame_folder
    for backend in ("golden", "sim"):
        assert main(["run", str(folder), "--backend", backend, "--hfov", "60",
                     "--out", str(tmp_path / f"{backend}.jsonl")]) == 0
    assert (tmp_path / "sim.jsonl").read_text() == (tmp_path / "golden.jsonl").read_text()
    assert any(r["detected"] for r in read_results(tmp_path / "sim.jsonl"))


def test_run_gray_on_the_host_gives_the_device_s_results(frame_folder, tmp_path):
    """Colour frames converted to gray by the host (sim) or by the device (golden): the same
    results file."""
    folder, _ = frame_folder
    for path in folder.iterdir():
        frame = cv2.imread(str(path))
        frame[..., 0] //= 2                       # a tint, so that every channel counts
        frame[..., 2] = 255 - frame[..., 2] // 3
        cv2.imwrite(str(path), frame)
    assert main(["run", str(folder), "--out", str(tmp_path / "bgr.jsonl")]) == 0
    assert main(["run", str(folder), "--backend", "sim", "--pixels", "gray",
                 "--out", str(tmp_path / "gray.jsonl")]) == 0
    assert (tmp_path / "gray.jsonl").read_text() == (tmp_path / "bgr.jsonl").read_text()
    assert any(r["detected"] for r in read_results(tmp_path / "gray.jsonl"))


def _crossing_scene_run(tmp_path):
    """``lanner run`` on a scene folder of a crossing encounter: its records."""
    from lanner.host.scene import Camera, write_scene
    scene = write_scene(tmp_path / "scene", "crossing", Camera(512, 256, 60.0), frames=30, fps=1.2)
    out = tmp_path / "threat.jsonl"
    # The scene folder brings its camera, frame rate, own-ship data and horizon.
    assert main(["run", str(scene), "--out", str(out)]) == 0
    return read_results(out)


def test_run_on_a_scene_folder_adds_the_threat(tmp_path):
    results = _crossing_scene_run(tmp_path)
    assert len(results) == 30 and all("range_m" in r and "alert" in r for r in results)
    tracked = [r for r in results if r["range_m"] is not None]
    assert len(tracked) >= 10 and tracked[-1]["frame"] == 29
    # Over the last five frames a miss inside the alert radius, and an alert at the end.
    assert all(r["miss_m"] < 152.4 for r in tracked[-5:]), tracked[-5:]
    assert results[-1]["alert"], "a collision course must end in an alert"
    assert all(r["sky_rows"] < 256 for r in results)


def test_run_on_a_scene_folder_finds_the_time_to_closest_approach(tmp_path):
    # Over the last five frames the time to the encounter's closest approach (found by
    # searching its trajectories) within 30 %. The estimate drifts from late to early as the
    # range closes (+58 % to −26 % over the last ten frames with the weighted centroid, +52 %
    # to −20 % with the binary one, 2026-12-22): the wingspan's growth, not the bearing, bounds
    # it (issue #18's t_cpa goal).
    tracked = [r for r in _crossing_scene_run(tmp_path) if r["range_m"] is not None]
    cpa, fps = true_cpa_time("crossing"), 1.2
    for r in tracked[-5:]:
        assert abs(r["tcpa_s"] / (cpa - r["frame"] / fps) - 1) < 0.3, r


def test_run_without_hfov_says_there_is_no_threat(tmp_path, capsys):
    frames, _ = moving_target(frames=3)
    for n, frame in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"f{n:03d}.png"), frame)
    assert main(["run", str(tmp_path), "--out", str(tmp_path / "r.jsonl")]) == 0
    assert "no --hfov" in capsys.readouterr().err
    assert "range_m" not in read_results(tmp_path / "r.jsonl")[0]


@pytest.mark.parametrize("scene_json, truth, message", [
    ("{", '{"own_acceleration_ned": [0, 0, 0]}\n', "not a scene description"),
    ('{"camera": {"width": 64, "height": 32, "hfov": 60}, "fps": 5}', "{oops\n",
     "line 1 is not own-ship data"),
    ('{"camera": {"width": 64, "height": 32, "hfov": 60}, "fps": 0}', "{}\n",
     "not a scene description (fps must be between 0.001 and 1000000 frames/s, not 0)"),
])
def test_run_rejects_a_broken_scene_folder(tmp_path, scene_json, truth, message):
    (tmp_path / "frames").mkdir()
    cv2.imwrite(str(tmp_path / "frames" / "00000.png"), np.zeros((32, 64), np.uint8))
    (tmp_path / "scene.json").write_text(scene_json)
    (tmp_path / "truth.jsonl").write_text(truth)
    result = subprocess.run([sys.executable, "-m", "lanner.host.cli", "run", str(tmp_path),
                             "--out", str(tmp_path / "r.jsonl")], capture_output=True, text=True)
    assert result.returncode == 1 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_run_downscale_fits_a_frame_too_large_for_the_device(tmp_path):
    """A frame wider than the build is rejected with a hint; shrunk 3 times it runs, with the
    results of the frame shrunk beforehand: the blob where the shrunk frame has it."""
    frame = np.full((1200, 4800), 180, np.uint8)
    cv2.rectangle(frame, (2400, 600), (2423, 605), 40, -1)      # a 24x6 px dark "aircraft"
    cv2.imwrite(str(tmp_path / "big.png"), frame)
    refused = lanner("run", tmp_path / "big.png", "--out", tmp_path / "r.jsonl")
    assert refused.returncode == 1
    assert "4800x1200 frame" in refused.stderr and "--downscale" in refused.stderr
    small = cv2.resize(frame, (1600, 400), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(tmp_path / "small.png"), small)
    # The sky estimate off: a first frame without a horizon has no sky rows otherwise.
    assert main(["run", str(tmp_path / "big.png"), "--downscale", "3", "--set", "sky_step=0",
                 "--out", str(tmp_path / "big.jsonl")]) == 0
    assert main(["run", str(tmp_path / "small.png"), "--set", "sky_step=0",
                 "--out", str(tmp_path / "small.jsonl")]) == 0
    assert (tmp_path / "big.jsonl").read_text() == (tmp_path / "small.jsonl").read_text()
    blob = read_results(tmp_path / "big.jsonl")[0]["blob"]
    # The 8x2 px aircraft of the shrunk frame, and the local contrast's rows either side of it
    # (their centre cells take a row of it, and no pair's cells reach the sky beyond it).
    assert (blob["xmin"], blob["xmax"], blob["ymin"], blob["ymax"]) == (800, 807, 199, 202)
