"""The evaluation engine: independent units on a Dask cluster, or one after another in this process.

A :class:`Unit` is a named call whose result does not depend on any other unit's (a whole frame
sequence, since the golden system carries state from frame to frame). :class:`Engine` runs a list
of them and gives back every result in the list's order, whatever order they finished in, so
that a report merged from them is the same from a cluster as from a serial run, byte for byte.
Results pass through JSON on both paths (:func:`canonical`), which is also how they are kept.

* A unit that raises is run again, up to ``retries`` more times; one whose worker process dies is
  rescheduled by Dask's scheduler on another worker, up to ``retries`` more deaths (a local
  cluster's ``allowed-failures``; an existing cluster keeps its own). Then it is *failed*,
  named in :attr:`Outcome.failures` with a one-line reason, and the others go on.
* A unit that raises one of the ``bad_input`` exceptions is not retried (its input will not get
  better): it fails at once with the exception's message.
* Given an output folder, each finished unit's result is written to ``units/NAME.json`` there,
  atomically (a temporary file renamed into place), with a fingerprint of the unit's function and
  arguments; with ``resume`` a unit whose file is there with the same fingerprint is not run.

Why Dask rather than Ray: ``docs/eval.md``.
"""

import hashlib
import json
import logging
import os
import re
import signal
import tempfile
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

__all__ = ["Unit", "Outcome", "Engine", "EngineError", "canonical", "RESULTS"]

#: The output folder's subfolder that holds one result file per unit.
RESULTS = "units"


class EngineError(Exception):
    """The engine cannot start: a cluster that cannot be reached or a local one that won't come up."""


@dataclass(frozen=True)
class Unit:
    """One independent piece of work.

    Members
    -------
    name : str
        Unique within a run; names the unit in messages and its result file (``/`` makes
        subfolders).
    function : callable
        A module-level function (workers import it by name), called as ``function(**kwargs)``;
        it returns something JSON can hold (NumPy scalars and arrays are converted).
    kwargs : dict
        JSON-ready arguments; with the function's name they are the unit's fingerprint.
    """
    name: str
    function: object
    kwargs: dict = field(default_factory=dict)

    def fingerprint(self):
        text = json.dumps([self.function.__module__, self.function.__qualname__,
                           canonical(self.kwargs)], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


class Outcome(NamedTuple):
    """What a run gives back.

    Members
    -------
    results : dict
        Unit name → result, in the order of the units given, for every unit that finished.
    failures : dict
        Unit name → one-line reason, in the same order, for every unit that did not.
    resumed : int
        How many results were taken from the output folder rather than computed.
    """
    results: dict
    failures: dict
    resumed: int


def _plain(value):
    """JSON's ``default``: NumPy scalars and arrays as Python numbers and lists."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"a unit's result holds a {type(value).__name__}, which JSON cannot")


def canonical(value):
    """``value`` as it comes back from JSON: tuples as lists, NumPy values as Python ones."""
    return json.loads(json.dumps(value, default=_plain))


def dask_setup(worker):
    """Dask's hook in each worker process of a local cluster (its ``preload``): Ctrl-C reaches
    the whole process group, and is the ``lanner`` process's to handle (it closes the cluster),
    so the workers ignore it rather than print tracebacks."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _one_line(error):
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0]}" if text else type(error).__name__


def _call(function, kwargs, bad_input):
    """Run one unit (on a worker, or here): ``{"result": ...}``, or ``{"bad_input": why}``."""
    try:
        return {"result": canonical(function(**kwargs))}
    except bad_input as error:
        return {"bad_input": str(error).strip().splitlines()[0] if str(error).strip()
                else type(error).__name__}


def _result_path(out_dir, name):
    safe = "/".join(re.sub(r"[^A-Za-z0-9._-]", "_", part) or "_" for part in name.split("/"))
    return Path(out_dir) / RESULTS / f"{safe}.json"


def _write_atomically(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w") as file:
            file.write(text)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def _kept_result(path, fingerprint):
    """The result kept at ``path`` for this fingerprint, or None (absent, another unit's, or a
    file that does not parse)."""
    try:
        kept = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(kept, dict) or kept.get("fingerprint") != fingerprint or "result" not in kept:
        return None
    return kept


class Engine:
    """Where units run: a local Dask cluster started here, an existing one, or this process.

    Parameters
    ----------
    workers : int
        Worker processes of the local cluster (one thread each); 0 runs every unit here, one
        after another.
    cluster : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); ``workers`` is then unused.
    retries : int
        Further attempts after a unit raises, or after its worker dies.
    connect_timeout : float
        Seconds to wait for an existing cluster to answer.

    Members
    -------
    client : distributed.Client or None
        None when units run in this process.
    """

    def __init__(self, workers=2, cluster=None, retries=2, connect_timeout=5.0):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
            raise ValueError(f"workers must be a non-negative integer, not {workers!r}")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ValueError(f"retries must be a non-negative integer, not {retries!r}")
        self.retries = retries
        self.client = self._cluster = None
        if cluster is None and workers == 0:
            return
        import dask
        from distributed import Client, LocalCluster

        if cluster is not None:
            try:
                self.client = Client(cluster, timeout=connect_timeout)
            except (OSError, ValueError, TypeError) as error:
                raise EngineError(f"cannot reach the Dask cluster at {cluster}: "
                                  f"{_one_line(error)}") from None
            return
        # The scheduler's HTTP server on a free port (by default it takes 8787, warning when
        # another cluster has it). Read as the cluster starts: allowed-failures: deaths of a unit's worker the scheduler
        # tolerates before the unit fails (KilledWorker). A saturation of 1 sends a worker only
        # the unit it runs, none queued behind it, so that a death blames that unit alone.
        # Dask's MALLOC_TRIM_THRESHOLD_ for its workers makes each large NumPy array fresh
        # pages from the kernel: 45 % more CPU time per rendered case (measured), so unset.
        # A cluster whose nannies could not bring any worker back fails the units left after
        # no-workers-timeout, naming them, rather than waiting for ever.
        with dask.config.set({"distributed.scheduler.allowed-failures": retries,
                              "distributed.scheduler.worker-saturation": 1.0,
                              "distributed.scheduler.no-workers-timeout": "300s",
                              "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
            try:
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                             processes=True, dashboard_address=":0",
                                             silence_logs=logging.CRITICAL,
                                             preload=[__name__])
                self.client = Client(self._cluster)
            except (OSError, RuntimeError, TimeoutError) as error:
                self.close()
                raise EngineError(f"the local Dask cluster did not start: "
                                  f"{_one_line(error)}") from None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        self.client = self._cluster = None

    def run(self, units, out_dir=None, resume=False, bad_input=(), progress=None):
        """Run ``units`` (a list of :class:`Unit`); return an :class:`Outcome`.

        ``progress(done, total)`` is called once at the start and after every unit that ends
        (finished, failed or taken from the output folder).
        """
        names = [unit.name for unit in units]
        if len(set(names)) != len(names):
            raise ValueError("unit names must be unique")
        if out_dir is not None:
            paths = [_result_path(out_dir, name) for name in names]
            if len(set(paths)) != len(paths):
                raise ValueError("unit names must map to distinct result files")
        bad_input = tuple(bad_input)
        answers, pending = {}, []
        for unit in units:
            kept = (_kept_result(_result_path(out_dir, unit.name), unit.fingerprint())
                    if resume and out_dir is not None else None)
            if kept is not None:
                answers[unit.name] = {"result": kept["result"]}
            else:
                pending.append(unit)
        done = resumed = len(answers)
        if progress:
            progress(done, len(units))

        def finished(unit, answer):
            nonlocal done
            answers[unit.name] = answer
            if out_dir is not None and "result" in answer:
                _write_atomically(_result_path(out_dir, unit.name), json.dumps(
                    {"unit": unit.name, "fingerprint": unit.fingerprint(),
                     "result": answer["result"]}) + "\n")
            done += 1
            if progress:
                progress(done, len(units))

        if self.client is None:
            for unit in pending:
                finished(unit, self._run_here(unit, bad_input))
        else:
            self._run_on_cluster(pending, bad_input, finished)
        results, failures = {}, {}
        for name in names:
            answer = answers[name]
            if "result" in answer:
                results[name] = answer["result"]
            else:
                failures[name] = answer.get("bad_input") or answer["failed"]
        return Outcome(results, failures, resumed)

    def _run_here(self, unit, bad_input):
        for attempt in range(self.retries + 1):
            try:
                return _call(unit.function, unit.kwargs, bad_input)
            except Exception as error:      # any failure is retried, then named
                reason = _one_line(error)
        return {"failed": f"{reason} (after {self.retries + 1} attempts)"}

    def _run_on_cluster(self, units, bad_input, finished):
        from distributed import as_completed
        from distributed.scheduler import KilledWorker, NoValidWorkerError

        run = uuid.uuid4().hex[:8]
        futures = {self.client.submit(_call, unit.function, unit.kwargs, bad_input,
                                      key=f"lanner-{run}-{unit.name}", pure=False,
                                      retries=self.retries): unit
                   for unit in units}
        for future in as_completed(futures):
            unit = futures[future]
            try:
                answer = future.result()
            except KilledWorker:
                answer = {"failed": "its worker process died on every attempt"}
            except NoValidWorkerError:
                answer = {"failed": "the cluster had no worker left to run it"}
            except Exception as error:      # the unit's own, raised again here
                answer = {"failed": f"{_one_line(error)} (after {self.retries + 1} attempts)"}
            future.release()
            finished(unit, answer)
