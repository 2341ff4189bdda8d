"""SARSE: subtended-angle relative state estimation (``docs/sarse.md``), in floating point.

The result records give, per frame, the intruder's image position and wingspan in pixels. With a
pinhole camera they are the direction ``d`` of the intruder and the angle ``φ`` its wingspan
subtends. An extended and an unscented Kalman filter estimate the relative state

    x = [p_N, p_E, p_D, v_N, v_E, v_D, b]

(intruder minus own aircraft, NED, m and m/s, and the wingspan b in m) with the intruder as a
double integrator driven by white acceleration noise and the own aircraft's acceleration, known
from its INS, as an input. Measurement: image coordinates (u, v) and φ as the wingspan in pixels, ``w = f·b / x_c`` (x_c the
depth along the optical axis): the pinhole form of ``φ = 2·atan(b / 2r)``, which stays exact off
the optical axis, where φ at the image centre would be off by ``1 / cos`` of the bearing.

Observability (``docs/sarse.md``): without an own-ship manoeuvre, scaling p, v and b together
leaves every measurement unchanged, so range comes only from the wingspan prior; bearing, φ and
their rates still fix the time to collision. A lateral manoeuvre makes range observable.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraModel", "Prior", "Estimate", "EKF", "UKF", "direction", "subtended_angle",
           "rotation", "square_root"]

N_STATE = 7
MIN_WING_PX = 2.0       # the smallest wingspan a track starts from (the paper's 2 px)


def rotation(roll, pitch, yaw):
    """Body-to-NED rotation matrix from Euler angles (radians, ZYX)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]])


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera: image size, horizontal field of view (degrees), mounting.

    The camera frame is (forward, right, down). ``cam_from_body`` rotates body vectors into it
    (identity: looking along the nose); with ``mount="ned"`` the camera is fixed to NED looking
    north, as in the paper's experiments, and attitude is ignored.
    """
    width: int
    height: int
    hfov: float
    mount: str = "ned"
    cam_from_body: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"camera size must be positive, not {self.width}x{self.height}")
        if not 0 < self.hfov < 180:
            raise ValueError(f"hfov must be between 0 and 180 degrees, not {self.hfov}")
        if self.mount not in ("ned", "body"):
            raise ValueError(f"mount must be 'ned' or 'body', not {self.mount!r}")

    @property
    def focal(self):
        """Focal length in pixels."""
        return (self.width / 2) / math.tan(math.radians(self.hfov) / 2)

    def cam_from_ned(self, attitude=(0.0, 0.0, 0.0)):
        """Rotation NED → camera for the own aircraft's (roll, pitch, yaw) in radians."""
        if self.mount == "ned":
            return np.eye(3)
        return np.asarray(self.cam_from_body) @ rotation(*attitude).T

    def project(self, p_ned, cam_from_ned):
        """Image (u, v) of a relative position; None behind the camera."""
        p = cam_from_ned @ p_ned
        if p[0] <= 0:
            return None
        return np.array([(self.width - 1) / 2 + self.focal * p[1] / p[0],
                         (self.height - 1) / 2 + self.focal * p[2] / p[0]])


def direction(camera, u, v, cam_from_ned=np.eye(3)):
    """The unit direction ``d`` (NED) of image point (u, v)."""
    ray = np.array([camera.focal, u - (camera.width - 1) / 2, v - (camera.height - 1) / 2])
    return cam_from_ned.T @ (ray / np.linalg.norm(ray))


def subtended_angle(camera, wing_px):
    """The angle φ (rad) a wingspan of ``wing_px`` pixels subtends at the image centre."""
    return 2 * math.atan(wing_px / (2 * camera.focal))


@dataclass(frozen=True)
class Prior:
    """Initial uncertainty and noise (defaults argued in ``docs/sarse.md``).

    Members
    -------
    wingspan, wingspan_std : general-aviation wingspan prior, m (Cessna 152 10.1 m to Cirrus SR22
        11.7 m and light twins near 13 m).
    velocity_std : the intruder's velocity per axis, m/s (about general-aviation cruise speed,
        around zero: the relative velocity's prior is minus the own velocity).
    acceleration_std : intruder's white acceleration noise, m/s².
    pixel_std, wing_px_std : measurement noise, px.
    gate : Mahalanobis distance² beyond which a measurement is an outlier (χ²₃ at 99.9 %).
    """
    wingspan: float = 11.0
    wingspan_std: float = 2.0
    velocity_std: float = 40.0
    acceleration_std: float = 1.0
    pixel_std: float = 0.5
    wing_px_std: float = 1.0
    gate: float = 16.27


@dataclass
class Estimate:
    """State mean and covariance, and whether the last measurement was used."""
    x: np.ndarray
    P: np.ndarray
    accepted: bool = True

    @property
    def range_m(self):
        return float(np.linalg.norm(self.x[:3]))

    @property
    def wingspan_m(self):
        return float(self.x[6])


def _measure(camera, x, cam_from_ned):
    """(u, v, log of the wingspan in px) of state x."""
    p = cam_from_ned @ x[:3]
    forward = max(p[0], 1e-3)       # sigma points behind the camera stay finite
    return np.array([(camera.width - 1) / 2 + camera.focal * p[1] / forward,
                     (camera.height - 1) / 2 + camera.focal * p[2] / forward,
                     math.log(camera.focal * max(x[6], 1e-3) / forward)])


def _transition(dt):
    F = np.eye(N_STATE)
    F[:3, 3:6] = dt * np.eye(3)
    return F


class _Filter:
    """What the EKF and UKF share: initialisation, prediction, the measurement model."""

    def __init__(self, camera, prior=Prior()):
        self.camera, self.prior = camera, prior
        self.estimate = None

    def _measurement(self, u, v, wing_px, x, cam_from_ned):
        """The measurement vector (u, v, log w) and its covariance at state ``x``.

        The wingspan enters as its logarithm, ``log w = log f + log b - log x_c``: far closer to
        linear in range than ``w`` itself, so that one update of a far, uncertain target cannot
        overshoot to or behind the camera. Its noise, σ_w / w, is taken at the predicted ``w``
        (at the measured one, larger measurements would weigh more and bias the wingspan).
        """
        pr = self.prior
        predicted = math.exp(_measure(self.camera, x, cam_from_ned)[2])
        log_std = pr.wing_px_std / max(predicted, MIN_WING_PX)
        return (np.array([u, v, math.log(max(wing_px, MIN_WING_PX / 2))]),
                np.diag([pr.pixel_std ** 2, pr.pixel_std ** 2, log_std ** 2]))

    def initialise(self, u, v, wing_px, cam_from_ned=np.eye(3), own_velocity=(0.0, 0.0, 0.0)):
        """Start from one measurement, the wingspan prior and the own velocity (NED, m/s)."""
        pr, camera = self.prior, self.camera
        d = direction(camera, u, v, cam_from_ned)
        wing_px = max(wing_px, MIN_WING_PX)
        r = pr.wingspan * camera.focal / wing_px / abs((cam_from_ned @ d)[0])
        # Along the line of sight the range is as uncertain as the wingspan and the wingspan in
        # pixels; across it a pixel's worth at that range.
        r_std = r * math.hypot(pr.wingspan_std / pr.wingspan, pr.wing_px_std / wing_px)
        cross_std = r * pr.pixel_std / camera.focal
        position_cov = (r_std ** 2 - cross_std ** 2) * np.outer(d, d) + cross_std ** 2 * np.eye(3)
        x = np.concatenate([r * d, -np.asarray(own_velocity, float), [pr.wingspan]])
        P = np.zeros((N_STATE, N_STATE))
        P[:3, :3] = position_cov
        P[3:6, 3:6] = pr.velocity_std ** 2 * np.eye(3)
        P[6, 6] = pr.wingspan_std ** 2
        # Range scales with the wingspan (r = b / φ): their covariance is (∂r/∂b) σ_b² along d.
        P[:3, 6] = P[6, :3] = d * r / pr.wingspan * pr.wingspan_std ** 2
        self.estimate = Estimate(x, _symmetric(P))
        return self.estimate

    def predict(self, dt, own_acceleration=(0.0, 0.0, 0.0)):
        """Advance by ``dt`` seconds; the own aircraft's acceleration (NED) is an input."""
        if dt < 0:
            raise ValueError(f"dt must not be negative, not {dt}")
        est = self.estimate
        F = _transition(dt)
        a = -np.asarray(own_acceleration, float)
        x = F @ est.x
        x[:3] += 0.5 * dt * dt * a
        x[3:6] += dt * a
        q = self.prior.acceleration_std ** 2
        Q = np.zeros((N_STATE, N_STATE))
        Q[:3, :3] = q * dt ** 4 / 4 * np.eye(3)
        Q[:3, 3:6] = Q[3:6, :3] = q * dt ** 3 / 2 * np.eye(3)
        Q[3:6, 3:6] = q * dt ** 2 * np.eye(3)
        Q[6, 6] = 1e-8 * dt             # the wingspan is a constant; keep P well conditioned
        self.estimate = Estimate(x, _symmetric(F @ est.P @ F.T + Q), est.accepted)
        return self.estimate

    def _gated(self, innovation, S):
        return float(innovation @ np.linalg.solve(S, innovation)) <= self.prior.gate


def _symmetric(P):
    return (P + P.T) / 2


def square_root(P):
    """A matrix ``L`` with ``L @ L.T == P``, for a symmetric positive semi-definite ``P``.

    The Cholesky factor when ``P`` is positive definite. A covariance that is singular, or a
    hair indefinite from rounding (its eigenvalues spread over 16 orders of magnitude when range
    is uncertain to kilometres and the wingspan to metres), has none; then the eigenvectors
    scaled by the square roots of the eigenvalues, negative ones taken as zero: the nearest
    positive semi-definite matrix's root.
    """
    try:
        return np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        values, vectors = np.linalg.eigh(_symmetric(P))
        return vectors * np.sqrt(np.clip(values, 0.0, None))


class EKF(_Filter):
    """Extended Kalman filter: numerical Jacobian, Joseph-form covariance update."""

    def update(self, u, v, wing_px, cam_from_ned=np.eye(3)):
        """Fuse one measurement; outliers beyond the gate are skipped (``accepted`` False)."""
        est = self.estimate
        z, R = self._measurement(u, v, wing_px, est.x, cam_from_ned)
        h = _measure(self.camera, est.x, cam_from_ned)
        H = np.empty((3, N_STATE))
        for i in range(N_STATE):
            step = 1e-6 * max(abs(est.x[i]), 1.0)
            dx = np.zeros(N_STATE)
            dx[i] = step
            H[:, i] = (_measure(self.camera, est.x + dx, cam_from_ned) - h) / step
        S = H @ est.P @ H.T + R
        innovation = z - h
        if not self._gated(innovation, S):
            self.estimate = Estimate(est.x, est.P, False)
            return self.estimate
        K = np.linalg.solve(S, H @ est.P).T
        A = np.eye(N_STATE) - K @ H
        P = A @ est.P @ A.T + K @ R @ K.T
        self.estimate = Estimate(est.x + K @ innovation, _symmetric(P), True)
        return self.estimate


class UKF(_Filter):
    """Unscented Kalman filter (scaled sigma points, α = 1, β = 2, κ = 0).

    The update is in square-root form: a QR factorisation of the weighted sigma-point deviations
    and the measurement noise's root gives the posterior covariance as a product ``L Lᵀ``, so
    it stays positive semi-definite whatever the rounding. ``P - K S Kᵀ``, the textbook form,
    cancels catastrophically when the prediction is kilometres wide (a low frame rate): at
    0.01 frames/s it went indefinite by 10⁵ m² within four frames.
    """

    alpha, beta, kappa = 1.0, 2.0, 0.0

    def _sigma_points(self, x, P):
        n = N_STATE
        lam = self.alpha ** 2 * (n + self.kappa) - n
        L = square_root((n + lam) * P)
        points = np.vstack([x, x + L.T, x - L.T])
        wm = np.full(2 * n + 1, 1 / (2 * (n + lam)))
        wc = wm.copy()
        wm[0] = lam / (n + lam)
        wc[0] = wm[0] + 1 - self.alpha ** 2 + self.beta
        return points, wm, wc

    def update(self, u, v, wing_px, cam_from_ned=np.eye(3)):
        """Fuse one measurement; outliers beyond the gate are skipped (``accepted`` False)."""
        est = self.estimate
        z, R = self._measurement(u, v, wing_px, est.x, cam_from_ned)
        points, wm, wc = self._sigma_points(est.x, est.P)
        Z = np.array([_measure(self.camera, p, cam_from_ned) for p in points])
        z_mean = wm @ Z
        # Rows whose Gram matrix is [[S, Cᵀ], [C, P]] (the weights are positive, the central
        # point's state deviation is zero): its triangular factor [[L11, 0], [L21, L22]] gives
        # S = L11 L11ᵀ, the gain L21 L11⁻¹ and the posterior P - C S⁻¹ Cᵀ = L22 L22ᵀ.
        m = len(z)
        weights = np.sqrt(wc)[:, None]
        rows = np.block([[weights * (Z - z_mean), weights * (points - est.x)],
                         [np.sqrt(R), np.zeros((m, N_STATE))]])
        L = np.linalg.qr(rows, mode="r").T
        L11, L21, L22 = L[:m, :m], L[m:, :m], L[m:, m:]
        innovation = z - z_mean
        whitened = np.linalg.solve(L11, innovation)
        if not float(whitened @ whitened) <= self.prior.gate:
            self.estimate = Estimate(est.x, est.P, False)
            return self.estimate
        self.estimate = Estimate(est.x + L21 @ whitened, _symmetric(L22 @ L22.T), True)
        return self.estimate
