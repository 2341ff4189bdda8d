"""Tiny units for the engine's tests: module-level, so that Dask's workers import them by name."""

import os
from pathlib import Path

import numpy as np


class Unusable(Exception):
    """The tests' stand-in for bad input."""


def frames_sum(seed, frames=3, shape=(48, 64)):
    """A few frames of 64×48 noise, summed row by row: a small result that depends on the seed."""
    rng = np.random.default_rng(seed)
    total = np.zeros(shape[0], np.int64)
    for _ in range(frames):
        total += rng.integers(0, 256, shape).sum(axis=1)
    return {"seed": seed, "rows": total, "mean": float(total.mean()) / shape[1]}


def die_once(marker, seed):
    """Kill this very process the first time (the marker file tells), then work."""
    marker = Path(marker)
    if not marker.exists():
        marker.write_text(str(os.getpid()))
        os._exit(1)
    return frames_sum(seed)


def always_die():
    os._exit(1)


def fail_times(counter, times, seed):
    """Raise the first ``times`` calls (counted in a file), then work."""
    counter = Path(counter)
    calls = int(counter.read_text()) if counter.exists() else 0
    counter.write_text(str(calls + 1))
    if calls < times:
        raise RuntimeError(f"attempt {calls + 1} fails\nsecond line of the message")
    return frames_sum(seed)


def unusable(path):
    raise Unusable(f"{path}: not a clip")


def must_not_run():
    raise AssertionError("a resumed unit was run")
