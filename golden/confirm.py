"""N-of-M track confirmation, the twin of :class:`lanner.rtl.confirm.Confirmation` (a part of
the gateware's per-frame controller, :mod:`lanner.rtl.system`).

A track is confirmed once ``n`` of the last ``m`` frames (this one included) had a measurement,
and stays confirmed until the filter loses it. A frame is a detection when it has a measurement
and its track is confirmed. The measurement history runs on across lost tracks: a new track is
confirmed at once when the frames just before it had measurements enough.
"""

from . import _check

__all__ = ["Confirmation", "MAX_M"]

MAX_M = 8           # frames of history the gateware keeps (the decoder refuses more)


class Confirmation:
    """The confirmation state of one system.

    Parameters
    ----------
    n, m : int
        A track needs measurements in ``n`` of the last ``m`` frames, ``1 <= n <= m <= 8``.
    """

    def __init__(self, n, m):
        _check.positive(n, "n")
        _check.positive(m, "m")
        if m > MAX_M:
            raise ValueError(f"m must be at most {MAX_M}, not {m}")
        if n > m:
            raise ValueError(f"n must be at most m ({m}), not {n}")
        self.n, self.m = n, m
        self.history = 0                    # measurement bits of the last m frames
        self.confirmed = False

    def step(self, measured, tracking):
        """One frame: whether it had a measurement, and whether the filter holds a track after
        it (tracking or coasting). Returns whether the frame is a detection."""
        self.history = (self.history << 1 | bool(measured)) & ((1 << self.m) - 1)
        self.confirmed = bool(tracking) and (
            self.confirmed or bin(self.history).count("1") >= self.n)
        return bool(measured) and self.confirmed
