"""Rendered encounters with ground truth, in place of FlightGear (``lanner scene``).

Point-mass own aircraft and intruder (double integrators) in NED coordinates, a pinhole camera
fixed to NED (looking north, image right = east, image down = down, as in the paper's
experiments) or to the own aircraft's body, a Cessna-172-like intruder made of boxes (11 m high
wing, fuselage, tail; parts brighter and darker than the sky) rasterised with supersampling so
that targets of 1-3 px have the right coverage, in front of a sky, clouds and ground drawn after real
frames (:mod:`lanner.host.sky`), through sensor blur, noise and optionally block compression.
Every frame comes with its truth, including what is behind the intruder (``background``: clear
sky, cloud or ground).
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
from .sky import Sky, sensor

__all__ = ["Camera", "Encounter", "ENCOUNTERS", "CLOUDS", "TARGET_SKIES", "render_sequence",
           "write_scene", "WINGSPAN"]

WINGSPAN = 11.0     # Cessna 172, m
THINNEST_M = 0.1    # the model's thinnest part (the fin), m
CLOUDS = ("clear", "low", "medium", "high")
TARGET_SKIES = ("any", "clear", "cloud")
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


#: The eight corners of a unit box.
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


def _inset(polygon, distance):
    """A convex polygon (N×2) with every edge moved ``distance`` inward."""
    area = np.sum(polygon[:, 0] * np.roll(polygon[:, 1], -1)
                  - np.roll(polygon[:, 0], -1) * polygon[:, 1])
    lines = []
    for p, q in zip(polygon, np.roll(polygon, -1, axis=0)):
        edge = q - p
        length = math.hypot(*edge)
        if length > 1e-9:
            inward = math.copysign(1.0, area) * np.array([-edge[1], edge[0]]) / length
            lines.append((p + distance * inward, edge / length))
    corners = []
    for (p1, d1), (p2, d2) in zip(lines[-1:] + lines[:-1], lines):
        cross = d1[0] * d2[1] - d1[1] * d2[0]
        t = ((p2 - p1)[0] * d2[1] - (p2 - p1)[1] * d2[0]) / cross if abs(cross) > 1e-9 else None
        corners.append(p2 if t is None else p1 + t * d1)
    return np.array(corners)


def _render_target(camera, p_cam, attitude_cam, supersample):
    """Coverage-weighted shade of the intruder: (x0, y0, coverage, shade) over its window.

    Each part's projected outline (the convex hull of its corners) is filled on a grid of
    ``s × s`` samples a pixel, far parts first, so that nearer ones cover them. OpenCV's fill
    takes in both edge samples, so each outline is first moved half a sample inward: the
    coverage is then that of ray casting (within 0.1 %, 3 % for the nearest face-on views).
    """
    distance = p_cam[0]
    if distance <= 1.0:
        return None
    cx, cy = camera.project(p_cam)
    half = camera.focal * 7.0 / distance + 1          # the model fits in a 14 m sphere
    x0, y0 = int(math.floor(cx - half)), int(math.floor(cy - half))
    size = int(math.ceil(2 * half)) + 1
    if x0 + size < 0 or y0 + size < 0 or x0 >= camera.width or y0 >= camera.height:
        return None
    # At least three samples across the thinnest part (the 0.1 m fin), else a far target's
    # coverage flickers from frame to frame with its sub-pixel position (0.09 to 0.47 px² at
    # 4 km with 8 samples a pixel).
    s = max(supersample, min(math.ceil(3 * distance / (camera.focal * THINNEST_M)), 96))
    parts = []
    for index, (centre, halves, _) in enumerate(PARTS):
        corners = (np.asarray(centre) + _CORNERS * halves) @ attitude_cam.T + p_cam
        if (corners[:, 0] <= 1.0).any():
            continue                                   # a part reaching behind the camera
        u = (camera.width - 1) / 2 + camera.focal * corners[:, 1] / corners[:, 0]
        v = (camera.height - 1) / 2 + camera.focal * corners[:, 2] / corners[:, 0]
        samples = np.stack([(u - x0 + 0.5) * s - 0.5, (v - y0 + 0.5) * s - 0.5], axis=1)
        outline = _inset(cv2.convexHull(samples.astype(np.float32))[:, 0, :].astype(float), 0.5)
        parts.append((corners[:, 0].mean(), index, np.round(outline * 16).astype(np.int32)))
    canvas = np.zeros((size * s, size * s), np.uint8)          # part index + 1, 0 for sky
    for _, index, outline in sorted(parts, key=lambda part: -part[0]):
        cv2.fillConvexPoly(canvas, outline, index + 1, lineType=cv2.LINE_8, shift=4)
    shades = np.array([0.0] + [gray for _, _, gray in PARTS])
    coverage = (canvas > 0).reshape(size, s, size, s).mean(axis=(1, 3))
    shaded = shades[canvas].reshape(size, s, size, s).sum(axis=(1, 3)) / (s * s)
    return x0, y0, coverage, shaded


def render_sequence(encounter, camera=Camera(), frames=60, fps=10.0, clouds="clear", seed=0,
                    blur=0.6, noise=2.0, supersample=8, start=0.0, target_sky="any", quality=None):
    """(BGR frame, truth dict) for each frame of an encounter, as an iterator.

    Frame ``n`` shows time ``start + n / fps``. ``target_sky``: ``any`` (the clouds where they
    fall), ``clear`` (clear sky around the intruder's path, cloud edges elsewhere) or ``cloud``
    (a cloud behind its whole path). ``quality`` (1-100) compresses each frame as a JPEG of that
    quality (a video codec's block artefacts and flattened noise; 60 looks like the Halmstad
    clips' H.264). Arguments are checked here, before the first frame.
    """
    if clouds not in CLOUDS:
        raise ValueError(f"clouds must be one of {', '.join(CLOUDS)}, not {clouds!r}")
    if target_sky not in TARGET_SKIES:
        raise ValueError(f"target_sky must be one of {', '.join(TARGET_SKIES)}, not {target_sky!r}")
    if quality is not None and (isinstance(quality, bool) or not isinstance(quality, int)
                                or not 1 <= quality <= 100):
        raise ValueError(f"quality must be an integer from 1 to 100, not {quality!r}")
    return _frames(encounter, camera, frames, fps, clouds, seed, blur, noise, supersample, start,
                   target_sky, quality)


def _frames(encounter, camera, frames, fps, clouds, seed, blur, noise, supersample, start,
            target_sky, quality):
    rng = np.random.default_rng(seed)
    roll, pitch, yaw = (math.radians(a) for a in encounter.own_attitude)
    body_to_ned = rotation(roll, pitch, yaw)
    ned_to_cam = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], float)   # camera looks north
    if camera.mount == "body":
        ned_to_cam = body_to_ned.T
    # The horizon lies below eye level by the dip of a spherical earth, sqrt(2h/R).
    altitude = max(-encounter.own_position[2], 0.0)
    dip = math.sqrt(altitude * 2 / 6.371e6)
    horizon_row = int(round((camera.height - 1) / 2 + camera.focal
                            * math.tan(dip + (pitch if camera.mount == "body" else 0.0))))
    times = [start + n / fps for n in range(frames)]
    track = []
    for t in times:
        own, intruder, _ = encounter.state(t)
        p_cam = ned_to_cam @ (intruder - own)
        if p_cam[0] > 1.0:
            track.append((*camera.project(p_cam), t - start))
    sky = Sky(camera.width, camera.height, camera.focal, clouds, rng, horizon_row, altitude,
              frames / fps, track, target_sky if track else "any")
    for n, t in enumerate(times):
        own, intruder, heading = encounter.state(t)
        relative = intruder - own
        p_cam = ned_to_cam @ relative
        attitude_cam = ned_to_cam @ rotation(0.0, 0.0, heading)
        image = sky.background(t - start, own[0] - encounter.own_position[0])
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
                 "horizon_row": horizon_row, "visible": False, "x": None, "y": None, "wing_px": None,
                 "background": None}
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
                x, y = float((weight * xs).sum() / weight.sum()), float((weight * ys).sum() / weight.sum())
                truth.update({
                    "visible": True, "x": x, "y": y,
                    "wing_px": camera.focal * WINGSPAN / p_cam[0],
                    "coverage_px": float(weight.sum()),
                    "rendered_wing_px": float(np.minimum(column / typical, 1.0).sum()),
                    # What is behind the intruder: ground, cloud or clear sky.
                    "background": "ground" if y > horizon_row else
                                  "cloud" if sky.cover_at(x, y, t - start) > 0.5 else "clear",
                })
        gray = sensor(image, rng, blur, noise, quality)
        # A bluish sky: the gray levels above, in BGR with the same luminance ordering.
        bgr = cv2.merge([cv2.convertScaleAbs(gray, alpha=1.08), gray,
                         cv2.convertScaleAbs(gray, alpha=0.92)])
        yield bgr, truth


def write_scene(out_dir, encounter_name="head-on", camera=Camera(), frames=60, fps=10.0,
                clouds="clear", seed=0, **options):
    """Render an encounter into ``out_dir``: frames/NNNNN.png, truth.jsonl, scene.json.

    ``options``: :func:`render_sequence`'s ``start``, ``target_sky`` and ``quality``.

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
    encounter = ENCOUNTERS[encounter_name]
    rendered = render_sequence(encounter, camera, frames, fps, clouds, seed, **options)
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
        with open(partial / "truth.jsonl", "w") as truth_file:
            for n, (frame, truth) in enumerate(rendered):
                cv2.imwrite(str(partial / "frames" / f"{n:05d}.png"), frame)
                truth_file.write(json.dumps(truth, allow_nan=False) + "\n")
        # A manoeuvre that never comes (time inf) is null: strict JSON has no Infinity.
        described = {key: None if value == math.inf else value
                     for key, value in asdict(encounter).items()}
        (partial / "scene.json").write_text(json.dumps({
            "encounter": described, "camera": asdict(camera), "frames": frames,
            "fps": fps, "clouds": clouds, "seed": seed, "wingspan_m": WINGSPAN} | options,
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
