"""Reading frames: a video file, one image, or a folder of images (sorted by name)."""

import os
from dataclasses import dataclass
from pathlib import Path

import cv2

# FFmpeg's own complaints about a broken file would precede our one-line error; silence them.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

__all__ = ["InputError", "FrameSource", "open_frames"]

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm"}
VIDEO_SUFFIXES = {".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg"}


class InputError(Exception):
    """The input cannot be read; the message says what and where, in one line."""


@dataclass
class FrameSource:
    """Frames of one input, with what is known of it.

    Members
    -------
    path : Path
    count : int or None
        Number of frames, when known beforehand (for the progress bar).
    fps : float or None
        Frame rate: a video's own, or the one given for a folder.
    """
    path: Path
    count: int
    fps: float
    _frames: object

    def __iter__(self):
        return iter(self._frames)


def _read_image(path):
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"{path}: not a readable image")
    return image


def _video_frames(path, capture, count):
    """The frames of a video; an error where one cannot be decoded before the end the container
    announces (a corrupt or cut file), rather than a silently shorter run."""
    try:
        n = 0
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            n += 1
            yield frame
        if n == 0:
            raise InputError(f"{path}: the video has no readable frame")
        if count and n < count:
            raise InputError(f"{path}: frame {n} cannot be decoded, the file is corrupt or cut "
                             f"short ({n} of its {count} frames read)")
    finally:
        capture.release()


def _folder_frames(paths):
    shape = None
    for path in paths:
        image = _read_image(path)
        if shape is not None and image.shape != shape:
            raise InputError(f"{path}: frame size {image.shape[1]}x{image.shape[0]} differs from "
                             f"the first frame's {shape[1]}x{shape[0]}")
        shape = image.shape
        yield image


def open_frames(path, fps=None):
    """Open a video, an image or a folder of images; raise :class:`InputError` if it can't be.

    Frames come as BGR uint8 arrays, lazily (a video is never loaded whole).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if path.is_dir():
        images = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not images:
            raise InputError(f"{path}: the folder holds no image "
                             f"({', '.join(sorted(IMAGE_SUFFIXES))})")
        return FrameSource(path, len(images), fps, _folder_frames(images))
    if path.suffix.lower() in IMAGE_SUFFIXES:
        return FrameSource(path, 1, fps, iter([_read_image(path)]))
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise InputError(f"{path}: not a readable video or image")
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) or None
    video_fps = capture.get(cv2.CAP_PROP_FPS) or None
    return FrameSource(path, count, video_fps or fps, _video_frames(path, capture, count))
