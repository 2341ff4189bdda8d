"""Constant-velocity Kalman tracker in exact fixed point, the twin of :mod:`lanner.rtl.kalman`.

Three independent filters (image x, image y, wingspan), each with state (position, velocity per
frame) and full 2×2 covariance, white-acceleration process noise ``q`` and measurement noise
``r``. One step per frame: update with the measurement (if any), then predict the next frame.
Every value is a Python int in a documented fixed-point format; every rounding is explicit
(half up: ``(a + 2**(s-1)) >> s``) and every result saturates to its word, raising a flag, rather
than wrapping. :class:`FloatKalman` runs the same equations in float64 as the reference.

Formats (``docs/kalman.md``):

=================  ===========================  =========================
quantity           word                         fraction bits
=================  ===========================  =========================
position, velocity signed 32 (px, px/frame)     :data:`F_POS` = 16
covariance P       signed 32 (px², px²/frame²)  :data:`F_COV` = 8
P00, P11           clamped to [0, :data:`P_MAX`]
q, r               unsigned 24                  :data:`F_COV` = 8
gain K             signed 32                    :data:`F_GAIN` = 24
reciprocal 1/S     unsigned 32                  ``(2**32 - 1) // S``
=================  ===========================  =========================
"""

import enum
from dataclasses import dataclass, field
from typing import NamedTuple

F_POS = 16
F_COV = 8
F_GAIN = 24
WORD = 32
P_MAX = (1 << 24) - 1          # largest variance: 65536 px² (beyond it a track is meaningless)
NOISE_MAX = (1 << 24) - 1
AXES = ("x", "y", "wing")


class Status(enum.IntEnum):
    """Track status, the gateware's 2-bit encoding."""
    IDLE = 0       # no track
    TRACKING = 1   # updated with a measurement this frame
    COASTING = 2   # no measurement this frame: predicted only
    LOST = 3       # too many misses: the track is dropped


def _saturate(value, low, high):
    """Clamp to [low, high]; return (value, whether it was clamped)."""
    if value > high:
        return high, True
    if value < low:
        return low, True
    return value, False


def _word(value):
    return _saturate(value, -(1 << (WORD - 1)), (1 << (WORD - 1)) - 1)


def _variance(value):
    # Rounding may push a variance an LSB below 0: that is floored silently; only overflow flags.
    if value < 0:
        return 0, False
    return _saturate(value, 0, P_MAX)


def _round_shift(value, shift):
    return (value + (1 << (shift - 1))) >> shift


def to_fixed(value, fraction):
    """Nearest fixed-point int of a float (half up)."""
    import math
    return math.floor(value * (1 << fraction) + 0.5)


class Params(NamedTuple):
    """Runtime parameters (raw fixed point, see the module table).

    Members
    -------
    q, q_wing : int
        Process noise (white acceleration, px²/frame⁴) of the position axes and of the wingspan.
    r, r_wing : int
        Measurement noise (px²); 0 counts as 1 LSB.
    v_var : int
        Initial velocity variance of a new track (px²/frame²).
    miss_limit : int
        Misses tolerated in a row before the track is lost (0-255).
    """
    q: int = to_fixed(0.5, F_COV)
    q_wing: int = to_fixed(0.05, F_COV)
    r: int = to_fixed(0.25, F_COV)
    r_wing: int = to_fixed(1.0, F_COV)
    v_var: int = to_fixed(100.0, F_COV)
    miss_limit: int = 5

    def axis(self, n):
        """(q, r) of axis ``n`` (0 x, 1 y, 2 wingspan)."""
        return (self.q_wing, self.r_wing) if n == 2 else (self.q, self.r)


@dataclass
class Axis:
    """One axis: state and covariance, raw fixed point."""
    p: int = 0
    v: int = 0
    p00: int = 0
    p01: int = 0
    p11: int = 0


class Prediction(NamedTuple):
    """One step's output: the prediction for the next frame.

    Members
    -------
    x, y, wing : int
        Predicted positions (F_POS).
    var_x, var_y, var_wing : int
        Their variances P00 (F_COV).
    status : Status
    misses : int
        Misses in a row.
    saturated : int
        Bit n set when a result of axis n was clamped during this step.
    """
    x: int
    y: int
    wing: int
    var_x: int
    var_y: int
    var_wing: int
    status: int
    misses: int
    saturated: int


@dataclass
class Kalman:
    """The bit-exact integer tracker. Call :meth:`step` once per frame."""
    params: Params = field(default_factory=Params)
    axes: list = field(default_factory=lambda: [Axis() for _ in AXES])
    tracking: bool = False
    misses: int = 0

    def step(self, measurement=None):
        """Advance one frame. ``measurement`` is (x, y, wing) in F_POS, or None for a miss."""
        saturated = 0
        if measurement is not None:
            status = Status.TRACKING
            self.misses = 0
            for n, (axis, z) in enumerate(zip(self.axes, measurement)):
                q, r = self.params.axis(n)
                r = max(r, 1)
                if self.tracking:
                    saturated |= self._update(axis, z, r) << n
                else:
                    axis.p, axis.v, axis.p00, axis.p01, axis.p11 = z, 0, r, 0, self.params.v_var
            self.tracking = True
        elif self.tracking:
            self.misses = min(self.misses + 1, 255)
            if self.misses > self.params.miss_limit:
                status = Status.LOST
                self.tracking = False
                self.axes = [Axis() for _ in AXES]
            else:
                status = Status.COASTING
        else:
            status = Status.IDLE
        if self.tracking:
            for n, axis in enumerate(self.axes):
                saturated |= self._predict(axis, self.params.axis(n)[0]) << n
        if status == Status.LOST:
            self.misses = 0
        a = self.axes
        return Prediction(a[0].p, a[1].p, a[2].p, a[0].p00, a[1].p00, a[2].p00,
                          int(status), self.misses, saturated)

    @staticmethod
    def _update(axis, z, r):
        flags = []

        def keep(result):
            value, clamped = result
            flags.append(clamped)
            return value

        s = axis.p00 + r                        # ≤ P_MAX + NOISE_MAX: no overflow
        inv = ((1 << WORD) - 1) // s            # 1/S, 2**24 / S_px² in F_GAIN - F_COV terms
        k0 = keep(_word(_round_shift(axis.p00 * inv, F_COV)))
        k1 = keep(_word(_round_shift(axis.p01 * inv, F_COV)))
        e = keep(_word(z - axis.p))
        axis.p = keep(_word(axis.p + _round_shift(k0 * e, F_GAIN)))
        axis.v = keep(_word(axis.v + _round_shift(k1 * e, F_GAIN)))
        p00 = keep(_variance(axis.p00 - _round_shift(k0 * axis.p00, F_GAIN)))
        p01 = keep(_word(axis.p01 - _round_shift(k0 * axis.p01, F_GAIN)))
        p11 = keep(_variance(axis.p11 - _round_shift(k1 * axis.p01, F_GAIN)))
        axis.p00, axis.p01, axis.p11 = p00, p01, p11
        return int(any(flags))

    @staticmethod
    def _predict(axis, q):
        flags = []

        def keep(result):
            value, clamped = result
            flags.append(clamped)
            return value

        axis.p = keep(_word(axis.p + axis.v))
        p00 = keep(_variance(axis.p00 + 2 * axis.p01 + axis.p11 + _round_shift(q, 2)))
        p01 = keep(_word(axis.p01 + axis.p11 + _round_shift(q, 1)))
        p11 = keep(_variance(axis.p11 + q))
        axis.p00, axis.p01, axis.p11 = p00, p01, p11
        return int(any(flags))


@dataclass
class FloatKalman:
    """The same tracker in float64, in pixels: the reference for the integer model's error."""
    params: Params = field(default_factory=Params)
    state: list = field(default_factory=lambda: [[0.0] * 5 for _ in AXES])
    tracking: bool = False
    misses: int = 0

    def step(self, measurement=None):
        """``measurement`` is (x, y, wing) in pixels or None; returns [(p, P00)] per axis and
        the status."""
        scale = 1 << F_COV
        if measurement is not None:
            status = Status.TRACKING
            self.misses = 0
            for n, z in enumerate(measurement):
                q, r = (v / scale for v in self.params.axis(n))
                r = max(r, 1 / scale)
                st = self.state[n]
                if self.tracking:
                    p, v, p00, p01, p11 = st
                    s = p00 + r
                    k0, k1 = p00 / s, p01 / s
                    e = z - p
                    st[:] = [p + k0 * e, v + k1 * e, p00 - k0 * p00, p01 - k0 * p01,
                             p11 - k1 * p01]
                else:
                    st[:] = [z, 0.0, r, 0.0, self.params.v_var / scale]
            self.tracking = True
        elif self.tracking:
            self.misses += 1
            if self.misses > self.params.miss_limit:
                status = Status.LOST
                self.tracking = False
                self.misses = 0
            else:
                status = Status.COASTING
        else:
            status = Status.IDLE
        if self.tracking:
            for n, st in enumerate(self.state):
                q = self.params.axis(n)[0] / scale
                p, v, p00, p01, p11 = st
                st[:] = [p + v, v, p00 + 2 * p01 + p11 + q / 4, p01 + p11 + q / 2, p11 + q]
        return [(st[0], st[2]) for st in self.state], status
