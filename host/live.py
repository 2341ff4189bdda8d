"""Live video in: a camera or a stream, taken in real time (``docs/run.md``).

A reader thread takes each frame as the backend delivers it and keeps only the newest; the run
takes the newest whenever it is ready for the next. So the run never falls behind the camera:
a frame replaced before the run took it is *dropped*, and counted (each :class:`Frame` carries
its number in the stream, so the frames dropped before it are the gap to the previous one). The
frame's time is taken as it arrives.

A live source ends in one of three ways, each one line for the user: the run stops it (Ctrl-C,
SIGTERM), the stream ends (the server closes it: :attr:`LiveFrames.ending`), or no frame comes
for ``stall_s`` seconds, or a camera stops delivering (an :class:`InputError`). OpenCV's own
read and open timeouts are set to the same limit, so that the reader is never stuck in FFmpeg.
"""

import sys
import threading
import time

import cv2

from .frames import Frame, FrameSource, InputError

__all__ = ["LiveFrames", "open_camera", "open_stream"]


class LiveFrames:
    """The newest frame of a ``cv2.VideoCapture``, read by a thread of its own.

    Parameters
    ----------
    capture : cv2.VideoCapture
        Opened; from now on only the reader thread touches it (and releases it).
    name : str
        For messages.
    stall_s : float
        Seconds without a frame before the source counts as stalled.
    camera : bool
        A camera that stops delivering is an error; a stream that ends is its end.

    Members
    -------
    dropped : int
        Frames delivered that the run never took.
    ending : str or None
        "the stream ended" once it has.
    """

    def __init__(self, capture, name, stall_s, camera):
        self.capture, self.name, self.stall_s, self.camera = capture, name, stall_s, camera
        self.ending = None
        self._overwritten = 0
        self._newest = None
        self._stopped = None            # why the reader stopped: "ended", "stalled", "stop"
        self._stop = threading.Event()
        self._ready = threading.Condition()
        self._reader = threading.Thread(target=self._read, name=f"lanner-live-{name}",
                                        daemon=True)
        self._reader.start()

    def _read(self):
        start, n = None, 0
        try:
            while not self._stop.is_set():
                asked = time.monotonic()
                ok, image = self.capture.read()
                now = time.monotonic()
                with self._ready:
                    if not ok:
                        # FFmpeg's read timeout ends a read of a stalled stream as a failure.
                        self._stopped = self._stopped or (
                            "stalled" if now - asked >= 0.9 * self.stall_s else "ended")
                        self._ready.notify_all()
                        return
                    start = now if start is None else start
                    self._overwritten += self._newest is not None
                    self._newest = Frame(image, n, now - start)
                    n += 1
                    self._ready.notify_all()
        finally:
            self.capture.release()

    @property
    def dropped(self):
        with self._ready:
            return self._overwritten + (self._newest is not None and self._stopped == "stop")

    def __iter__(self):
        while True:
            with self._ready:
                self._ready.wait_for(lambda: self._newest is not None or self._stopped,
                                     timeout=self.stall_s)
                frame, self._newest = self._newest, None
                stopped = self._stopped
            if frame is not None:
                yield frame
            elif stopped == "ended" and not self.camera:
                self.ending = "the stream ended"
                return
            elif stopped == "ended":
                raise InputError(f"{self.name}: the camera stopped delivering frames "
                                 f"(unplugged?)")
            else:
                raise InputError(f"{self.name}: no frame for {self.stall_s:g} s, the "
                                 f"{'camera' if self.camera else 'stream'} stalled")

    def close(self):
        """Stop the reader; it releases the capture once its read returns (within stall_s)."""
        with self._ready:
            self._stopped = self._stopped or "stop"
        self._stop.set()
        self._reader.join(self.stall_s + 1.0)


def _timeouts(stall_s):
    ms = int(stall_s * 1000)
    return [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms]


def _live(capture, name, fps, stall_s, camera):
    own_fps = capture.get(cv2.CAP_PROP_FPS)
    rate = own_fps if 0 < own_fps < 1000 else fps
    return FrameSource(name, None, rate, LiveFrames(capture, name, stall_s, camera), live=True)


def open_camera(device, fps=None, stall_s=5.0):
    """A camera: a video4linux device path or an index."""
    name = str(device) if not isinstance(device, int) else f"camera {device}"
    backend = cv2.CAP_V4L2 if sys.platform.startswith("linux") else cv2.CAP_ANY
    capture = cv2.VideoCapture(device if isinstance(device, int) else str(device), backend,
                               _timeouts(stall_s))
    if not capture.isOpened():
        raise InputError(f"{name}: the camera cannot be opened (no such camera, busy, or no "
                         f"permission)")
    return _live(capture, name, fps, stall_s, camera=True)


def open_stream(url, fps=None, stall_s=5.0):
    """A stream URL, through OpenCV's FFmpeg backend."""
    capture = cv2.VideoCapture(url, cv2.CAP_FFMPEG, _timeouts(stall_s))
    if not capture.isOpened():
        raise InputError(f"{url}: the stream cannot be opened (no answer within {stall_s:g} s, "
                         f"or not a video FFmpeg reads)")
    return _live(capture, url, fps, stall_s, camera=False)
