"""Measurements of a scenario encounter straight from its geometry (no rendering), with noise."""

import numpy as np

from lanner.golden.sarse import CameraModel
from lanner.host.scene import ENCOUNTERS, WINGSPAN

CAMERA = CameraModel(1024, 512, 60.0)


def measurements(name, fps=10.0, start=0.0, seconds=None, seed=0, pixel_std=0.5, wing_std=1.0,
                 wingspan=WINGSPAN):
    """Per frame: (t, (u, v, wing_px), own velocity, own acceleration, true relative state).

    Runs from ``start`` until the intruder is 200 m away or leaves the view (or for ``seconds``).
    """
    encounter = ENCOUNTERS[name]
    rng = np.random.default_rng(seed)
    frames, n = [], 0
    while True:
        t = start + n / fps
        own, intruder, _ = encounter.state(t)
        p = intruder - own
        if (seconds is not None and t >= start + seconds) or (seconds is None
                                                               and np.linalg.norm(p) < 200):
            return frames
        v_own, a_own = encounter.own_motion(t)
        v = np.add(encounter.intruder_velocity, np.multiply(encounter.intruder_acceleration, t))
        image = CAMERA.project(p, np.eye(3))
        if image is None or not 0 <= image[0] < CAMERA.width:
            return frames
        u, v_img = image
        z = (u + rng.normal(0, pixel_std), v_img + rng.normal(0, pixel_std),
             CAMERA.focal * wingspan / p[0] + rng.normal(0, wing_std))
        frames.append((t, z, v_own, a_own, np.concatenate([p, v - v_own, [wingspan]])))
        n += 1


def track(kind, frames, fps=10.0, **prior):
    """Run a filter over ``frames``; yield (t, estimate, true state) per frame."""
    from lanner.golden.sarse import EKF, UKF, Prior
    filter_ = {"ekf": EKF, "ukf": UKF}[kind](CAMERA, Prior(**prior))
    for n, (t, z, v_own, a_own, truth) in enumerate(frames):
        if n == 0:
            filter_.initialise(*z, own_velocity=v_own)
        else:
            filter_.predict(1 / fps, a_own)
            filter_.update(*z)
        yield t, filter_.estimate, truth


def true_cpa_time(name, step=0.01):
    """When the encounter's own and intruder trajectories come closest (s), by searching them at
    ``step`` intervals: the truth for estimated times to closest approach, independent of the
    closed form in :func:`lanner.golden.risk.closest_approach`."""
    encounter = ENCOUNTERS[name]
    times = np.arange(0.0, 120.0, step)
    separation = [np.linalg.norm(np.subtract(*encounter.state(t)[:2])) for t in times]
    return float(times[int(np.argmin(separation))])
