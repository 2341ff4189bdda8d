"""``lanner.host.run``: the results file's rules, the last line's explanation, and property tests
of ``lanner run`` over file contents, frame sizes, fields of view and frame rates."""

import errno
import json

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from lanner.golden.system import Config
from lanner.golden.threshold import Polarity
from lanner.host.cli import main
from lanner.host.estimate import FIELD_OF_VIEW, FRAME_RATE
from lanner.host.run import OutputError, RecordFile, Summary, run
from synthetic import moving_target, write_frames

# Hypothesis runs these in-process, many times: function-scoped folders are made per example.
PROPERTY = settings(max_examples=30, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


def strict(path):
    text = path.read_text()
    assert text == "" or text.endswith("\n")
    return [json.loads(line, parse_constant=pytest.fail) for line in text.splitlines()]


def record(frame=0, **fields):
    empty = dict.fromkeys(("count", "sum_x", "sum_y", "xmin", "xmax", "ymin", "ymax"), 0)
    base = {"frame": frame, "detected": False, "measured": False, "status": "acquiring",
            "flags": [], "sky_rows": 100, "global": dict(empty), "blob": dict(empty)}
    return base | fields


def test_records_replace_the_file_only_when_there_are_some(tmp_path):
    out = tmp_path / "r.jsonl"
    out.write_text("earlier\n")
    nothing = RecordFile(out)
    assert (tmp_path / "r.jsonl.partial").exists()
    assert nothing.finish() is None and out.read_text() == "earlier\n"
    assert not (tmp_path / "r.jsonl.partial").exists()
    some = RecordFile(out)
    some.write(record(0))
    assert out.read_text() == "earlier\n"           # until the run ends
    assert strict(tmp_path / "r.jsonl.partial")[0]["frame"] == 0    # on disk already
    assert some.finish() == out and [r["frame"] for r in strict(out)] == [0]


def test_a_number_json_cannot_hold_stops_the_run_and_keeps_the_lines_before(tmp_path):
    out = tmp_path / "r.jsonl"
    records = RecordFile(out)
    records.write(record(0, range_m=1.5))
    with pytest.raises(OutputError, match="record of frame 1 holds a number that is not finite"):
        records.write(record(1, range_m=float("nan")))
    records.finish()
    assert [r["frame"] for r in strict(out)] == [0]


def test_a_full_disk_is_cut_back_to_the_last_whole_line(tmp_path):
    out = tmp_path / "r.jsonl"
    records = RecordFile(out)
    records.write(record(0))
    real = records.file

    class Full:
        def write(self, data):
            real.write(data[:len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")

        def __getattr__(self, name):
            return getattr(real, name)

    records.file = Full()
    with pytest.raises(OutputError, match="No space left on device"):
        records.write(record(1))
    records.file = real
    records.finish()
    assert [r["frame"] for r in strict(out)] == [0]


def test_records_on_standard_output(tmp_path, capsys):
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), moving_target(frames=1)[0][0])
    assert main(["run", str(image), "--out", "-"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["frame"] == 0 and "results on standard output" in captured.err
    assert not (tmp_path / "-").exists()


def summarise(records, config=Config()):
    summary = Summary(config)
    for r in records:
        summary.add(r)
    return summary


def found(count=1):
    return dict.fromkeys(("count", "sum_x", "sum_y", "xmin", "xmax", "ymin", "ymax"), count)


@pytest.mark.parametrize("records, why", [
    ([record(0)], "a single frame can never hold a detection: a track is confirmed by "
                  "measurements in 3 of 4 frames"),
    ([record(n, sky_rows=0) for n in range(5)],
     "everything was below the horizon: the sky limit left no row to search"),
    ([record(n) for n in range(5)],
     "no candidate passed the threshold: no pixel of the sky was 2 grey levels off every "
     "opposite pair of the 3x3 cells around its own (the local contrast)"),
    ([record(n, **{"global": found()}) for n in range(5)],
     "pixels passed the threshold but never formed a candidate (a blob of at least 3 pixels "
     "within 96x96)"),
    ([record(n, **{"global": found(), "blob": found()}) for n in range(5)],
     "candidates were found, but their ROI never held a silhouette"),
    ([record(n, flags=["rejected"], **{"global": found(), "blob": found()}) for n in range(5)],
     "the candidates' silhouettes grew beyond 96 px and were rejected as clutter"),
    ([record(n, measured=n % 2 == 0, **{"global": found(), "blob": found()}) for n in range(6)],
     "candidates were measured in 3 frames but never in 3 of 4 frames running: none was "
     "confirmed"),
])
def test_the_last_line_says_why_nothing_was_detected(records, why):
    line = summarise(records).line()
    assert line.endswith(f"0 detected, 0 tracks, 0 dropped; no detection: {why}"), line


@pytest.mark.parametrize("config, marks", [
    (Config(c_g=20, polarity_l=Polarity(0)), "20 grey levels off its 15x15 mean"),
    (Config(c_g=20, k_g=7, c_l=7), "20 grey levels off its 7x7 mean nor 3.5 grey levels off "
                                   "every opposite pair of the 3x3 cells around its own (the "
                                   "local contrast)"),
    (Config(polarity_l=Polarity(0)), "marked (the global threshold's c_g is 255 and the local "
                                     "contrast is off)"),
])
def test_a_run_without_marks_names_the_marks_that_were_on(config, marks):
    line = summarise([record(n) for n in range(5)], config).line()
    assert line.endswith(f"no candidate passed the threshold: no pixel of the sky was {marks}")


def test_the_last_line_counts_tracks_and_names_the_first_detection():
    tracked = dict(status="tracking", measured=True, detected=True)
    records = [record(0), record(1, **tracked, range_m=2100.4), record(2, **tracked, dropped=2),
               record(3, status="lost"), record(4, **tracked), record(5, status="coasting")]
    assert summarise(records).line() == ("6 frames, 3 measured, 3 detected, 2 tracks, first "
                                         "detection at frame 1 (range 2100 m), 2 dropped")


def test_the_default_scene_run_explains_itself(tmp_path, capsys):
    """The default encounter (head-on from 3 km, 2-3 px) as it is: found by the local contrast
    and confirmed within the first second (issue 18 said: nothing in 60 frames), and the line
    says where; without the local contrast nothing, and why."""
    from lanner.host.scene import write_scene
    scene = write_scene(tmp_path / "scene", frames=12)
    assert main(["run", str(scene), "--out", str(tmp_path / "r.jsonl")]) == 0
    line = capsys.readouterr().err.splitlines()[-1]
    assert line.startswith("lanner run: 12 frames, 8 measured, 6 detected, 1 track, first "
                           "detection at frame 6"), line
    assert main(["run", str(scene), "--set", "polarity_l=none",
                 "--out", str(tmp_path / "r.jsonl")]) == 0
    line = capsys.readouterr().err.splitlines()[-1]
    assert line.startswith("lanner run: 12 frames, 0 measured, 0 detected, 0 tracks, 0 dropped; "
                           "no detection: "), line
    assert "results in" in line


def last_line(lines):
    assert len(lines) == 1, lines
    return lines[0]


@PROPERTY
@given(st.binary(max_size=600), st.sampled_from([".png", ".jpg", ".bmp", ".mp4", ".avi"]),
       st.integers(0, 5000))
def test_any_file_content_is_a_result_or_one_line(tmp_path_factory, capfd, content, suffix, cut):
    """Random bytes, and real files cut anywhere, as an image or a video: exit 0 with strict
    JSON records, or exit 1 with one line; nothing from libpng, OpenCV or FFmpeg on stderr
    besides it; an earlier results file survives a failure."""
    tmp = tmp_path_factory.mktemp("content")
    real = cv2.imencode(suffix if suffix in (".png", ".jpg", ".bmp") else ".png",
                        moving_target(frames=1)[0][0])[1].tobytes()
    path = tmp / f"input{suffix}"
    path.write_bytes(content if cut % 2 else real[:cut])
    out = tmp / "r.jsonl"
    out.write_text('{"frame": 0}\n')
    lines = []
    capfd.readouterr()
    code = run(str(path), out, log=lines.append)
    last_line(lines)
    assert capfd.readouterr().err == ""
    if code == 0:
        assert len(strict(out)) >= 1
    else:
        assert code == 1 and out.read_text() == '{"frame": 0}\n'


@PROPERTY
@given(st.integers(1, 80), st.integers(1, 80), st.booleans(), st.integers(1, 12),
       st.integers(1, 6))
def test_any_frame_size_and_downscale_is_records_or_a_usage_error(
        tmp_path_factory, width, height, colour, downscale, frames):
    tmp = tmp_path_factory.mktemp("sizes")
    rng = np.random.default_rng(width * height)
    shape = (height, width, 3) if colour else (height, width)
    write_frames(tmp, [rng.integers(0, 256, shape, np.uint8) for _ in range(frames)])
    lines = []
    code = run(str(tmp), tmp / "r.jsonl", downscale=downscale, hfov=60.0, log=lines.append)
    line = last_line(lines)
    if min(width, height) // downscale < Config().k_g and downscale > 1:
        assert code == 2 and "would shrink" in line
    else:
        assert code == 0 and len(strict(tmp / "r.jsonl")) == frames


@PROPERTY
@given(st.floats(*FIELD_OF_VIEW), st.floats(*FRAME_RATE), st.sampled_from(["ukf", "ekf"]))
def test_any_field_of_view_and_frame_rate_gives_strict_json(tmp_path_factory, hfov, fps, kind):
    """A tracked target through the whole command (detector, estimator, writer) at any camera
    and frame rate the options take: exit 0, every record strict JSON. ``--fps 0.01`` raised
    LinAlgError and ``--hfov 1e-300`` wrote NaN before."""
    tmp = tmp_path_factory.mktemp("camera")
    write_frames(tmp, moving_target(frames=8)[0])
    lines = []
    assert run(str(tmp), tmp / "r.jsonl", hfov=hfov, fps=fps, kind=kind, log=lines.append) == 0
    records = strict(tmp / "r.jsonl")
    assert any(r["range_m"] is not None for r in records), last_line(lines)


def test_a_low_frame_rate_on_a_scene_is_not_a_traceback(tmp_path):
    """The issue's ``lanner run SCENE --hfov 60 --fps 0.01``: a confirmed track at 100 s a
    frame."""
    from lanner.host.scene import Camera, write_scene
    scene = write_scene(tmp_path / "scene", "crossing", Camera(512, 256, 60.0), frames=30, fps=1.2)
    lines = []
    assert run(str(scene), tmp_path / "r.jsonl", hfov=60.0, fps=0.01, log=lines.append) == 0
    records = strict(tmp_path / "r.jsonl")
    assert sum(r["range_m"] is not None for r in records) > 10
    assert "1 track, first detection at frame" in last_line(lines)


def test_a_device_lost_mid_run_keeps_the_records_before(tmp_path, monkeypatch):
    """The transport fails at the fifth frame (a USB device unplugged): one line, exit 1, and
    the records that came back before it are in the file."""
    from lanner.host import run as run_module
    from lanner.host.transport import GoldenTransport, TransportError

    class Unplugged(GoldenTransport):
        packets = 0

        def write(self, data):
            Unplugged.packets += 1
            if Unplugged.packets > 6:           # the configuration, then five frames
                raise TransportError("the USB device disconnected")
            super().write(data)

    monkeypatch.setattr(run_module, "open_transport", lambda backend, build: Unplugged())
    write_frames(tmp_path, moving_target(frames=8)[0])
    lines = []
    assert run(str(tmp_path), tmp_path / "r.jsonl", backend="usb", log=lines.append) == 1
    line = last_line(lines)
    kept = strict(tmp_path / "r.jsonl")
    assert line.startswith("lanner run: error: the USB device disconnected; before it: "
                           f"{len(kept)} frames")
    assert [r["frame"] for r in kept] == list(range(len(kept))) and len(kept) >= 3
