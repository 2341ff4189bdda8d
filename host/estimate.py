"""From result records to threat: SARSE filter per track and collision risk (``lanner run``).

:class:`ThreatEstimator` follows the records of one camera: it starts a filter on a track's first
reported detection, predicts every frame, fuses every detection, and drops the filter when the
track is lost. Own-ship data (INS: acceleration and attitude per frame) comes from a scenario's
``truth.jsonl`` when there is one; otherwise the own aircraft flies straight and level.
"""

import json
from pathlib import Path

import numpy as np

from ..golden.risk import AlertRule, assess
from ..golden.sarse import EKF, UKF, CameraModel, Prior
from .frames import InputError

__all__ = ["ThreatEstimator", "Scenario", "find_scenario", "read_ownship", "ownship_of", "FILTERS",
           "FIELD_OF_VIEW", "FRAME_RATE", "check_range"]

FILTERS = {"ekf": EKF, "ukf": UKF}
#: The detector's measurement noise, as measured on renders (docs/sarse.md): centroid errors of
#: about a pixel, wingspans off by up to two (thin wings fade at range, the sky limit cuts).
DETECTOR = Prior(pixel_std=1.0, wing_px_std=2.0)
#: Measurements rejected in a row before the filter starts again from the current one: a filter
#: that started from a bad first wingspan would otherwise gate out every good measurement.
REJECTS_TO_RESTART = 3
THREAT_FIELDS = ("range_m", "range_std_m", "wingspan_m", "tcpa_s", "tcpa_std_s", "miss_m",
                 "miss_std_m", "alert", "track_age_s")
#: The horizontal fields of view (degrees) and frame rates (frames/s) the estimator is proven on
#: (``tests/test_sarse.py``, every record finite or null); beyond them rounding or overflow wins:
#: near 180° a target a millimetre ahead and metres aside makes the measurement degenerate, and
#: at 10⁻⁷⁷ frames/s the process noise overflows (docs/sarse.md).
FIELD_OF_VIEW = (0.001, 179.0)
FRAME_RATE = (0.001, 1e6)
LEVEL = {"acceleration": (0.0, 0.0, 0.0), "velocity": (0.0, 0.0, 0.0),
         "attitude": (0.0, 0.0, 0.0), "horizon": None}


def check_range(value, bounds, name, unit):
    """``value`` as a float when it lies within ``bounds``; else a ValueError naming them."""
    low, high = bounds
    if not isinstance(value, (int, float)) or not low <= value <= high:
        raise ValueError(f"{name} must be between {low:.15g} and {high:.15g} {unit}, not {value!r}")
    return float(value)


class Scenario:
    """What a ``lanner scene`` folder tells beyond its frames: camera, frame rate, own ship."""

    def __init__(self, folder):
        self.folder = Path(folder)
        try:
            meta = json.loads((self.folder / "scene.json").read_text())
            camera = meta["camera"]
            self.camera = CameraModel(camera["width"], camera["height"],
                                      check_range(camera["hfov"], FIELD_OF_VIEW, "hfov", "degrees"),
                                      camera.get("mount", "ned"))
            self.fps = check_range(meta["fps"], FRAME_RATE, "fps", "frames/s")
        except OSError as error:
            raise InputError(f"{self.folder / 'scene.json'}: cannot read ({error.strerror})") from None
        except (ValueError, KeyError, TypeError) as error:
            raise InputError(f"{self.folder / 'scene.json'}: not a scene description ({error})") \
                from None
        self.ownship = read_ownship(self.folder / "truth.jsonl")


def find_scenario(path):
    """The scene folder of an input (the folder itself or its frames/ subfolder), or None."""
    path = Path(path)
    for folder in (path, path.parent):
        if (folder / "scene.json").is_file() and (folder / "truth.jsonl").is_file():
            return Scenario(folder)
    return None


def ownship_of(truth):
    """The own-ship data of one ``truth.jsonl`` row, as the INS reports it."""
    return {"acceleration": tuple(truth["own_acceleration_ned"]),
            "velocity": tuple(truth["own_velocity_ned"]),
            "attitude": tuple(np.radians(truth.get("own_attitude_deg", (0, 0, 0)))),
            "horizon": truth.get("horizon_row")}


def read_ownship(path):
    """Per-frame own-ship data from a ``lanner scene`` truth JSONL: list of dicts with
    ``acceleration`` and ``velocity`` (NED), ``attitude`` (roll, pitch, yaw in radians) and the
    ``horizon`` image row the host derives from them."""
    frames, n = [], 0
    try:
        with open(path) as file:
            for n, line in enumerate(file):
                frames.append(ownship_of(json.loads(line)))
    except OSError as error:
        raise InputError(f"{path}: cannot read own-ship data ({error.strerror})") from None
    except (ValueError, KeyError, TypeError) as error:
        raise InputError(f"{path}: line {n + 1} is not own-ship data ({error})") from None
    return frames


class ThreatEstimator:
    """Adds ``range_m``, ``tcpa_s``, ``miss_m``, ``alert`` (and more) to each result record.

    Parameters
    ----------
    camera : CameraModel
    fps : float
        Frame rate: the time step between records, unless :meth:`step` is told another.
    kind : str
        ``"ukf"`` or ``"ekf"``.
    prior : Prior
    rule : AlertRule
    """

    def __init__(self, camera, fps, kind="ukf", prior=DETECTOR, rule=AlertRule()):
        self.fps = check_range(fps, FRAME_RATE, "fps", "frames/s")
        check_range(camera.hfov, FIELD_OF_VIEW, "hfov", "degrees")
        if kind not in FILTERS:
            raise ValueError(f"kind must be one of {', '.join(FILTERS)}, not {kind!r}")
        self.camera, self.kind, self.prior, self.rule = camera, kind, prior, rule
        self.filter = None
        # The track's age: frame intervals, counted exactly (3 / 10 is 0.3, 3 × 0.1 is not),
        # plus the seconds of the steps given a time of their own.
        self.track_frames, self.track_seconds = 0, 0.0
        self.rejected = 0

    def step(self, record, ownship=LEVEL, dt=None):
        """The threat fields for one record (JSON form); ``None`` values while there is no track.

        ``dt``: seconds since the previous record, when not one frame interval (a live source's
        timestamps).
        """
        cam_from_ned = self.camera.cam_from_ned(ownship["attitude"])
        if record["status"] in ("acquiring", "lost"):
            self.filter = None
        elif self.filter is not None:
            self.filter.predict(1 / self.fps if dt is None else dt, ownship["acceleration"])
            if dt is None:
                self.track_frames += 1
            else:
                self.track_seconds += dt
        if record["detected"]:
            if self.filter is not None:
                accepted = self.filter.update(record["x"], record["y"], record["wing_px"],
                                              cam_from_ned).accepted
                self.rejected = 0 if accepted else self.rejected + 1
            if self.filter is None or self.rejected >= REJECTS_TO_RESTART:
                self.filter = FILTERS[self.kind](self.camera, self.prior)
                self.filter.initialise(record["x"], record["y"], record["wing_px"], cam_from_ned,
                                       ownship["velocity"])
                self.track_frames, self.track_seconds, self.rejected = 0, 0.0, 0
        if self.filter is None:
            return dict.fromkeys(THREAT_FIELDS, None) | {"alert": False}
        est = self.filter.estimate
        risk = assess(est.x, est.P, self.rule)
        return {"range_m": risk.range_m, "range_std_m": float(np.sqrt(np.trace(est.P[:3, :3]))),
                "wingspan_m": est.wingspan_m, "tcpa_s": risk.tcpa_s, "tcpa_std_s": risk.tcpa_std_s,
                "miss_m": risk.miss_m, "miss_std_m": risk.miss_std_m, "alert": risk.alert,
                "track_age_s": self.track_frames / self.fps + self.track_seconds}

