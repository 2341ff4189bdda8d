"""The integer Kalman model: against its float reference, a matrix-form oracle, and properties."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lanner.golden.kalman import F_COV, F_POS, NOISE_MAX, WORD, FloatKalman, Kalman, Params, Status
from kalman_tracks import scenario_tracks

#: Documented bounds (docs/kalman.md) of integer against float over the scenario tracks.
POSITION_BOUND_PX = 0.05
VARIANCE_BOUND = 0.02     # relative, on P00


def run_both(steps, params=Params()):
    model, reference = Kalman(params), FloatKalman(params)
    for step in steps:
        got = model.step(step)
        pixels = None if step is None else tuple(v / (1 << F_POS) for v in step)
        want, status = reference.step(pixels)
        yield got, want, status


@pytest.mark.parametrize("name", sorted(scenario_tracks()))
def test_integer_tracks_float_within_bounds(name):
    worst_position, worst_variance = 0.0, 0.0
    for got, want, status in run_both(scenario_tracks()[name]):
        assert got.status == status
        if status in (Status.TRACKING, Status.COASTING):
            for n, axis in enumerate(("x", "y", "wing")):
                position = getattr(got, axis) / (1 << F_POS)
                variance = getattr(got, f"var_{axis}") / (1 << F_COV)
                worst_position = max(worst_position, abs(position - want[n][0]))
                worst_variance = max(worst_variance, abs(variance - want[n][1]) / want[n][1])
        assert got.saturated == 0
    assert worst_position <= POSITION_BOUND_PX, worst_position
    assert worst_variance <= VARIANCE_BOUND, worst_variance


def test_float_reference_against_matrix_form():
    """An independent oracle: the textbook matrix equations, one axis at a time."""
    params = Params()
    steps = scenario_tracks()["dropouts"]
    reference = FloatKalman(params)
    q, r = params.q / (1 << F_COV), params.r / (1 << F_COV)
    F = np.array([[1.0, 1.0], [0.0, 1.0]])
    Q = q * np.array([[0.25, 0.5], [0.5, 1.0]])
    H = np.array([[1.0, 0.0]])
    x = P = None
    for step in steps:
        z = None if step is None else step[0] / (1 << F_POS)
        got, status = reference.step(None if step is None else tuple(v / (1 << F_POS) for v in step))
        if z is not None:
            if x is None:
                x, P = np.array([z, 0.0]), np.diag([r, params.v_var / (1 << F_COV)])
            else:
                S = H @ P @ H.T + r
                K = P @ H.T / S
                x = x + (K * (z - H @ x)).ravel()
                P = (np.eye(2) - K @ H) @ P
        if status == Status.LOST:
            x = P = None
        if x is not None:
            x, P = F @ x, F @ P @ F.T + Q
            assert got[0][0] == pytest.approx(x[0], abs=1e-9)
            assert got[0][1] == pytest.approx(P[0, 0], abs=1e-9)


def test_no_overflow_for_real_motion():
    """Positions up to 4096 px and speeds up to 200 px per frame never saturate."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        start = rng.uniform(0, 4096, 3)
        speed = rng.uniform(-200, 200, 3)
        steps = []
        for n in range(60):
            position = np.clip(start + speed * n, 0, 4096) + rng.normal(0, 0.5, 3)
            steps.append(tuple(int(round(v * (1 << F_POS))) for v in position))
        for got, _, _ in run_both(steps):
            assert got.saturated == 0


def test_track_life_cycle():
    params = Params(miss_limit=2)
    model = Kalman(params)
    z = (100 << F_POS, 50 << F_POS, 8 << F_POS)
    assert model.step(None).status == Status.IDLE
    assert model.step(z).status == Status.TRACKING
    assert [model.step(None).status for _ in range(3)] == [Status.COASTING, Status.COASTING, Status.LOST]
    assert model.step(None).status == Status.IDLE
    first = model.step(z)
    assert first.status == Status.TRACKING and first.x == z[0]   # a new track starts at z


def test_two_steps_checked_by_hand():
    """docs/kalman.md's arithmetic worked by hand for the default parameters (q 128, q_wing 13,
    r 64, r_wing 256, v_var 25600 raw): a track start, then one update where rounding half up
    and truncating differ (the products marked *)."""
    model = Kalman(Params())
    px = 1 << F_POS
    # Start at (100, 50, 8) px: p = z, v = 0, P = [[r, 0], [0, v_var]]; predict:
    # P00 = r + v_var + round(q/4), P01 = v_var + round(q/2), P11 = v_var + q.
    # x, y: 64 + 25600 + 32 = 25696, 25600 + 64 = 25664, 25728.
    # wing: 256 + 25600 + round(3.25) = 25859, 25600 + round(6.5) = 25607, 25613.
    assert model.step((100 * px, 50 * px, 8 * px)) == (
        100 * px, 50 * px, 8 * px, 25696, 25696, 25859, Status.TRACKING, 0, 0)
    # Measure (102.5, 50, 9) px. x: S = 25760, inv = (2**32 - 1) // S = 166730,
    # K0 = round(25696·inv / 2**8) = round(16735523.75) = 16735524,
    # K1 = round(25664·inv / 2**8) = round(16714682.5) = 16714683 (*),
    # e = 2.5 px = 163840: p += round(K0·e / 2**24) = round(163432.85) = 163433 (*),
    # v = round(K1·e / 2**24) = round(163229.33) = 163229;
    # P00 = 25696 - round(25632.14) = 64, P01 = 25664 - round(25600.22) = 64,
    # P11 = 25728 - round(25568.34) = 160; predict: p = 6553600 + 163433 + 163229 = 6880262,
    # P00 = 64 + 2·64 + 160 + 32 = 384. y: e = 0, so p stays and P00 is x's, 384.
    # wing: S = 26115, inv = 164463, K0 = round(16612690.30) = 16612690,
    # K1 = round(16450797.04) = 16450797, e = 1 px: p += round(64893.32) = 64893,
    # v = round(64260.93) = 64261 (*); P00 = 25859 - round(25605.41) = 254,
    # P01 = 25607 - round(25355.88) = 251 (*), P11 = 25613 - round(25108.79) = 504;
    # predict: p = 524288 + 64893 + 64261 = 653442, P00 = 254 + 2·251 + 504 + 3 = 1263.
    assert model.step((102 * px + px // 2, 50 * px, 9 * px)) == (
        6880262, 50 * px, 653442, 384, 384, 1263, Status.TRACKING, 0, 0)


raw = st.integers(-(1 << (WORD - 1)), (1 << (WORD - 1)) - 1)
noise = st.integers(0, NOISE_MAX)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.none(), st.tuples(raw, raw, raw)), min_size=1, max_size=40),
       st.builds(Params, q=noise, q_wing=noise, r=noise, r_wing=noise, v_var=noise,
                 miss_limit=st.integers(0, 255)))
def test_integer_model_properties(steps, params):
    """Whatever comes in, the statuses and miss counts follow the track rules. (The words' ranges
    need no check here: every result is clamped; the frozen vectors of test_vectors_golden.py
    pin what the clamps and flags give.)"""
    model = Kalman(params)
    tracking, misses = False, 0
    for step in steps:
        out = model.step(step)
        if step is not None:
            assert out.status == Status.TRACKING and out.misses == 0
            tracking, misses = True, 0
        elif not tracking:
            assert out.status == Status.IDLE
        else:
            misses += 1
            if misses > params.miss_limit:
                assert out.status == Status.LOST
                tracking, misses = False, 0
            else:
                assert out.status == Status.COASTING and out.misses == misses
