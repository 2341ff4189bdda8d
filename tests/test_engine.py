"""The evaluation engine on tiny units: a local Dask cluster of two workers (started once for the
module) against the serial path, worker deaths, retries, bad input, resume."""

import json

import pytest

import engine_units
from lanner.host.engine import RESULTS, Engine, EngineError, Unit, canonical


def seeds(count=4):
    return [Unit(f"noise/{seed}", engine_units.frames_sum, {"seed": seed}) for seed in range(count)]


@pytest.fixture(scope="module")
def cluster():
    with Engine(workers=2, retries=2) as engine:
        yield engine


def test_cluster_results_equal_serial_results_in_unit_order(cluster):
    units = seeds(6)
    serial = Engine(workers=0).run(units)
    remote = cluster.run(units)
    assert list(remote.results) == [unit.name for unit in units]
    assert json.dumps(remote.results) == json.dumps(serial.results)
    assert not remote.failures and not serial.failures
    assert serial.results["noise/0"] == canonical(engine_units.frames_sum(0))


def test_a_unit_that_kills_its_worker_once_is_retried_and_kept(cluster, tmp_path):
    marker = tmp_path / "died"
    units = [*seeds(3), Unit("dies-once", engine_units.die_once,
                             {"marker": str(marker), "seed": 7})]
    outcome = cluster.run(units, out_dir=tmp_path / "out")
    assert marker.exists()                          # it did kill a worker
    assert not outcome.failures
    assert outcome.results["dies-once"] == canonical(engine_units.frames_sum(7))
    assert list(outcome.results) == [unit.name for unit in units]
    # The cluster has its two workers again for the next run.
    assert len(cluster.run(seeds(2)).results) == 2


def test_a_unit_whose_worker_always_dies_is_named_and_the_rest_go_on(cluster):
    units = [*seeds(2), Unit("killer", engine_units.always_die)]
    outcome = cluster.run(units)
    assert list(outcome.results) == ["noise/0", "noise/1"]
    assert outcome.failures == {"killer": "its worker process died on every attempt"}


@pytest.mark.parametrize("where", ["serial", "cluster"])
def test_a_failing_unit_is_retried_then_named_in_one_line(cluster, tmp_path, where):
    engine = cluster if where == "cluster" else Engine(workers=0, retries=2)
    units = [Unit("flaky", engine_units.fail_times,
                  {"counter": str(tmp_path / "flaky"), "times": 2, "seed": 1}),
             Unit("broken", engine_units.fail_times,
                  {"counter": str(tmp_path / "broken"), "times": 9, "seed": 2}),
             *seeds(1)]
    outcome = engine.run(units)
    assert outcome.results["flaky"] == canonical(engine_units.frames_sum(1))
    assert outcome.failures == {"broken": "RuntimeError: attempt 3 fails (after 3 attempts)"}
    assert (tmp_path / "broken").read_text() == "3"


@pytest.mark.parametrize("where", ["serial", "cluster"])
def test_bad_input_is_named_once_not_retried(cluster, where):
    engine = cluster if where == "cluster" else Engine(workers=0)
    units = [Unit("clip", engine_units.unusable, {"path": "V_1.mp4"}), *seeds(1)]
    outcome = engine.run(units, bad_input=(engine_units.Unusable,))
    assert outcome.failures == {"clip": "V_1.mp4: not a clip"}
    assert list(outcome.results) == ["noise/0"]


def test_results_are_kept_per_unit_and_resume_skips_them(cluster, tmp_path):
    out = tmp_path / "out"
    first = cluster.run(seeds(3), out_dir=out)
    files = sorted(p.relative_to(out / RESULTS).as_posix() for p in (out / RESULTS).rglob("*"))
    assert files == ["noise", "noise/0.json", "noise/1.json", "noise/2.json"]  # no temporaries
    kept = json.loads((out / RESULTS / "noise" / "1.json").read_text())
    assert kept["unit"] == "noise/1" and kept["result"] == first.results["noise/1"]
    # Resumed: the kept units are not run again (their function here would fail), one unit with
    # other arguments is, and a damaged file is recomputed.
    (out / RESULTS / "noise" / "2.json").write_text("{\"trunc")
    units = [Unit("noise/0", engine_units.must_not_run),
             Unit("noise/1", engine_units.frames_sum, {"seed": 1}),
             Unit("noise/2", engine_units.frames_sum, {"seed": 2}),
             Unit("noise/3", engine_units.frames_sum, {"seed": 3})]
    seen = []
    outcome = Engine(workers=0).run(units, out_dir=out, resume=True,
                                    progress=lambda done, total: seen.append((done, total)))
    assert outcome.failures == {"noise/0": "AssertionError: a resumed unit was run "
                                           "(after 3 attempts)"}
    assert outcome.resumed == 1 and seen == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert outcome.results == {"noise/1": first.results["noise/1"],
                               "noise/2": first.results["noise/2"],
                               "noise/3": canonical(engine_units.frames_sum(3))}


def test_progress_counts_units_on_the_cluster(cluster):
    seen = []
    cluster.run(seeds(3), progress=lambda done, total: seen.append((done, total)))
    assert seen == [(0, 3), (1, 3), (2, 3), (3, 3)]


def test_an_unreachable_cluster_is_one_engine_error():
    with pytest.raises(EngineError, match=r"^cannot reach the Dask cluster at tcp://127.0.0.1:9: "
                                          r"OSError: Timed out"):
        Engine(cluster="tcp://127.0.0.1:9", connect_timeout=0.5)


@pytest.mark.parametrize("kwargs, message", [
    ({"workers": -1}, "workers must be a non-negative integer, not -1"),
    ({"workers": 0, "retries": 1.5}, "retries must be a non-negative integer, not 1.5"),
])
def test_engine_arguments_are_checked(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Engine(**kwargs)


def test_unit_names_must_be_unique():
    with pytest.raises(ValueError, match="unique"):
        Engine(workers=0).run([*seeds(1), *seeds(1)])
