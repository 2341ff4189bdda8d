"""Collision risk from a SARSE estimate: closest point of approach, its uncertainty, an alert.

Straight-line extrapolation of the relative state: ``t_cpa = -p·v / |v|²`` (0 when the aircraft
are already separating) and the miss distance ``|p + v·t_cpa|``. Their uncertainty comes from the
unscented transform of the estimate's covariance through the same function. The alert rule and
its defaults are argued in ``docs/sarse.md``.
"""

from dataclasses import dataclass

import numpy as np

from .sarse import square_root

__all__ = ["AlertRule", "Risk", "closest_approach", "assess"]


def closest_approach(p, v):
    """(t_cpa in s, miss distance in m) of relative position ``p`` and velocity ``v``."""
    p, v = np.asarray(p, float), np.asarray(v, float)
    speed2 = float(v @ v)
    t = max(-float(p @ v) / speed2, 0.0) if speed2 > 1e-12 else 0.0
    return t, float(np.linalg.norm(p + v * t))


@dataclass(frozen=True)
class AlertRule:
    """Alert when the miss distance may be below ``miss_m`` within ``horizon_s``.

    Members
    -------
    miss_m : 152.4 m, the near-mid-air-collision radius (500 ft).
    horizon_s : 35 s, the time threshold of the DAA well-clear definition (RTCA DO-365).
    sigmas : the miss distance counts ``sigmas`` standard deviations smaller (conservative).
    """
    miss_m: float = 152.4
    horizon_s: float = 35.0
    sigmas: float = 2.0

    def __post_init__(self):
        for name in ("miss_m", "horizon_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, not {getattr(self, name)}")
        if self.sigmas < 0:
            raise ValueError(f"sigmas must not be negative, not {self.sigmas}")


@dataclass(frozen=True)
class Risk:
    """Closest approach with standard deviations, and the alert."""
    range_m: float
    tcpa_s: float
    tcpa_std_s: float
    miss_m: float
    miss_std_m: float
    alert: bool


def assess(x, P, rule=AlertRule()):
    """The :class:`Risk` of state ``x`` (relative position, velocity, ...) with covariance ``P``."""
    x, P = np.asarray(x, float), np.asarray(P, float)
    n = len(x)
    # Unscented transform (α = 1, κ = 0: equal weights on 2n points around the mean).
    L = square_root(n * P)
    points = np.vstack([x + L.T, x - L.T])
    values = np.array([closest_approach(s[:3], s[3:6]) for s in points])
    t, miss = closest_approach(x[:3], x[3:6])
    t_std, miss_std = np.sqrt(np.mean((values - [t, miss]) ** 2, axis=0))
    alert = t <= rule.horizon_s and miss - rule.sigmas * miss_std < rule.miss_m
    return Risk(float(np.linalg.norm(x[:3])), t, float(t_std), miss, float(miss_std), bool(alert))
