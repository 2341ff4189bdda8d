"""Reading frames: a video file, one image, a folder of images (sorted by name), a camera or a
stream.

What ``lanner run`` takes (``docs/run.md``): a regular file (an image by its suffix, else a video
OpenCV opens), a folder of images, a camera (a video4linux device ``/dev/videoN``, or its index
``N`` when no file of that name exists) or a stream URL (``rtsp://``, ``http://``, … whatever
OpenCV's FFmpeg backend opens). Anything else — a named pipe, a socket, another device — is a
one-line error before anything is read: OpenCV would wait on a pipe forever.
"""

import contextlib
import os
import re
import stat
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import cv2

# FFmpeg's and OpenCV's own complaints about a broken input would precede our one-line error;
# silence them (unless the user asks for OpenCV's log with OPENCV_LOG_LEVEL).
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
if "OPENCV_LOG_LEVEL" not in os.environ:
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)

__all__ = ["InputError", "Frame", "FrameSource", "open_frames", "native_stderr", "VIDEO_MAJOR"]

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm"}
VIDEO_MAJOR = 81                    # the device major number of video4linux
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")


class InputError(Exception):
    """The input cannot be read; the message says what and where, in one line."""


class Frame(NamedTuple):
    """One frame and where it was in its input.

    Members
    -------
    image : numpy.ndarray
        BGR uint8.
    index : int
        Its number in the input (a live source's frames dropped before it count too).
    time : float or None
        A live frame's capture time, seconds after the source's first frame.
    """
    image: object
    index: int
    time: float = None


@dataclass
class FrameSource:
    """Frames of one input, with what is known of it.

    Members
    -------
    name : str
        The input as given.
    count : int or None
        Number of frames, when known beforehand (for the progress bar).
    fps : float or None
        Frame rate: a video's own, or the one given for a folder.
    paths : tuple of Path
        The files the frames come from (outputs must not overwrite them).
    live : bool
        A camera or a stream: frames come in real time, and some may be dropped.
    """
    name: str
    count: int
    fps: float
    _frames: object
    paths: tuple = ()
    live: bool = False

    def __iter__(self):
        return iter(self._frames)

    @property
    def dropped(self):
        """Frames a live source delivered that the run never took."""
        return getattr(self._frames, "dropped", 0)

    @property
    def ending(self):
        """Why a live source's frames stopped, when they did by themselves ("the stream
        ended"); None for files and while frames come."""
        return getattr(self._frames, "ending", None)

    def close(self):
        """Stop reading (a video is released, a live reader stopped)."""
        close = getattr(self._frames, "close", None)
        if close is not None:
            close()


@contextlib.contextmanager
def native_stderr():
    """Collect what native code (libpng, OpenCV) writes to the process's stderr inside the block
    instead of showing it: the text (``str``) is appended to the yielded list at the end.

    For short calls on the main thread only: other threads' messages would be collected too.
    """
    collected = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield collected
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            collected.append(sink.read().decode(errors="replace").strip())


def _read_image(path):
    with native_stderr() as said:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        why = said[0].splitlines()[-1] if said[0] else ""
        raise InputError(f"{path}: not a readable image" + (f" ({why})" if why else ""))
    return image


def _video_frames(path, capture, count):
    """The frames of a video; an error where one cannot be decoded before the end the container
    announces (a corrupt or cut file), rather than a silently shorter run."""
    try:
        n = 0
        while True:
            ok, image = capture.read()
            if not ok:
                break
            yield Frame(image, n)
            n += 1
        if n == 0:
            raise InputError(f"{path}: the video has no readable frame")
        if count and n < count:
            raise InputError(f"{path}: frame {n} cannot be decoded, the file is corrupt or cut "
                             f"short ({n} of its {count} frames read)")
    finally:
        capture.release()


def _folder_frames(paths):
    shape = None
    for n, path in enumerate(paths):
        image = _read_image(path)
        if shape is not None and image.shape != shape:
            raise InputError(f"{path}: frame size {image.shape[1]}x{image.shape[0]} differs from "
                             f"the first frame's {shape[1]}x{shape[0]}")
        shape = image.shape
        yield Frame(image, n)


def _kind(path):
    """What a path that is no regular file is, in words."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return "a broken link"
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISCHR, "a character device")):
        if test(mode):
            return name
    return "not a file"


def _folder(path, fps):
    images, others = [], []
    for entry in path.iterdir():
        if entry.suffix.lower() in IMAGE_SUFFIXES:
            (images if entry.is_file() else others).append(entry)
    if others:
        other = min(others)
        raise InputError(f"{other}: {_kind(other)}, not an image file")
    if not images:
        frames = path / "frames"
        hint = (f"; its frames/ folder does: a scene folder needs its scene.json and truth.jsonl "
                f"too (an interrupted lanner scene?), or run on {frames}"
                if frames.is_dir() and any(p.suffix.lower() in IMAGE_SUFFIXES
                                           for p in frames.iterdir()) else "")
        raise InputError(f"{path}: the folder holds no image "
                         f"({', '.join(sorted(IMAGE_SUFFIXES))}){hint}")
    images.sort()
    return FrameSource(str(path), len(images), fps, _folder_frames(images), tuple(images))


def _file(path, fps):
    if path.suffix.lower() in IMAGE_SUFFIXES:
        return FrameSource(str(path), 1, fps, iter([Frame(_read_image(path), 0)]), (path,))
    with native_stderr():
        capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise InputError(f"{path}: not a readable video or image")
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) or None
    video_fps = capture.get(cv2.CAP_PROP_FPS) or None
    return FrameSource(str(path), count, video_fps or fps, _video_frames(path, capture, count),
                       (path,))


def open_frames(spec, fps=None, stall_s=5.0):
    """Open an input of ``lanner run`` (module docstring); raise :class:`InputError` if it can't
    be. Frames come as :class:`Frame`, lazily (a video is never loaded whole).

    ``fps``: the frame rate of a folder or image (a video's or a stream's own wins when it has
    one). ``stall_s``: seconds a live source may go without a frame before it counts as stalled.
    """
    spec = str(spec)
    if not spec:
        raise InputError("the input is an empty name")     # Path("") would be "."
    if _URL.match(spec):
        from .live import open_stream
        return open_stream(spec, fps, stall_s)
    path = Path(spec)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        if spec.isdigit():
            from .live import open_camera
            return open_camera(int(spec), fps, stall_s)
        raise InputError(f"{path}: no such file or folder") from None
    except OSError as error:
        raise InputError(f"{path}: cannot read ({error.strerror})") from None
    if stat.S_ISDIR(mode):
        return _folder(path, fps)
    if stat.S_ISREG(mode):
        return _file(path, fps)
    if stat.S_ISCHR(mode) and os.major(path.stat().st_rdev) == VIDEO_MAJOR:
        from .live import open_camera
        return open_camera(path, fps, stall_s)
    raise InputError(f"{path}: {_kind(path)}, not a file, a folder, a camera (/dev/videoN) or a "
                     f"stream URL")
