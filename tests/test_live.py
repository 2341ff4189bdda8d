"""Live video in: ``lanner run`` on an MJPEG stream the test serves itself on 127.0.0.1, read
through OpenCV's FFmpeg backend; and the reader's drop counting on a capture the test drives."""

import http.server
import json
import re
import signal
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest

from lanner.host.frames import InputError
from lanner.host.live import LiveFrames

TIMEOUT = 60


class MjpegServer:
    """Serves ``frames`` moving-target JPEGs as multipart/x-mixed-replace, ``interval`` s apart;
    then closes the stream, or with ``stall`` keeps it open and silent."""

    def __init__(self, frames, interval=0.02, stall=False):
        self.sent = 0
        self.release = threading.Event()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                for n in range(frames):
                    image = np.full((96, 320, 3), 170, np.uint8)
                    x = 20 + n % 100
                    image[48, x - 4:x + 5] = 80
                    image[47:50, x] = 80
                    jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])[1]
                    try:
                        self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\n"
                                         b"Content-Length: %d\r\n\r\n" % len(jpeg)
                                         + jpeg.tobytes() + b"\r\n")
                        self.wfile.flush()
                    except (BrokenPipeError, ConnectionResetError):
                        return
                    server.sent += 1
                    time.sleep(interval)
                if stall:
                    server.release.wait(TIMEOUT)

            def log_message(self, *args):
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/stream.mjpg"

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.release.set()
        self.httpd.shutdown()
        self.httpd.server_close()


def lanner(*args):
    return subprocess.Popen([sys.executable, "-m", "lanner.host.cli", *map(str, args)],
                            stderr=subprocess.PIPE, text=True)


def records_of(path):
    text = path.read_text()
    assert text.endswith("\n")
    return [json.loads(line, parse_constant=pytest.fail) for line in text.splitlines()]


def check_drops(records, line):
    """Each record's stream position and drops agree; the summary's dropped counts them all."""
    previous = -1
    for record in records:
        assert record["dropped"] == record["stream_frame"] - previous - 1 >= 0
        previous = record["stream_frame"]
    assert [r["t_s"] for r in records] == sorted(r["t_s"] for r in records)
    dropped = int(re.search(r", (\d+) dropped", line)[1])
    assert dropped >= sum(r["dropped"] for r in records)
    return dropped


def test_a_stream_that_ends(tmp_path):
    out, video = tmp_path / "live.jsonl", tmp_path / "live.mp4"
    with MjpegServer(frames=60) as server:
        process = lanner("run", server.url, "--out", out, "--video", video, "--hfov", "60")
        _, err = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 0 and len(err.splitlines()) == 1, err
    assert err.startswith("lanner run: the stream ended; ")
    records = records_of(out)
    dropped = check_drops(records, err)
    assert len(records) + dropped == server.sent == 60
    assert f"{len(records)} frames, " in err and sum(r["detected"] for r in records) > 0
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == len(records)


def test_a_stream_that_stalls_keeps_what_was_processed(tmp_path):
    out = tmp_path / "live.jsonl"
    with MjpegServer(frames=8, stall=True) as server:
        process = lanner("run", server.url, "--out", out, "--stall-timeout", "1")
        _, err = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 1 and len(err.splitlines()) == 1, err
    assert "no frame for 1 s, the stream stalled; before it: " in err
    records = records_of(out)
    check_drops(records, err)
    assert 1 <= len(records) <= 8 and f"before it: {len(records)} frames" in err


def test_ctrl_c_ends_a_live_run_cleanly(tmp_path):
    out = tmp_path / "live.jsonl"
    partial = tmp_path / "live.jsonl.partial"
    with MjpegServer(frames=100000, interval=0.01) as server:
        process = lanner("run", server.url, "--out", out)
        deadline = time.monotonic() + TIMEOUT
        while not (partial.exists() and partial.read_bytes().count(b"\n") >= 10):
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 130 and len(err.splitlines()) == 1, err
    assert err.startswith("lanner run: interrupted (SIGINT); ")
    records = records_of(out)
    check_drops(records, err)
    assert len(records) >= 10 and not partial.exists()


class GatedCapture:
    """A ``cv2.VideoCapture`` stand-in: each read waits for the test to let a frame through."""

    def __init__(self, frames):
        self.frames, self.gate, self.released = frames, threading.Semaphore(0), False
        self.delivered = threading.Semaphore(0)
        self.n = 0

    def read(self):
        self.gate.acquire()
        if self.n == self.frames:
            return False, None
        self.n += 1
        self.delivered.release()
        return True, np.full((4, 4, 3), self.n, np.uint8)

    def release(self):
        self.released = True

    def let_through(self, count):
        for _ in range(count):
            self.gate.release()
            self.delivered.acquire(timeout=TIMEOUT)
        time.sleep(0.05)          # the reader stores the frame after read returns


def reader(frames, name="gated", camera=False):
    """A gated capture of ``frames`` frames, its reader, and the reader's frames."""
    capture = GatedCapture(frames)
    live = LiveFrames(capture, name, stall_s=5.0, camera=camera)
    return capture, live, iter(live)


def test_the_newest_frame_is_taken_and_the_others_are_counted_dropped():
    capture, live, frames = reader(10)
    capture.let_through(3)                  # the run was busy: frames 0 and 1 are replaced
    first = next(frames)
    assert first.index == 2 and live.dropped == 2
    capture.let_through(1)
    assert next(frames).index == 3
    capture.let_through(6)                  # 4 to 9 arrive; 9 is taken, 4-8 dropped
    assert next(frames).index == 9 and live.dropped == 2 + 5
    capture.gate.release()                  # the end of the stream
    assert list(frames) == [] and live.ending == "the stream ended"
    live.close()
    assert capture.released


def test_a_camera_that_stops_delivering_is_an_error():
    capture, live, frames = reader(1, "/dev/video0", camera=True)
    capture.let_through(1)
    next(frames)
    capture.gate.release()
    with pytest.raises(InputError, match="/dev/video0: the camera stopped delivering frames"):
        next(frames)
    live.close()


def test_a_frame_left_waiting_when_the_run_stops_counts_as_dropped():
    capture, live, frames = reader(3)
    capture.let_through(1)
    next(frames)
    capture.let_through(2)                  # 1 replaced by 2, and 2 never taken
    closer = threading.Thread(target=live.close)
    closer.start()                          # the run stops while the reader waits for a frame
    time.sleep(0.05)
    capture.gate.release()
    closer.join(TIMEOUT)
    assert live.dropped == 2 and capture.released and live.ending is None
