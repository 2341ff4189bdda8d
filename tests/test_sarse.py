"""SARSE (EKF and UKF) and collision risk on encounter geometry: accuracy, consistency, safety."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.stats import chi2

from encounter_measurements import CAMERA, measurements, track, true_cpa_time
from lanner.golden.risk import AlertRule, assess, closest_approach
from lanner.golden.sarse import (EKF, UKF, CameraModel, Prior, direction, square_root,
                                 subtended_angle)
from lanner.host.estimate import FIELD_OF_VIEW, FRAME_RATE, ThreatEstimator

KINDS = ["ekf", "ukf"]


def test_camera_geometry_round_trip():
    p = np.array([800.0, -120.0, 35.0])
    u, v = CAMERA.project(p, np.eye(3))
    assert np.allclose(direction(CAMERA, u, v), p / np.linalg.norm(p))
    assert CAMERA.project(-p, np.eye(3)) is None
    # 11 m at 1 km spans 2·atan(5.5/1000) rad: 9.75 px at 60° and 1024 px.
    assert math.isclose(subtended_angle(CAMERA, 11.0 * CAMERA.focal / 1000),
                        2 * math.atan(5.5 / 1000), rel_tol=1e-6)


def test_body_mounted_camera_follows_attitude():
    camera = CameraModel(640, 480, 50.0, mount="body")
    yaw = math.radians(30)
    ahead = np.array([math.cos(yaw), math.sin(yaw), 0.0]) * 500
    u, v = camera.project(ahead, camera.cam_from_ned((0.0, 0.0, yaw)))
    assert math.isclose(u, 319.5) and math.isclose(v, 239.5)
    with pytest.raises(ValueError, match="mount must be"):
        CameraModel(640, 480, 50.0, mount="wing")
    with pytest.raises(ValueError, match="hfov must be between 0 and 180"):
        CameraModel(640, 480, 0.0)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name, start", [("head-on", 15.0), ("crossing", 15.0)])
def test_time_to_closest_approach(kind, name, start):
    # From 1.3-1.5 km (6-7 px wingspan, measured to 1 px) at 10 frames/s: within 10 % from 10 s
    # after track start on (the 5 s is not reached at this noise: docs/sarse.md). The
    # truth is when the encounter's trajectories come closest, found by search, not by the
    # closed form under test.
    cpa = true_cpa_time(name)
    checked = 0
    for t, est, _ in track(kind, measurements(name, start=start, seed=3)):
        if t >= start + 10 and cpa - t > 1:
            estimated = assess(est.x, est.P).tcpa_s
            assert abs(estimated / (cpa - t) - 1) < 0.10, (t, estimated, cpa - t)
            checked += 1
    assert checked >= 20, f"only {checked} frames checked"


@pytest.mark.parametrize("kind", KINDS)
def test_range_needs_the_manoeuvre(kind):
    # Before the own-ship's lateral manoeuvre (t = 10 s) range is as good as the wingspan prior;
    # from 5 s after it, within 10 %.
    prior = Prior()
    spread = 2 * prior.wingspan_std / prior.wingspan
    for t, est, truth in track(kind, measurements("head-on-manoeuvre", seed=1)):
        error = est.range_m / np.linalg.norm(truth[:3]) - 1
        if 3 <= t < 10:
            assert abs(error) < spread and abs(est.wingspan_m - 11.0) < 2 * prior.wingspan_std
        if t >= 15:
            assert abs(error) < 0.10 and abs(est.wingspan_m / 11.0 - 1) < 0.10, (t, error)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", ["head-on", "crossing", "head-on-manoeuvre"])
def test_filter_is_consistent(kind, name):
    """Average NEES over Monte-Carlo runs inside its two-sided 95 % bounds at most times."""
    runs = 24
    nees = []
    for seed in range(runs):
        errors = []
        for t, est, truth in track(kind, measurements(name, start=5.0, seconds=15.0, seed=seed)):
            e = est.x - truth
            errors.append(e @ np.linalg.solve(est.P, e))
        nees.append(errors)
    mean = np.mean(nees, axis=0)
    low, high = chi2.ppf([0.025, 0.975], runs * 7) / runs
    inside = (mean >= low * 0.5) & (mean <= high)   # a conservative filter may sit below
    assert inside.mean() >= 0.9, (mean.min(), mean.max(), low, high)
    assert mean.max() <= 1.5 * high


@pytest.mark.parametrize("kind", KINDS)
def test_no_parallax_keeps_the_covariance_healthy(kind):
    # A collision course with no manoeuvre: range unobservable for 25 s.
    # Without parallax the range is known only as well as the wingspan: once the first second
    # has passed, their relative standard deviations agree within 25 %, and P stays positive
    # definite.
    for t, est, _ in track(kind, measurements("head-on", seconds=25.0)):
        assert np.linalg.eigvalsh(est.P).min() > 0
        line_of_sight = est.x[:3] / np.linalg.norm(est.x[:3])
        range_std = np.sqrt(line_of_sight @ est.P[:3, :3] @ line_of_sight) / est.range_m
        wingspan_std = np.sqrt(est.P[6, 6]) / est.x[6]
        if t >= 1:
            assert 0.8 < range_std / wingspan_std < 1.25, (t, range_std, wingspan_std)


@pytest.mark.parametrize("kind", KINDS)
def test_lost_target_and_outliers(kind):
    frames = measurements("head-on", start=10.0, seconds=8.0, seed=2)
    f = {"ekf": EKF, "ukf": UKF}[kind](CAMERA)
    f.initialise(*frames[0][1], own_velocity=frames[0][2])
    for _, z, _, a, _ in frames[1:40]:
        f.predict(0.1, a)
        f.update(*z)
    before = f.estimate.x.copy()
    f.predict(0.1)
    u, v, w = frames[40][1]
    assert not f.update(u + 60, v, w).accepted           # 120 sigma off: rejected
    assert np.allclose(f.estimate.x[:3], before[:3] + 0.1 * before[3:6])
    for _ in range(300):                                 # lost for 30 s: prediction only
        f.predict(0.1)
    assert np.all(np.isfinite(f.estimate.x)) and np.linalg.eigvalsh(f.estimate.P).min() > 0
    f.update(u, v, 0.0)                                  # a zero-width detection must not break it
    assert np.all(np.isfinite(f.estimate.x))


def test_closest_approach_cases():
    assert closest_approach([1000, 0, 0], [-100, 0, 0]) == (10.0, 0.0)
    t, miss = closest_approach([1000, 300, 0], [-100, 0, 0])
    assert t == 10.0 and math.isclose(miss, 300.0)
    assert closest_approach([1000, 0, 0], [100, 0, 0]) == (0.0, 1000.0)     # separating
    assert closest_approach([5, 0, 0], [0, 0, 0]) == (0.0, 5.0)


def test_alert_rule():
    P = np.diag([25.0, 25.0, 25.0, 1.0, 1.0, 1.0, 0.1])
    collision = assess([1500, 0, -30, -100, 0, 0, 11], P)
    assert collision.alert and math.isclose(collision.tcpa_s, 15, rel_tol=0.01)
    assert not assess([1500, 600, 0, -100, 0, 0, 11], P).alert          # 600 m miss
    assert not assess([6000, 0, 0, -100, 0, 0, 11], P).alert            # 60 s away
    assert assess([6000, 0, 0, -100, 0, 0, 11], P, AlertRule(horizon_s=90)).alert
    with pytest.raises(ValueError, match="miss_m must be positive"):
        AlertRule(miss_m=0)


@pytest.mark.parametrize("kind", KINDS)
def test_alert_timing_on_encounters(kind):
    """Head-on (30 m miss) alerts well before CPA; the manoeuvre opens the miss to 500 m."""
    first_alert = None
    for t, est, truth in track(kind, measurements("head-on", start=10.0, seed=4)):
        if assess(est.x, est.P).alert and first_alert is None:
            first_alert = t
    assert first_alert is not None and 30.0 - first_alert > 10.0
    late = [assess(est.x, est.P).alert for t, est, _ in
            track(kind, measurements("head-on-manoeuvre", seed=4)) if t > 20]
    assert not any(late)


def test_estimator_restarts_when_every_measurement_is_gated_out():
    """A track whose measurements all jump (an unmodelled intruder manoeuvre, a bad start) is
    started again from them after a few rejections instead of coasting away from them."""
    from lanner.host.estimate import REJECTS_TO_RESTART, ThreatEstimator
    frames = measurements("head-on", start=12.0, seconds=6.0, seed=5)
    estimator, restarted_at = ThreatEstimator(CAMERA, fps=10.0, prior=Prior()), None
    for n, (t, (u, v, w), v_own, a_own, truth) in enumerate(frames):
        jump = 40.0 if n >= 30 else 0.0
        record = {"status": "tracking", "detected": True, "x": u + jump, "y": v, "wing_px": w}
        estimator.step(record, {"acceleration": a_own, "velocity": v_own,
                                "attitude": (0.0, 0.0, 0.0)})
        if n == 30 + REJECTS_TO_RESTART - 1:
            restarted_at = estimator.track_frames
    predicted_u, _ = CAMERA.project(estimator.filter.estimate.x[:3], np.eye(3))
    assert restarted_at == 0 and abs(predicted_u - (u + 40.0)) < 3
    lost = estimator.step({"status": "lost", "detected": False}, {
        "acceleration": (0, 0, 0), "velocity": (0, 0, 0), "attitude": (0, 0, 0)})
    assert lost["range_m"] is None and lost["alert"] is False


@st.composite
def detector_records(draw):
    """A camera's frame size and a run of result records: detections that wander and grow or
    shrink anywhere in the frame, with gaps, as the detector may report them."""
    width, height = draw(st.integers(16, 4096)), draw(st.integers(16, 4096))
    x, y = draw(st.floats(0, width - 1)), draw(st.floats(0, height - 1))
    wing = draw(st.floats(0, min(width, 200)))
    records = []
    for _ in range(draw(st.integers(1, 30))):
        x = min(max(x + draw(st.floats(-3, 3)), 0), width - 1)
        y = min(max(y + draw(st.floats(-3, 3)), 0), height - 1)
        wing = max(wing + draw(st.floats(-2, 2)), 0)
        detected = draw(st.booleans())
        records.append({"status": draw(st.sampled_from(["tracking", "tracking", "coasting",
                                                        "lost"])),
                        "detected": detected, "x": x if detected else None,
                        "y": y if detected else None, "wing_px": wing if detected else None})
    return width, height, records


@settings(max_examples=150, deadline=None)
@given(detector_records(), st.floats(*FIELD_OF_VIEW), st.floats(*FRAME_RATE),
       st.sampled_from(KINDS))
def test_threat_fields_are_finite_or_null_over_frame_rates_and_fields_of_view(
        run, hfov, fps, kind):
    """Over every field of view and frame rate ``lanner run`` accepts: no exception, every
    threat field a finite number or null (strict JSON), the covariance positive semi-definite.
    Before the UKF's square-root update, 1 frame/s at 0.06° broke Cholesky in the risk."""
    width, height, records = run
    estimator = ThreatEstimator(CameraModel(width, height, hfov), fps, kind)
    for record in records:
        fields = estimator.step(record)
        json.dumps(fields, allow_nan=False)
        if estimator.filter is not None:
            P = estimator.filter.estimate.P
            assert np.array_equal(P, P.T)
            values = np.linalg.eigvalsh(P)
            assert values.min() >= -1e-9 * values.max(), values


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("fps", [0.01, 0.1, 0.5])
def test_filters_keep_their_covariance_at_low_frame_rates(kind, fps):
    """``lanner run SCENE --fps 0.01`` on the crossing scene (rendered at 1.2 frames/s): each
    prediction grows by kilometres; no update may leave P indefinite (the UKF's did, and the
    risk's Cholesky raised)."""
    frames = measurements("crossing", fps=1.2, start=5.0, seconds=20.0, pixel_std=1.0,
                          wing_std=2.0)
    for _, est, _ in track(kind, frames, fps=fps):
        values = np.linalg.eigvalsh(est.P)
        assert values.min() >= -1e-9 * values.max(), values
        assess(est.x, est.P)


def test_square_root_of_a_singular_covariance():
    """Cholesky has no factor of a singular or rounding-indefinite matrix; the fallback is the
    nearest positive semi-definite matrix's root."""
    d = np.array([1.0, 2.0, 2.0]) / 3
    singular = 1e8 * np.outer(d, d) + np.diag([0.0, 1.0, 1.0]) - 1e-8 * np.eye(3)
    L = square_root(singular)
    assert np.allclose(L @ L.T, singular, rtol=0, atol=1e-6)
    regular = np.diag([4.0, 9.0])
    assert np.array_equal(square_root(regular), np.linalg.cholesky(regular))


def test_track_age_counts_frames_exactly():
    estimator = ThreatEstimator(CAMERA, fps=10.0)
    record = {"status": "tracking", "detected": True, "x": 511.5, "y": 250.0, "wing_px": 6.0}
    ages = [estimator.step(record)["track_age_s"] for _ in range(14)]
    assert ages == [n / 10 for n in range(14)]          # 0.3, not 0.30000000000000004
    assert estimator.step(record, dt=0.25)["track_age_s"] == 1.3 + 0.25
