# amaranth: UnusedElaboratable=no
"""The Kalman block in Amaranth's simulator, bit for bit against the integer model."""

import random

import numpy as np
import pytest

from lanner.golden.kalman import Kalman, Params, Prediction
from lanner.rtl.kalman import KalmanFilter, measurement_layout, prediction_layout
from lanner.sim.amaranth_stream import receive, run_simulation, send, waveform_on_failure
from lanner.sim.frames import check_records
from kalman_tracks import random_steps, saturating_steps, scenario_tracks
from mismatch import fails_at
from vectors import kalman_vectors


def simulate(steps, params, seed=1, gaps=(0.3, 0.3), vcd=None):
    dut = KalmanFilter()
    beats = [{"x": s[0], "y": s[1], "wing": s[2], "valid": 1} if s else
             {"x": 0, "y": 0, "wing": 0, "valid": 0} for s in steps]
    out = []

    async def source(ctx):
        for name in ("q", "q_wing", "r", "r_wing", "v_var", "miss_limit"):
            ctx.set(getattr(dut, name), getattr(params, name))
        await send(ctx, dut.meas, measurement_layout, beats, random.Random(seed), gaps[0])

    async def sink(ctx):
        out.extend(await receive(ctx, dut.pred, prediction_layout, len(steps),
                                 random.Random(seed + 1), gaps[1], idle_limit=2000))

    run_simulation(dut, sink, background=[source], vcd=vcd)
    return out


def expected(steps, params):
    model = Kalman(params)
    return [model.step(s)._asdict() for s in steps]


def check(want, steps, params, tmp_path, seed=1):
    """The steps (one a frame) through the block against the predictions ``want``, field by
    field; a waveform on a mismatch."""
    waveform_on_failure(lambda vcd: simulate(steps, params, seed, vcd=vcd),
                        tmp_path / "kalman.vcd", check=lambda got: check_records(want, got))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_kalman_amaranth_random_steps(seed, tmp_path):
    rng = np.random.default_rng(seed)
    params, steps = random_steps(rng, 1000)
    check(expected(steps, params), steps, params, tmp_path, seed)


def test_kalman_amaranth_scenarios(tmp_path):
    params = Params()
    for name, steps in scenario_tracks().items():
        check(expected(steps, params), steps, params, tmp_path)


def test_kalman_amaranth_saturation(tmp_path):
    """Saturation flags, not wrapping, at the extremes; the gateware flags the same steps."""
    params, steps = saturating_steps(np.random.default_rng(4), 120)
    want = expected(steps, params)
    assert any(step["saturated"] for step in want), "the case should saturate"
    check(want, steps, params, tmp_path)


def test_kalman_amaranth_frozen_vectors(tmp_path):
    """The gateware against the frozen vectors themselves (``tests/data/kalman_vectors.json``,
    derived from docs/kalman.md, not from the integer model)."""
    for vectors in kalman_vectors():
        steps = [None if s is None else tuple(s) for s in vectors["steps"]]
        want = [dict(zip(Prediction._fields, p)) for p in vectors["predictions"]]
        check(want, steps, Params(**vectors["params"]), tmp_path)


def test_kalman_amaranth_wrong_expectation_fails(tmp_path):
    params, steps = Params(), scenario_tracks()["fast, to the edge"]
    want = expected(steps, params)
    want[10]["var_y"] += 1
    with fails_at("frame 10, record field var_y: expected", tmp_path / "kalman.vcd"):
        check(want, steps, params, tmp_path)
