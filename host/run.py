"""``lanner run``: frames through a device to records, and every record kept however the run ends.

The rules (``docs/run.md``):

* **Records**: one strict-JSON line per frame (no NaN: a non-finite number is a bug and stops
  the run). They go to ``OUT.partial`` beside ``OUT``, line-buffered, so every record written
  is on disk as a whole line the moment the next frame starts, whatever kills the process.
  When the run ends — finished, an error, Ctrl-C, SIGTERM, a live source that stalls or ends —
  the partial file is synced and renamed over ``OUT`` if it holds a record, and removed if it
  holds none: ``OUT`` is then as it was. Only a hard kill (SIGKILL, a power cut) leaves
  ``OUT.partial`` behind. ``--out -`` writes to standard output instead; an ``OUT`` that exists
  and is no regular file (a FIFO, ``/dev/null``) is written directly.
* **Video** (``--video V.mp4``) follows the same rule through ``V.partial.mp4``.
* **Inputs are never written**: an output that is one of the files read (the input, a frame of
  the folder, a scene's truth) is refused before anything runs, as is ``--out`` equal to
  ``--video``.
* **One line** on stderr ends every run: what stopped it (if not the end of the input), how many
  frames were measured and detected, the tracks, the first detection, the frames dropped, why
  nothing was detected when nothing was, and where the results are.
"""

import collections
import itertools
import json
import os
import sys
from pathlib import Path

import cv2

from ..golden.gray import gray as golden_gray
from ..golden.protocol import Error
from ..golden.sarse import CameraModel
from ..golden.system import Config
from . import stop
from .annotate import VideoAnnotator
from .config import apply_overrides, board_build, read_overrides
from .estimate import LEVEL, ThreatEstimator, find_scenario
from .frames import InputError, open_frames
from .session import ConfigError, ProtocolError, Session, VersionError
from .transport import TransportError, open_transport

__all__ = ["run", "RunError", "OutputError", "RecordFile", "VideoFile", "Summary"]


class RunError(Exception):
    """The arguments cannot work together (a usage error, exit code 2); one line."""


def _plural(count, word):
    return f"{count} {word}{'s' * (count != 1)}"


def _log(text):
    print(text, file=sys.stderr, flush=True)


class OutputError(Exception):
    """A record cannot be written (a full disk, a closed pipe, a number JSON cannot hold)."""


class _Partial:
    """An output written beside its target and moved over it at the end (module docstring).
    The partial file is made at once: a place it cannot go fails before the first frame."""

    def __init__(self, path, partial):
        self.path, self.written = Path(path), 0
        self.existed = self.path.exists()
        if self.path.is_dir():
            raise InputError(f"{self.path}: a folder, not a file")
        direct = self.existed and not self.path.is_file()
        self.partial = self.path if direct else self.path.with_name(partial)
        try:
            self.partial.parent.mkdir(parents=True, exist_ok=True)
            if not direct:
                self.partial.touch()
        except OSError as error:        # named as the user gave it
            raise type(error)(error.errno, error.strerror, str(self.path)) from None

    def finish(self):
        """Move the partial file into place (it holds something) or remove it; the name the
        output is under now, or None."""
        if self.partial == self.path:
            return self.path if self.written else None
        if not self.written:
            self.partial.unlink(missing_ok=True)
            return None
        try:
            os.replace(self.partial, self.path)
        except OSError as error:
            raise OutputError(f"{self.path}: cannot be replaced ({error.strerror}); the output "
                              f"is in {self.partial}") from None
        return self.path


class RecordFile(_Partial):
    """The records: ``-`` for standard output, else a path (module docstring).

    Each line goes out in unbuffered writes, as one piece no signal interrupts; should the
    file fail (a full disk), it is cut back to its last whole line.
    """

    def __init__(self, path):
        self.stdout = str(path) == "-"
        self.size, self.failed = 0, False
        if self.stdout:
            self.path, self.partial, self.written, self.existed = "-", None, 0, False
            self.file = sys.stdout
            return
        path = Path(path)
        super().__init__(path, path.name + ".partial")
        self.file = open(self.partial, "wb", buffering=0)

    def write(self, record):
        try:
            line = json.dumps(record, allow_nan=False) + "\n"
        except ValueError:
            raise OutputError(f"the record of frame {record['frame']} holds a number that is not "
                              f"finite, which JSON cannot hold (a bug in lanner)") from None
        with stop.deferred():
            try:
                if self.stdout:
                    self.file.write(line)
                    self.file.flush()
                else:
                    data = memoryview(line.encode())
                    while data:
                        data = data[self.file.write(data):]
            except OSError as error:
                self.failed = True
                if isinstance(error, BrokenPipeError):
                    # Nothing reads standard output any more; Python's own flush at exit must
                    # not complain about it.
                    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                    raise OutputError("standard output was closed") from None
                raise OutputError(f"{self.partial}: {error.strerror}") from None
        self.written += 1
        self.size += len(line)

    def finish(self):
        if self.stdout:
            return "standard output"
        if self.partial != self.path:
            if self.failed:
                self.file.truncate(self.size)
            os.fsync(self.file.fileno())
        self.file.close()
        return super().finish()


class VideoFile(_Partial):
    """The annotated video, through ``NAME.partial.mp4`` (OpenCV picks the container by the
    suffix)."""

    def __init__(self, path, fps):
        path = Path(path)
        super().__init__(path, f"{path.stem}.partial{path.suffix}")
        self.annotator = VideoAnnotator(self.partial, fps)

    def add(self, image, record):
        with stop.deferred():
            self.annotator.add(image, record)
        self.written += 1

    def finish(self):
        self.annotator.close()
        return super().finish()


class Summary:
    """What a run did, for its last line.

    Parameters
    ----------
    config : Config
        The device's configuration (its confirmation rule and blob sizes explain a miss).
    """

    def __init__(self, config=Config()):
        self.config = config
        self.frames = self.measured = self.detected = self.tracks = self.dropped = 0
        self.first = None               # (frame, range_m) of the first detection
        self.searched = self.thresholded = self.candidates = self.rejected = 0
        self._in_track = False

    def add(self, record):
        """Count one record (the JSON form)."""
        self.frames += 1
        self.measured += record["measured"]
        self.dropped += record.get("dropped", 0)
        self.searched += record["sky_rows"] > 0
        self.thresholded += record["global"]["count"] > 0
        self.candidates += record["blob"]["count"] > 0
        self.rejected += "rejected" in record["flags"]
        if record["status"] in ("acquiring", "lost"):
            self._in_track = False
        if record["detected"]:
            self.detected += 1
            self.tracks += not self._in_track
            self._in_track = True
            if self.first is None:
                self.first = (record["frame"], record.get("range_m"))

    def why_not(self):
        """Why nothing was detected, in words (None when something was)."""
        cfg = self.config
        if self.detected or not self.frames:
            return None
        if self.frames < cfg.confirm_n:
            frames = "a single frame" if self.frames == 1 else f"{self.frames} frames"
            return (f"{frames} can never hold a detection: a track is confirmed by "
                    f"measurements in {cfg.confirm_n} of {cfg.confirm_m} frames")
        if not self.searched:
            return "everything was below the horizon: the sky limit left no row to search"
        if not self.thresholded:
            # The marks that were on: the global threshold's (255 marks nothing) and the
            # local contrast's.
            marks = [f"{cfg.c_g} grey levels off its {cfg.k_g}x{cfg.k_g} mean"] * (cfg.c_g < 255)
            marks += [f"{cfg.c_l / 2:g} grey levels off every opposite pair of the 3x3 cells "
                      f"around its own (the local contrast)"] * bool(cfg.polarity_l)
            return ("no candidate passed the threshold: no pixel of the sky was "
                    + (" nor ".join(marks) or "marked (the global threshold's c_g is 255 and "
                                              "the local contrast is off)"))
        if not self.candidates:
            return (f"pixels passed the threshold but never formed a candidate (a blob of at "
                    f"least {cfg.blob_min} pixels within {cfg.blob_max}x{cfg.blob_max})")
        if not self.measured:
            if self.rejected:
                return (f"the candidates' silhouettes grew beyond {cfg.blob_max} px and were "
                        f"rejected as clutter")
            return "candidates were found, but their ROI never held a silhouette"
        return (f"candidates were measured in {_plural(self.measured, 'frame')} but never in "
                f"{cfg.confirm_n} of {cfg.confirm_m} frames running: none was confirmed")

    def line(self):
        """Frames, measured, detected, tracks, first detection, dropped; why nothing was
        detected."""
        parts = [_plural(self.frames, "frame"), f"{self.measured} measured",
                 f"{self.detected} detected", _plural(self.tracks, "track")]
        if self.first is not None:
            frame, range_m = self.first
            parts.append(f"first detection at frame {frame}"
                         + (f" (range {range_m:.0f} m)" if range_m is not None else ""))
        parts.append(f"{self.dropped} dropped")
        why = self.why_not()
        return ", ".join(parts) + (f"; no detection: {why}" if why else "")


def _bearing(record, width, hfov):
    """Horizontal angle of the detection from the optical axis, degrees (pinhole camera)."""
    import math
    if record["x"] is None:
        return None
    focal = (width / 2) / math.tan(math.radians(hfov) / 2)
    return math.degrees(math.atan((record["x"] - (width - 1) / 2) / focal))


def _progress(done, total):
    if sys.stderr.isatty():
        text = f"{done}/{total}" if total else f"{done}"
        print(f"\rframe {text}", end="", file=sys.stderr, flush=True)


def _progress_end(done):
    if done and sys.stderr.isatty():
        print(file=sys.stderr)


def _open_input(spec, fps, stall_s):
    """(FrameSource, Scenario or None) of an input."""
    path = Path(spec)
    scenario = None
    if spec and os.path.isdir(spec):
        scenario = find_scenario(path)
        if scenario and path.resolve() == scenario.folder.resolve():
            path = scenario.folder / "frames"
    source = open_frames(path if scenario else spec,
                         fps=fps or (scenario.fps if scenario else None), stall_s=stall_s)
    if scenario and source.count != len(scenario.ownship):
        source.close()
        raise InputError(f"{scenario.folder}: {_plural(source.count, 'frame')} in frames/ but "
                         f"{_plural(len(scenario.ownship), 'row')} in truth.jsonl (frames left "
                         f"from another scene?)")
    return source, scenario


def _refuse_overwrite(outputs, source, scenario):
    """A :class:`RunError` when an output would write over a file that is read."""
    read = list(source.paths)
    if scenario:
        read += [scenario.folder / "scene.json", scenario.folder / "truth.jsonl"]
    resolved = {p.resolve() for p in read}
    inodes = {(s.st_dev, s.st_ino) for s in map(os.stat, read)}
    named = [(option, Path(path)) for option, path in outputs if path is not None
             and str(path) != "-"]
    for option, path in named:
        exists = path.exists() and (os.stat(path).st_dev, os.stat(path).st_ino) in inodes
        if exists or path.resolve() in resolved:
            raise RunError(f"{option} {path} is an input of this run; refusing to write over it")
    if len(named) == 2 and named[0][1].resolve() == named[1][1].resolve():
        raise RunError(f"--out and --video are the same file, {named[0][1]}")


def _shrink(image, downscale, window):
    height, width = image.shape[:2]
    size = (width // downscale, height // downscale)
    if min(size) < window:
        raise RunError(f"--downscale {downscale} would shrink the {width}x{height} frames to "
                       f"{size[0]}x{size[1]} px, smaller than the detector's {window}-px window")
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def _device_config(board, build, overrides):
    """The configuration for a device's own build (from its INFO): ``ConfigError`` when it is
    not the ``board`` named or cannot run the overrides."""
    if board is not None and build.sizes() != board_build(board).sizes():
        raise ConfigError(f"the device's build ({build}) is not {board}'s ({board_build(board)})")
    try:
        return apply_overrides(build, overrides)
    except ValueError as error:
        raise ConfigError(f"the configuration does not fit the device's build: {error}") \
            from None


def run(spec, out, *, backend="golden", board=None, config_file=None, settings=(), hfov=None,
        fps=None, kind="ukf", video=None, pixels="bgr", downscale=1, stall_s=5.0, log=_log):
    """Run ``lanner run``; log its lines and return its exit code.

    Parameters are those of the command line (``lanner run --help``); ``spec`` is the input as
    given, ``out`` a path or ``-``, ``config_file`` and ``settings`` those of ``--config`` and
    ``--set``.
    """
    try:
        build = board_build(board)
        overrides = read_overrides(config_file, settings)
        # Checked before minutes of Verilator build for sim; for usb against the device's build.
        config = apply_overrides(build, overrides) if backend != "usb" else None
    except ValueError as error:
        log(f"lanner run: error: {error}")
        return 2
    try:
        source, scenario = _open_input(spec, fps, stall_s)
    except InputError as error:
        log(f"lanner run: error: {error}")
        return 1
    try:
        _refuse_overwrite([("--out", out), ("--video", video)], source, scenario)
        if backend == "sim":
            from ..sim.fast import ModelError, is_built, prepare_cache
            try:
                prepare_cache()
            except ModelError as error:
                raise TransportError(str(error)) from None
            if not is_built(build):
                log("lanner run: building the gateware top with Verilator (once; a few minutes)")
        transport = open_transport(backend, build)
    except (RunError, TransportError) as error:
        source.close()
        log(f"lanner run: error: {error}")
        return 2
    records = video_file = None
    try:
        records = RecordFile(out)
        video_file = VideoFile(video, source.fps) if video else None
    except (InputError, OSError) as error:
        # Before any work: a folder in the way, no permission, no such place (/proc/x.mp4).
        transport.close()
        source.close()
        if records is not None:
            records.finish()
        if isinstance(error, OSError):
            raise               # the command line words it (lanner.host.cli.main)
        log(f"lanner run: error: {error}")
        return 1
    hfov = hfov if hfov is not None else (scenario.camera.hfov if scenario else None)
    summary, ending = Summary(config or build.config), None
    try:
        _loop(source, scenario, transport, records, video_file, summary, hfov, kind, pixels,
              downscale, board, config, overrides)
    except stop.Interrupted as signal:
        ending = signal
    except (InputError, ProtocolError, TransportError, RunError, OutputError,
            ConfigError) as error:
        ending = error
    finally:
        _progress_end(summary.frames)
        kept = []
        try:
            with stop.deferred():
                transport.close()
                source.close()
                for output in (records, video_file):
                    try:
                        kept.append(output.finish() if output else None)
                    except OutputError as error:
                        ending = ending or error
                        kept.append(output.partial)
        except stop.Interrupted as signal:
            ending = ending or signal
    # Frames a live source delivered after the last record, or had waiting when it stopped.
    summary.dropped = max(summary.dropped, source.dropped)
    log(_last_line(ending, source, summary, records, video_file, kept, hfov))
    if isinstance(ending, stop.Interrupted):
        return ending.exit_code
    # A configuration the device's build cannot run, a device of another version: usage errors.
    return 2 if isinstance(ending, (RunError, ConfigError, VersionError)) else 1 if ending else 0


def _loop(source, scenario, transport, records, video_file, summary, hfov, kind, pixels,
          downscale, board, config, overrides):
    ownship = scenario.ownship if scenario else []
    # Frames go out through the protocol while their records come back a few frames later.
    sent = collections.deque()

    def frames():
        for frame in source:
            image = _shrink(frame.image, downscale, config.k_g) if downscale > 1 else frame.image
            sent.append(frame._replace(image=image))
            # Gray here is the golden twin of the device's conversion: the same records.
            yield golden_gray(image) if pixels == "gray" and image.ndim == 3 else image

    horizons = itertools.chain(
        (None if own["horizon"] is None else own["horizon"] // downscale for own in ownship),
        itertools.repeat(None))
    session, threat, previous = Session(transport), None, None
    if config is None:          # usb: the device's own build, read from its INFO
        config = summary.config = _device_config(board, session.info(), overrides)
    session.configure(config)
    try:
        for n, result in enumerate(session.run(frames(), horizons)):
            frame = sent.popleft()
            own = ownship[n] if n < len(ownship) else LEVEL
            record = result.as_json()
            if source.live:
                record.update(stream_frame=frame.index, t_s=frame.time, dropped=frame.index - (
                    previous.index + 1 if previous else 0))
            if hfov is not None:
                width = frame.image.shape[1]
                record["bearing_deg"] = _bearing(record, width, hfov)
                if threat is None:
                    camera = CameraModel(width, frame.image.shape[0], hfov)
                    try:
                        threat = ThreatEstimator(camera, source.fps or 10.0, kind)
                    except ValueError as error:      # a video's own frame rate, out of range
                        raise InputError(f"{source.name}: {error}") from None
                dt = frame.time - previous.time if source.live and previous else None
                record.update(threat.step(record, own, dt))
            # A record written is a record counted: a signal during the write (deferred to
            # its end) must not fall between the two.
            with stop.deferred():
                records.write(record)
                summary.add(record)
            if video_file:
                video_file.add(frame.image, record)
            previous = frame
            _progress(summary.frames, source.count)
    except ProtocolError as error:
        if getattr(error, "rejected", None) is Error.OVERSIZE:
            build = session.build
            raise ProtocolError(f"{error} (at most {build.max_width}x{build.max_height}); "
                                f"--downscale shrinks frames to fit", error.rejected) from None
        raise


def _last_line(ending, source, summary, records, video_file, kept, hfov):
    results, video = kept
    where = (f"results {'on' if results == 'standard output' else 'in'} {results}" if results else
             f"{records.path} {'is unchanged' if records.existed else 'not written'}")
    if video_file:
        where += (f", annotated video {video}" if video else
                  f", {video_file.path} {'is unchanged' if video_file.existed else 'not written'}")
    if hfov is None and summary.frames:
        where += "; no --hfov: no bearing, range or collision risk"
    done = f"{summary.line()}; {where}"
    if isinstance(ending, stop.Interrupted):
        return f"lanner run: interrupted ({ending.name}); {done}"
    if ending is not None:
        if not summary.frames:
            return f"lanner run: error: {ending}; {where}"
        return f"lanner run: error: {ending}; before it: {done}"
    if source.ending:
        return f"lanner run: {source.ending}; {done}"
    return f"lanner run: {done}"
