"""Rendered encounters with ground truth, in place of FlightGear (``lanner scene``).

Point-mass own aircraft and intruder (double integrators) in NED coordinates, a pinhole camera
fixed to NED (looking north, image right = east, image down = down, as in the paper's
experiments) or to the own aircraft's body, a Cessna-172-like intruder made of boxes (11 m high
wing, fuselage, tail; parts brighter and darker than the sky) ray-cast with supersampling so that
targets of 1-3 px have the right coverage, a sky with a gradient and clouds at four contrast
levels, sensor blur and noise. Every frame comes with its truth.
"""

import json
import math
import os
import re
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from ..golden.sarse import rotation
from . import stop

__all__ = ["Camera", "Encounter", "ENCOUNTERS", "CLOUDS", "render_sequence", "write_scene",
           "WINGSPAN"]

WINGSPAN = 11.0     # Cessna 172, m
CLOUDS = ("clear", "low", "medium", "high")
_FRAME_NAME = re.compile(r"\d{5}\.png")

# The intruder as boxes in its body frame (x forward, y right, z down), metres, with a gray shade:
# (centre, half sizes, shade). Seen from below or level, the high wing's underside is in shadow,
# darker than the sky like the fuselage; the sunlit tailplane is brighter.
PARTS = [
    ((0.0, 0.0, 0.0), (4.1, 0.55, 0.65), 70),       # fuselage
    ((0.6, 0.0, -0.75), (0.75, 5.5, 0.12), 95),     # high wing, 11 m
    ((-3.9, 0.0, -0.1), (0.5, 1.7, 0.06), 240),     # horizontal tail
    ((-3.9, 0.0, -0.85), (0.55, 0.05, 0.75), 60),   # fin
    ((0.3, 0.0, 0.85), (0.5, 1.2, 0.25), 50),       # landing gear and struts, seen as a block
]


@dataclass
class Camera:
    """Pinhole camera: resolution and horizontal field of view (degrees)."""
    width: int = 1024
    height: int = 512
    hfov: float = 60.0
    mount: str = "ned"          # "ned" (fixed, looking north) or "body"

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, not {value!r}")
        if not 0 < self.hfov < 180:
            raise ValueError(f"hfov must be between 0 and 180 degrees, not {self.hfov!r}")
        if self.mount not in ("ned", "body"):
            raise ValueError(f"mount must be ned or body, not {self.mount!r}")

    @property
    def focal(self):
        """Focal length in pixels."""
        return (self.width / 2) / math.tan(math.radians(self.hfov) / 2)

    def project(self, p_cam):
        """Image (x, y) of a point in camera coordinates (forward, right, down)."""
        return (self.width - 1) / 2 + self.focal * p_cam[1] / p_cam[0], \
               (self.height - 1) / 2 + self.focal * p_cam[2] / p_cam[0]


@dataclass
class Encounter:
    """Own aircraft and intruder as double integrators (NED, m, m/s, m/s²), from t = 0."""
    name: str
    own_position: tuple = (0.0, 0.0, -300.0)
    own_velocity: tuple = (50.0, 0.0, 0.0)
    own_attitude: tuple = (0.0, 0.0, 0.0)           # roll, pitch, yaw (degrees)
    intruder_position: tuple = (3000.0, 0.0, -300.0)
    intruder_velocity: tuple = (-50.0, 0.0, 0.0)
    intruder_acceleration: tuple = (0.0, 0.0, 0.0)
    own_lateral_acceleration: float = 0.0           # east, m/s², from `manoeuvre_time` on
    manoeuvre_time: float = math.inf

    def state(self, t):
        """(own position, intruder position, intruder heading in radians) at time t."""
        own = np.add(self.own_position, np.multiply(self.own_velocity, t))
        if t > self.manoeuvre_time:
            dt = t - self.manoeuvre_time
            own = own + np.array([0.0, 0.5 * self.own_lateral_acceleration * dt * dt, 0.0])
        v = np.add(self.intruder_velocity, np.multiply(self.intruder_acceleration, t))
        intruder = (np.add(self.intruder_position, np.multiply(self.intruder_velocity, t))
                    + 0.5 * np.multiply(self.intruder_acceleration, t * t))
        return own, intruder, math.atan2(v[1], v[0])

    def own_motion(self, t):
        """The own aircraft's (velocity, acceleration) in NED at time t, as its INS reports them."""
        velocity, acceleration = np.array(self.own_velocity, float), np.zeros(3)
        if t > self.manoeuvre_time:
            acceleration[1] = self.own_lateral_acceleration
            velocity[1] += self.own_lateral_acceleration * (t - self.manoeuvre_time)
        return velocity, acceleration


ENCOUNTERS = {
    "head-on": Encounter("head-on", intruder_position=(3000.0, 0.0, -330.0)),
    # Constant bearing (a collision course) 21.8° left, inside a 60° view.
    "crossing": Encounter("crossing", intruder_position=(2000.0, -800.0, -320.0),
                          intruder_velocity=(0.0, 20.0, 0.0)),
    "overtaking": Encounter("overtaking", intruder_position=(600.0, 30.0, -310.0),
                            intruder_velocity=(30.0, 0.0, 0.0)),
    "head-on-manoeuvre": Encounter("head-on-manoeuvre", own_lateral_acceleration=3.0,
                                   manoeuvre_time=10.0),
}


def _sky(camera, clouds, rng, horizon_row):
    """Gray sky (float, 0-255) with a gradient towards the horizon and fractal clouds."""
    rows = np.arange(camera.height)[:, None]
    sky = 150 + 40 * np.clip(rows / max(horizon_row, 1), 0, 1) ** 2 + np.zeros((1, camera.width))
    if clouds != "clear":
        amplitude = {"low": 10, "medium": 30, "high": 90}[clouds]
        field = np.zeros((camera.height, camera.width))
        for scale in (256, 96, 32, 12):
            small = rng.normal(0, 1, (camera.height // scale + 2, camera.width // scale + 2))
            field += cv2.resize(small, (camera.width, camera.height),
                                interpolation=cv2.INTER_CUBIC) * (scale / 256) ** 0.5
        cover = np.clip((field - 0.3) * 1.5, 0, 1)
        shade = amplitude * (1 if clouds != "high" else np.sign(field - 0.8))
        sky = sky + cover * shade
    ground = rows > horizon_row
    sky = np.where(ground, 90 + 10 * rng.normal(0, 1, sky.shape), sky)
    return sky


def _render_target(camera, p_cam, attitude_cam, supersample):
    """Coverage-weighted shade of the intruder: (x0, y0, coverage, shade) over its window."""
    distance = p_cam[0]
    if distance <= 1.0:
        return None
    cx, cy = camera.project(p_cam)
    half = camera.focal * 7.0 / distance + 2          # the model fits in a 14 m sphere
    x0, y0 = int(math.floor(cx - half)), int(math.floor(cy - half))
    size = int(math.ceil(2 * half)) + 1
    if x0 + size < 0 or y0 + size < 0 or x0 >= camera.width or y0 >= camera.height:
        return None
    s = supersample
    offsets = (np.arange(size * s) + 0.5) / s - 0.5
    u, v = np.meshgrid(x0 + offsets, y0 + offsets)
    rays = np.stack([np.ones_like(u), (u - (camera.width - 1) / 2) / camera.focal,
                     (v - (camera.height - 1) / 2) / camera.focal], axis=-1)
    # Into the intruder's body frame: origin at the camera, minus the intruder's position.
    to_body = attitude_cam.T
    origin = to_body @ (-np.asarray(p_cam))
    directions = rays @ to_body.T
    nearest = np.full(u.shape, np.inf)
    shade = np.zeros(u.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        for centre, halves, gray in PARTS:
            low = (np.subtract(centre, halves) - origin) / directions
            high = (np.add(centre, halves) - origin) / directions
            t_near = np.nanmax(np.minimum(low, high), axis=-1)
            t_far = np.nanmin(np.maximum(low, high), axis=-1)
            hit = (t_far >= t_near) & (t_far > 0) & (t_near < nearest)
            nearest = np.where(hit, t_near, nearest)
            shade = np.where(hit, gray, shade)
    covered = np.isfinite(nearest)
    coverage = covered.reshape(size, s, size, s).mean(axis=(1, 3))
    shaded = (shade * covered).reshape(size, s, size, s).sum(axis=(1, 3)) / (s * s)
    return x0, y0, coverage, shaded


def render_sequence(encounter, camera=Camera(), frames=60, fps=10.0, clouds="clear", seed=0,
                    blur=0.6, noise=2.0, supersample=8):
    """Yield (BGR frame, truth dict) for each frame of an encounter."""
    if clouds not in CLOUDS:
        raise ValueError(f"clouds must be one of {', '.join(CLOUDS)}, not {clouds!r}")
    rng = np.random.default_rng(seed)
    roll, pitch, yaw = (math.radians(a) for a in encounter.own_attitude)
    body_to_ned = rotation(roll, pitch, yaw)
    ned_to_cam = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], float)   # camera looks north
    if camera.mount == "body":
        ned_to_cam = body_to_ned.T
    # The horizon lies below eye level by the dip of a spherical earth, sqrt(2h/R).
    dip = math.sqrt(max(-encounter.own_position[2], 0.0) * 2 / 6.371e6)
    horizon_row = int(round((camera.height - 1) / 2 + camera.focal
                            * math.tan(dip + (pitch if camera.mount == "body" else 0.0))))
    sky = _sky(camera, clouds, rng, horizon_row)
    for n in range(frames):
        t = n / fps
        own, intruder, heading = encounter.state(t)
        relative = intruder - own
        p_cam = ned_to_cam @ relative
        attitude_cam = ned_to_cam @ rotation(0.0, 0.0, heading)
        image = sky.copy()
        target = _render_target(camera, p_cam, attitude_cam, supersample)
        own_velocity, own_acceleration = encounter.own_motion(t)
        truth = {"frame": n, "t": t, "own_ned": own.tolist(), "intruder_ned": intruder.tolist(),
                 "own_velocity_ned": own_velocity.tolist(),
                 "intruder_velocity_ned": np.add(encounter.intruder_velocity, np.multiply(
                     encounter.intruder_acceleration, t)).tolist(),
                 "own_acceleration_ned": own_acceleration.tolist(),
                 "own_attitude_deg": list(encounter.own_attitude),
                 "range_m": float(np.linalg.norm(relative)),
                 "direction_cam": (p_cam / np.linalg.norm(p_cam)).tolist(),
                 "subtended_rad": 2 * math.atan(WINGSPAN / (2 * np.linalg.norm(relative))),
                 "horizon_row": horizon_row, "visible": False, "x": None, "y": None, "wing_px": None}
        if target is not None:
            x0, y0, coverage, shaded = target
            ys, xs = np.mgrid[y0:y0 + coverage.shape[0], x0:x0 + coverage.shape[1]]
            inside = (xs >= 0) & (ys >= 0) & (xs < camera.width) & (ys < camera.height)
            if (coverage * inside).sum() > 0:
                window = image[ys[inside], xs[inside]]
                image[ys[inside], xs[inside]] = (window * (1 - coverage[inside])
                                                 + shaded[inside])
                weight = coverage * inside
                # Apparent span, to a fraction of a pixel: each column counts by its coverage
                # relative to the wing's typical column (edge columns are partly covered).
                column = (coverage * inside).sum(axis=0)
                typical = np.median(column[column > 0]) if (column > 0).any() else 1.0
                truth.update({
                    "visible": True,
                    "x": float((weight * xs).sum() / weight.sum()),
                    "y": float((weight * ys).sum() / weight.sum()),
                    "wing_px": camera.focal * WINGSPAN / p_cam[0],
                    "coverage_px": float(weight.sum()),
                    "rendered_wing_px": float(np.minimum(column / typical, 1.0).sum()),
                })
        if blur > 0:
            image = cv2.GaussianBlur(image, (0, 0), blur)
        image = image + rng.normal(0, noise, image.shape)
        gray = np.clip(np.round(image), 0, 255).astype(np.uint8)
        # A bluish sky: the gray levels above, in BGR with the same luminance ordering.
        bgr = np.stack([np.clip(gray * 1.08, 0, 255), gray, np.clip(gray * 0.92, 0, 255)],
                       axis=-1).astype(np.uint8)
        yield bgr, truth


def write_scene(out_dir, encounter_name="head-on", camera=Camera(), frames=60, fps=10.0,
                clouds="clear", seed=0):
    """Render an encounter into ``out_dir``: frames/NNNNN.png, truth.jsonl, scene.json.

    The scene is rendered into ``out_dir/.partial/`` and replaces the folder's scene (its
    frames/, truth.jsonl and scene.json) only once it is complete: an interrupted or failed
    render leaves the folder as it was, and an older, longer scene leaves no frames behind. A
    frames/ folder holding anything but a scene's frames is refused (ValueError), never
    emptied.
    """
    if encounter_name not in ENCOUNTERS:
        raise ValueError(f"encounter must be one of {', '.join(ENCOUNTERS)}, not {encounter_name!r}")
    if not isinstance(frames, int) or frames < 1:
        raise ValueError(f"frames must be a positive integer, not {frames!r}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, not {fps!r}")
    out_dir = Path(out_dir)
    old_frames = out_dir / "frames"
    if old_frames.is_dir():
        strangers = sorted(p.name for p in old_frames.iterdir() if not _FRAME_NAME.fullmatch(p.name))
        if strangers:
            raise ValueError(f"{old_frames} holds {strangers[0]}, which is not a scene's frame; "
                             f"choose another --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    partial = out_dir / ".partial"
    shutil.rmtree(partial, ignore_errors=True)      # what a killed render left
    (partial / "frames").mkdir(parents=True)
    try:
        encounter = ENCOUNTERS[encounter_name]
        with open(partial / "truth.jsonl", "w") as truth_file:
            for n, (frame, truth) in enumerate(render_sequence(encounter, camera, frames, fps,
                                                               clouds, seed)):
                cv2.imwrite(str(partial / "frames" / f"{n:05d}.png"), frame)
                truth_file.write(json.dumps(truth, allow_nan=False) + "\n")
        # A manoeuvre that never comes (time inf) is null: strict JSON has no Infinity.
        described = {key: None if value == math.inf else value
                     for key, value in asdict(encounter).items()}
        (partial / "scene.json").write_text(json.dumps({
            "encounter": described, "camera": asdict(camera), "frames": frames,
            "fps": fps, "clouds": clouds, "seed": seed, "wingspan_m": WINGSPAN},
            indent=2, allow_nan=False) + "\n")
        with stop.deferred():           # the old scene out and the new one in, in one piece
            if old_frames.is_dir():
                old_frames.rename(partial / "old-frames")
            (partial / "frames").rename(old_frames)
            for name in ("truth.jsonl", "scene.json"):
                os.replace(partial / name, out_dir / name)
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    return out_dir
