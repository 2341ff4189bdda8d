"""A battery of bad inputs, run as a user runs them (``python -m lanner.host.cli`` in a process of
its own, with a timeout): each gives exactly one line on stderr and exit 1 or 2, no traceback,
no hang, no half line, and no file lost. ``docs/run.md`` states the rules."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from synthetic import moving_target, write_frames

TIMEOUT = 60        # s: a run that takes longer hangs


def lanner(*args, env=None, cwd=None):
    return subprocess.run([sys.executable, "-m", "lanner.host.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=TIMEOUT, cwd=cwd,
                          env=None if env is None else os.environ | env)


def one_line(result, code, *phrases):
    """Exactly one stderr line, exit ``code``, no traceback, each phrase in the line."""
    lines = result.stderr.splitlines()
    assert result.returncode == code, result.stderr
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for phrase in phrases:
        assert phrase in lines[0], lines[0]
    return lines[0]


def whole_lines(path):
    """The records of a results file, every line whole and strict JSON, frames from 0 in order."""
    text = path.read_text()
    assert text == "" or text.endswith("\n"), "a half line at the end"
    records = [json.loads(line, parse_constant=pytest.fail) for line in text.splitlines()]
    assert [r["frame"] for r in records] == list(range(len(records)))
    return records


@pytest.fixture
def image(tmp_path):
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), moving_target(frames=1)[0][0])
    return path


@pytest.fixture
def folder(tmp_path):
    return write_frames(tmp_path / "frames", moving_target(frames=6)[0])


@pytest.fixture
def earlier(tmp_path):
    """A results file from an earlier run, which a failed run must leave as it is."""
    path = tmp_path / "earlier.jsonl"
    path.write_text('{"frame": 0}\n{"frame": 1}\n')
    return path


def test_a_fifo_is_refused_not_waited_on(tmp_path):
    fifo = tmp_path / "f.mp4"
    os.mkfifo(fifo)
    one_line(lanner("run", fifo, "--out", tmp_path / "r.jsonl"), 1,
             "f.mp4: a named pipe (FIFO), not a file, a folder, a camera")
    assert not (tmp_path / "r.jsonl").exists()


def test_a_fifo_among_the_frames_is_refused(folder, tmp_path):
    os.mkfifo(folder / "f999.png")
    one_line(lanner("run", folder, "--out", tmp_path / "r.jsonl"), 1,
             "f999.png: a named pipe (FIFO), not an image file")


@pytest.mark.parametrize("spec, phrase", [
    ("/dev/zero", "/dev/zero: a character device, not a file"),
    ("/dev/video97", "/dev/video97: no such file or folder"),
    ("97", "camera 97: the camera cannot be opened"),
    ("http://127.0.0.1:9/stream.mjpg", "the stream cannot be opened"),
    ("", "the input is an empty name"),
])
def test_what_is_neither_a_file_nor_a_camera_is_one_line(tmp_path, spec, phrase):
    one_line(lanner("run", spec, "--out", tmp_path / "r.jsonl", "--stall-timeout", "2"), 1,
             phrase)


def test_a_video4linux_device_without_a_camera_behind_it(tmp_path):
    device = tmp_path / "video0"
    try:
        os.mknod(device, 0o600 | 0o020000, os.makedev(81, 200))    # S_IFCHR, major 81
    except PermissionError:
        pytest.skip("no permission to make a device node here")
    one_line(lanner("run", device, "--out", tmp_path / "r.jsonl"), 1,
             "the camera cannot be opened")


@pytest.mark.parametrize("cut", [8, 40, -20, -1])
def test_a_truncated_png_is_our_line_only(tmp_path, image, earlier, cut):
    """libpng's and OpenCV's own complaints come into our line, not before it."""
    data = image.read_bytes()
    bad = tmp_path / "cut.png"
    bad.write_bytes(data[:cut])
    before = earlier.read_bytes()
    one_line(lanner("run", bad, "--out", earlier), 1, "cut.png: not a readable image")
    assert earlier.read_bytes() == before


def test_a_folder_whose_first_image_is_unreadable_leaves_the_results_file(folder, earlier):
    (folder / "f000.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    before = earlier.read_bytes()
    one_line(lanner("run", folder, "--out", earlier), 1, "f000.png: not a readable image",
             "earlier.jsonl is unchanged")
    assert earlier.read_bytes() == before
    assert not earlier.with_name("earlier.jsonl.partial").exists()


def test_a_frame_the_device_rejects_leaves_the_results_file(tmp_path, earlier):
    cv2.imwrite(str(tmp_path / "wide.png"), np.zeros((10, 5000), np.uint8))
    before = earlier.read_bytes()
    one_line(lanner("run", tmp_path / "wide.png", "--out", earlier), 1,
             "device rejected frame 0: oversize: a 5000x10 frame",
             "(at most 2304x2304); --downscale shrinks frames to fit", "is unchanged")
    assert earlier.read_bytes() == before


def test_a_downscale_that_leaves_no_frame_is_a_usage_error(image, earlier):
    before = earlier.read_bytes()
    one_line(lanner("run", image, "--downscale", "640", "--out", earlier), 2,
             "--downscale 640 would shrink the 200x120 frames to 0x0 px, smaller than the "
             "detector's 15-px window")
    assert earlier.read_bytes() == before


@pytest.mark.parametrize("option", ["--out", "--video"])
def test_an_output_that_is_the_input_is_refused(tmp_path, option):
    clip = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"mp4v"), 10, (200, 120))
    for frame in moving_target(frames=5)[0]:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    before = clip.read_bytes()
    other = ["--out", tmp_path / "r.jsonl"] if option == "--video" else []
    one_line(lanner("run", clip, option, clip, *other), 2,
             f"{option} {clip} is an input of this run; refusing to write over it")
    assert clip.read_bytes() == before


def test_an_output_that_is_a_frame_or_the_truth_of_the_input_is_refused(tmp_path):
    from lanner.host.scene import Camera, write_scene
    scene = write_scene(tmp_path / "scene", "crossing", Camera(64, 32, 60.0), frames=2)
    for target in (scene / "truth.jsonl", scene / "frames" / "00001.png"):
        before = target.read_bytes()
        one_line(lanner("run", scene, "--out", target), 2, "is an input of this run")
        assert target.read_bytes() == before
    one_line(lanner("run", scene, "--out", tmp_path / "same.mp4", "--video",
                    tmp_path / "same.mp4"), 2, "--out and --video are the same file")


def test_video_checks_come_before_the_first_frame(image, tmp_path):
    one_line(lanner("run", image, "--video", "/proc/x.mp4", "--out", tmp_path / "r.jsonl"), 1,
             "/proc/x.mp4: ")
    assert not (tmp_path / "r.jsonl").exists() and not list(tmp_path.glob("*.partial"))
    one_line(lanner("run", image, "--video", tmp_path / "out"), 2,
             "argument --video: must be a file name ending in .mp4")


def test_an_output_that_is_a_folder(image, tmp_path):
    one_line(lanner("run", image, "--out", tmp_path), 1, f"{tmp_path}: a folder, not a file")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_a_full_output_device(image):
    one_line(lanner("run", image, "--out", "/dev/full"), 1,
             "/dev/full: No space left on device; /dev/full is unchanged")


@pytest.mark.parametrize("args, phrase", [
    (["run", "IMAGE", "--hfov", "1e-300"], "argument --hfov: must be between 0.001 and 179"),
    (["run", "IMAGE", "--hfov", "180"], "argument --hfov: must be between 0.001 and 179"),
    (["run", "IMAGE", "--fps", "1e-300"], "argument --fps: must be between 0.001 and 1000000"),
    (["run", "IMAGE", "--fps", "nan"], "argument --fps: must be between"),
    (["run", "IMAGE", "--stall-timeout", "0"], "argument --stall-timeout: must be a positive"),
    (["scene", "--seed", "-1"], "argument --seed: must be a non-negative integer, not '-1'"),
    (["eval", "--seed", "-1"], "argument --seed: must be a non-negative integer, not '-1'"),
    (["run"], "the following arguments are required: input"),
])
def test_arguments_out_of_range_are_one_line(image, args, phrase):
    one_line(lanner(*[image if a == "IMAGE" else a for a in args]), 2, phrase)


def test_a_scene_folder_with_frames_of_another_scene(tmp_path):
    """An older, longer scene's frames beside a shorter truth (what lanner scene once left)."""
    from lanner.host.scene import Camera, write_scene
    scene = write_scene(tmp_path / "scene", "crossing", Camera(64, 32, 60.0), frames=2)
    for n in (2, 3, 4):
        cv2.imwrite(str(scene / "frames" / f"{n:05d}.png"), np.zeros((32, 64), np.uint8))
    one_line(lanner("run", scene, "--out", tmp_path / "r.jsonl"), 1,
             "5 frames in frames/ but 2 rows in truth.jsonl")


def test_a_scene_folder_without_its_description_says_so(tmp_path):
    (tmp_path / "scene" / "frames").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "scene" / "frames" / "00000.png"), np.zeros((32, 64), np.uint8))
    one_line(lanner("run", tmp_path / "scene", "--out", tmp_path / "r.jsonl"), 1,
             "the folder holds no image", "its frames/ folder does: a scene folder needs its "
             "scene.json")


def test_a_sim_cache_that_cannot_be_made_is_a_backend_that_cannot_start(image, tmp_path):
    (tmp_path / "file").write_text("")
    one_line(lanner("run", image, "--backend", "sim", "--out", tmp_path / "r.jsonl",
                    env={"XDG_CACHE_HOME": str(tmp_path / "file" / "cache")}), 2,
             "cannot build the fast model in", "Not a directory")


# Stops: whatever ends the run, every record processed is on disk as a whole line.

@pytest.fixture(scope="module")
def long_clip(tmp_path_factory):
    """Frames enough that a run is still going when the test stops it."""
    path = tmp_path_factory.mktemp("clip") / "long.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (48, 32))
    for n in range(5000):
        frame = np.full((32, 48, 3), 170, np.uint8)
        cv2.rectangle(frame, (10 + n % 20, 12), (14 + n % 20, 14), (40, 40, 40), -1)
        writer.write(frame)
    writer.release()
    return path


def start(*args):
    return subprocess.Popen([sys.executable, "-m", "lanner.host.cli", *map(str, args)],
                            stderr=subprocess.PIPE, text=True)


def wait_for(condition, process):
    deadline = time.monotonic() + TIMEOUT
    while not condition():
        assert process.poll() is None, process.stderr.read()
        assert time.monotonic() < deadline, "the run never got there"
        time.sleep(0.02)


def lines_in(path):
    return path.read_bytes().count(b"\n") if path.exists() else 0


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_keeps_every_record(long_clip, earlier, signum, code):
    partial = earlier.with_name("earlier.jsonl.partial")
    process = start("run", long_clip, "--out", earlier)
    wait_for(lambda: lines_in(partial) >= 20, process)
    seen = lines_in(partial)
    process.send_signal(signum)
    _, err = process.communicate(timeout=TIMEOUT)
    assert process.returncode == code and len(err.splitlines()) == 1, err
    assert f"interrupted ({signal.Signals(signum).name}); " in err and "Traceback" not in err
    records = whole_lines(earlier)
    assert len(records) >= seen and f"; {len(records)} frames, " in err
    assert f"results in {earlier}" in err and not partial.exists()


def test_a_hard_kill_leaves_the_earlier_results_and_whole_lines(long_clip, earlier):
    partial = earlier.with_name("earlier.jsonl.partial")
    before = earlier.read_bytes()
    process = start("run", long_clip, "--out", earlier)
    wait_for(lambda: lines_in(partial) >= 20, process)
    process.kill()
    process.communicate(timeout=TIMEOUT)
    assert earlier.read_bytes() == before
    assert len(whole_lines(partial)) >= 20


def test_ctrl_c_during_the_imports_is_one_line(tmp_path, image):
    """Ctrl-C while the parser's imports load OpenCV (lanner's first ~0.3 s)."""
    process = start("scene", "--out", tmp_path / "scene")
    maps = Path(f"/proc/{process.pid}/maps")
    wait_for(lambda: "cv2" in maps.read_text(), process)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 130 and err == "lanner scene: interrupted (SIGINT)\n", err
