"""Measurement sequences for the Kalman tests: random steps and scenario-like tracks."""

import numpy as np

from lanner.golden.kalman import F_POS, Params, to_fixed


def random_params(rng):
    return Params(q=int(rng.integers(0, 1 << 12)), q_wing=int(rng.integers(0, 1 << 10)),
                  r=int(rng.integers(0, 1 << 12)), r_wing=int(rng.integers(0, 1 << 12)),
                  v_var=int(rng.integers(0, 1 << 20)), miss_limit=int(rng.integers(0, 8)))


def random_steps(rng, count):
    """Random parameters and measurements (positions up to 4096 px, jumps, misses), raw."""
    params = random_params(rng)
    steps = []
    for _ in range(count):
        if rng.random() < 0.2:
            steps.append(None)
        else:
            steps.append(tuple(int(v) for v in rng.integers(-(1 << 28), 1 << 28, 3)))
    return params, steps


def track(positions, wings, drop=()):
    """Raw measurements from float pixel tracks, None on the frames in ``drop``."""
    return [None if n in drop else
            (to_fixed(x, F_POS), to_fixed(y, F_POS), to_fixed(w, F_POS))
            for n, ((x, y), w) in enumerate(zip(positions, wings))]


def scenario_tracks(frames=120, seed=0):
    """Pixel tracks like the encounters: approach, crossing, manoeuvre, dropouts, extremes."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames, dtype=float)
    noise = lambda: rng.normal(0, 0.4, frames)
    approach_wing = 2 + 40 * t / frames
    crossing_x = 100 + 6 * t
    manoeuvre_y = 300 + 40 * np.sin(t / 12)
    return {
        "approach": track(zip(512 + noise(), 256 + noise()), approach_wing + noise()),
        "crossing": track(zip(crossing_x + noise(), 200 + 0.5 * t + noise()), np.full(frames, 8.0)),
        "manoeuvre": track(zip(400 + 3 * t + noise(), manoeuvre_y + noise()), np.full(frames, 12.0)),
        "dropouts": track(zip(300 + 2 * t + noise(), 300 - t + noise()), np.full(frames, 5.0),
                          drop=set(range(30, 34)) | set(range(60, 70)) | {90}),
        "fast, to the edge": track(zip(4095 - 200 * t[:20] + noise()[:20], 150 * t[:20] + noise()[:20]),
                                   np.full(20, 3.0)),
    }


def saturating_steps(rng, count):
    """Extreme measurements and noise: innovations, velocities and variances past their words."""
    top = (1 << 31) - 1
    params = Params(q=(1 << 24) - 1, q_wing=(1 << 24) - 1, r=(1 << 24) - 1, r_wing=1,
                    v_var=(1 << 24) - 1, miss_limit=3)
    steps = []
    for n in range(count):
        if n % 11 == 10:
            steps.append(None)
        else:
            sign = 1 if (n // 3) % 2 else -1
            steps.append((sign * top, -sign * top, int(rng.integers(-top, top))))
    return params, steps
