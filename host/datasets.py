"""Data sets in the layouts their users have, from a local path or an fsspec URL.

* **Halmstad** (Svanström et al., "A dataset for multi-sensor drone detection", Data in Brief
  2021): a folder of ``NAME.mp4`` clips, each with ``NAME_LABELS.csv`` beside it, whose rows are
  ``frame,label,x,y,width,height`` (frame 0-based in decode order; x, y the box's top-left corner
  in pixels; a frame without a target has no row, a frame with several has several).
* **AOT** (the Airborne Object Tracking data set of Amazon Prime Air): a root holding
  ``ImageSets/groundtruth.json`` and the frames ``Images/FLIGHT/IMG_NAME`` (8-bit gray PNG), as
  the challenge's starter kit reads them (``airborne-detection-starter-kit``: ``core/dataset.py``,
  ``core/flight.py``, ``core/frame.py``; cited in ``docs/eval.md``). The JSON is
  ``{"metadata": ..., "samples": {FLIGHT: {"metadata": {"fps", "resolution": {"width",
  "height"}, ...}, "entities": [...]}}}``; an entity is one object in one frame,
  ``{"time", "blob": {"frame", "range_distance_m"}, "id", "bb": [left, top, width, height],
  "labels": {"is_above_horizon"}, "img_name"}``. An entity without ``id`` marks a frame with no
  object; ``range_distance_m`` is NaN for objects that are not the flight's planned intruder.

A location is a local path or any URL that fsspec opens (``file://``, ``memory://``, and the
remote protocols whose fsspec packages are installed, e.g. ``s3://`` with ``s3fs``). Videos at a
remote URL are copied to a temporary local file first, since OpenCV decodes only local files.
Whatever cannot be read raises :class:`DatasetError` with one line that names the file.
"""

import contextlib
import csv
import io
import json
import math
import os
import tempfile
from typing import NamedTuple

import cv2
import fsspec
import numpy as np

from .frames import InputError, open_frames

__all__ = ["DatasetError", "Clip", "halmstad_clips", "read_labels", "open_clip", "aot_flights",
           "check_aot_frames", "read_aot_frame", "GROUND_TRUTH"]

#: Where an AOT root keeps its ground truth.
GROUND_TRUTH = "ImageSets/groundtruth.json"


class DatasetError(Exception):
    """A data set's file cannot be used; the message names it, in one line."""


def _fs(url):
    try:
        return fsspec.core.url_to_fs(str(url))
    except (ImportError, ValueError) as error:
        raise DatasetError(f"{url}: {error}") from None


def _join(url, *parts):
    return "/".join([str(url).rstrip("/"), *parts])


def _name(path):
    return str(path).rstrip("/").rsplit("/", 1)[-1]


def _read(url, what, shown=None):
    """The bytes at ``url``; errors name it as ``shown`` (by default, its file name)."""
    fs, path = _fs(url)
    shown = shown or _name(path)
    try:
        return fs.cat_file(path)
    except FileNotFoundError:
        raise DatasetError(f"{shown}: no such {what}") from None
    except OSError as error:
        raise DatasetError(f"{shown}: cannot be read ({error})") from None


class Clip(NamedTuple):
    """One Halmstad clip: its name (the file's stem) and the URLs of its video and labels."""
    name: str
    video: str
    labels: str


def halmstad_clips(root, pattern="*.mp4"):
    """The clips of a Halmstad folder whose names match ``pattern``, sorted by name."""
    fs, path = _fs(root)
    if not fs.isdir(path):
        raise DatasetError(f"{root}: no such folder")
    clips = []
    for video in sorted(fs.glob(_join(path, pattern))):
        stem = _name(video).rsplit(".", 1)[0]
        clips.append(Clip(stem, fs.unstrip_protocol(video),
                          fs.unstrip_protocol(_join(video.rsplit("/", 1)[0],
                                                    f"{stem}_LABELS.csv"))))
    return clips


def read_labels(url):
    """A Halmstad label file: {frame: [(x, y, width, height), ...]}."""
    name = _name(url)
    text = _read(url, "label file").decode("utf-8", errors="replace")
    rows = csv.DictReader(io.StringIO(text))
    columns = ("frame", "x", "y", "width", "height")
    missing = [c for c in columns if c not in (rows.fieldnames or [])]
    if missing:
        raise DatasetError(f"{name}: not a Halmstad label file: no column "
                           f"{', '.join(missing)} in its header")
    boxes = {}
    for line, row in enumerate(rows, start=2):
        try:
            frame = int(row["frame"])
            box = tuple(float(row[key]) for key in columns[1:])
        except (TypeError, ValueError):
            raise DatasetError(f"{name}: line {line}: frame must be an integer and x, y, width, "
                               f"height numbers, not {','.join(str(row[c]) for c in columns)}"
                               ) from None
        if frame < 0 or not all(map(math.isfinite, box)) or box[2] < 0 or box[3] < 0:
            raise DatasetError(f"{name}: line {line}: frame must be >= 0 and the box finite with "
                               f"a width and height >= 0")
        boxes.setdefault(frame, []).append(box)
    return boxes


@contextlib.contextmanager
def _local_file(url):
    """A local path holding the file at ``url``: itself, or a temporary copy."""
    fs, path = _fs(url)
    if "file" in (fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,)):
        yield path
        return
    handle, local = tempfile.mkstemp(suffix=os.path.splitext(path)[1])
    os.close(handle)
    try:
        try:
            fs.get_file(path, local)
        except FileNotFoundError:
            raise DatasetError(f"{_name(path)}: no such video") from None
        yield local
    finally:
        os.unlink(local)


@contextlib.contextmanager
def open_clip(url):
    """A video's frame rate and frames (BGR), lazily: ``with open_clip(url) as (fps, frames)``.

    A frame that cannot be decoded raises :class:`DatasetError` naming the file.
    """
    name = _name(url)
    with _local_file(url) as local:
        try:
            source = open_frames(local)
        except InputError as error:
            raise DatasetError(str(error).replace(str(local), name)) from None

        def frames():
            try:
                yield from (frame.image for frame in source)
            except InputError as error:
                raise DatasetError(str(error).replace(str(local), name)) from None

        iterator = frames()
        try:
            yield source.fps, iterator
        finally:
            iterator.close()


def _number(value, what, where):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DatasetError(f"{where}: {what} must be a number, not {value!r}")
    return float(value)


def aot_flights(root):
    """The flights of an AOT root, JSON-ready, in the ground truth's order:
    ``{flight: {"fps", "width", "height", "frames": [[frame, image, targets], ...]}}``.

    Frames are in frame order, ``image`` is the frame's path under the root, and ``targets`` is a
    list of ``[id, [left, top, width, height], range_m or None, is_above_horizon or None]``.
    """
    where = _join(root, GROUND_TRUTH)
    try:
        truth = json.loads(_read(where, "ground truth file", where))
    except ValueError as error:
        raise DatasetError(f"{where}: not JSON ({error})") from None
    samples = truth.get("samples") if isinstance(truth, dict) else None
    if not isinstance(samples, dict):
        raise DatasetError(f"{where}: no \"samples\" object of flights")
    flights = {}
    for flight, sample in samples.items():
        here = f"{where}: flight {flight}"
        try:
            metadata, entities = sample["metadata"], sample["entities"]
            fps = _number(metadata["fps"], "fps", here)
            resolution = metadata.get("resolution", {})
        except (KeyError, TypeError):
            raise DatasetError(f"{here}: needs \"metadata\" with \"fps\" and \"entities\"") from None
        if not fps or fps <= 0 or not isinstance(entities, list):
            raise DatasetError(f"{here}: fps must be positive and \"entities\" a list")
        frames = {}
        for n, entity in enumerate(entities):
            spot = f"{here}: entity {n}"
            try:
                number = entity["blob"]["frame"]
                image = entity.get("img_name") or f"{entity['time']}{flight}.png"
            except (KeyError, TypeError):
                raise DatasetError(f"{spot}: needs \"blob\": {{\"frame\"}} and \"img_name\" "
                                   f"or \"time\"") from None
            if isinstance(number, bool) or not isinstance(number, int) or number < 0:
                raise DatasetError(f"{spot}: frame must be a non-negative integer, not {number!r}")
            entry = frames.setdefault(number, [number, f"Images/{flight}/{image}", []])
            if "id" not in entity:
                continue
            box = entity.get("bb")
            if not (isinstance(box, list) and len(box) == 4):
                raise DatasetError(f"{spot}: \"bb\" must be [left, top, width, height], not {box!r}")
            box = [_number(value, "bb", spot) for value in box]
            if None in box:
                raise DatasetError(f"{spot}: \"bb\" must be numbers, not {entity['bb']!r}")
            labels = entity.get("labels") or {}
            entry[2].append([str(entity["id"]), box,
                             _number(entity["blob"].get("range_distance_m"), "range", spot),
                             _number(labels.get("is_above_horizon"), "is_above_horizon", spot)])
        flights[flight] = {"fps": fps, "width": resolution.get("width"),
                           "height": resolution.get("height"),
                           "frames": [frames[number] for number in sorted(frames)]}
    return flights


def check_aot_frames(root, flight, frames):
    """Raise :class:`DatasetError` unless every frame the ground truth names for ``flight`` is
    there (one listing of the flight's folder)."""
    fs, path = _fs(root)
    folder = _join(path, "Images", flight)
    try:
        present = {_name(entry) for entry in fs.ls(folder, detail=False)}
    except FileNotFoundError:
        present = set()
    missing = [image for _, image, _ in frames if _name(image) not in present]
    if missing:
        raise DatasetError(f"{GROUND_TRUTH} names {len(missing)} of the flight's {len(frames)} "
                           f"frames that are not there (first: {missing[0]})")


def read_aot_frame(root, image):
    """One AOT frame (gray uint8) from its path under the root."""
    data = _read(_join(root, image), "frame")
    frame = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if frame is None:
        raise DatasetError(f"{image}: not a readable image")
    return frame
