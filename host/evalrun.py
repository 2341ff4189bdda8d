"""``lanner eval`` end to end: every data set's units planned, run on the engine, merged into the
report beside the field's metrics.

Units, one per frame sequence (the golden system's state runs through a sequence): the rendered
suite's cases (``rendered/CASE``, e.g. ``rendered/head-on/clear``), the Halmstad clips
(``halmstad_dev/CLIP`` from the shared data, ``halmstad/CLIP`` from ``--halmstad``), the AOT
flights (``aot/FLIGHT``), and the shared AOT frames' false-alarm check (``aot_false_alarms``, one
unit). All of them run the golden system of the plan's :class:`~lanner.golden.build.Build`
(``lanner eval --board``).
"""

from typing import NamedTuple

from ..golden.build import DEFAULT_BUILD
from . import evaluate
from .datasets import DatasetError
from .engine import Unit
from .frames import InputError
from .metrics import AOT, field_summary, track_ids, write_field_plots

__all__ = ["Plan", "plan", "merge", "run", "BAD_INPUT"]

#: What a unit raises when its input cannot be used: named, not retried.
BAD_INPUT = (DatasetError, InputError)


class Plan(NamedTuple):
    """The units of one evaluation, and for each data set the prefix of its units' names."""
    units: list
    suite: str
    datasets: dict          # report key → unit name prefix
    build: object = DEFAULT_BUILD
    board: str = None       # the board whose build it is, for the report


def plan(suite="small", seed=0, real=None, halmstad=None, aot=None, downscale=1, render=True,
         build=DEFAULT_BUILD, board=None):
    """The units of an evaluation of ``build``'s detector: the rendered ``suite`` (unless not
    ``render``), the shared ``real`` data folder's (a path, or None), a Halmstad folder and an
    AOT root (paths or fsspec URLs, or None). Raises :class:`~lanner.host.datasets.DatasetError` when a named data set
    cannot be listed."""
    units, datasets = [], {}

    def add(key, prefix, function, listed):
        datasets[key] = prefix
        units.extend(Unit(f"{prefix}/{name}", function, kwargs) for name, kwargs in listed)

    if render:
        add("rendered", "rendered", evaluate.render_case, evaluate.rendered_units(suite, seed, build))
    clips = real / "halmstad" / "dev" / "clips" if real is not None else None
    if clips is not None and clips.is_dir():
        limit, per_clip = (None, None) if suite == "full" else (2, 60)
        add("halmstad_dev", "halmstad_dev", evaluate.halmstad_clip,
            evaluate.halmstad_units(str(clips), limit, per_clip, build=build))
    if real is not None and (real / "aot").is_dir():
        datasets["aot_false_alarms"] = "aot_false_alarms"
        units.append(Unit("aot_false_alarms", evaluate.evaluate_aot,
                          {"aot_dir": str(real / "aot"),
                           "build": evaluate.build_values(build)}))
    if halmstad is not None:
        add("halmstad", "halmstad", evaluate.halmstad_clip,
            evaluate.halmstad_units(halmstad, pattern="*.mp4", build=build))
    if aot is not None:
        add("aot", "aot", evaluate.aot_flight, evaluate.aot_units(aot, downscale, build))
    return Plan(units, suite, datasets, build, board)


def _field(results, targets):
    """The field's metrics of sequences' results ({name: ``{"fps", "frames"}``}); ``targets``
    gives a frame's targets as :mod:`~lanner.host.metrics` rows hold them."""
    rows, fps = [], {}
    for sequence, result in results.items():
        fps[sequence] = result["fps"]
        frames = result["frames"]
        for frame, track in zip(frames, track_ids([f["status"] for f in frames])):
            rows.append({"sequence": sequence, "frame": frame["frame"], "targets": targets(frame),
                         "false_alarm": frame["false_alarm"], "track": track})
    return field_summary(rows, fps)


def _rendered_targets(frame):
    return ([{"id": "intruder", "range_m": frame["range_m"], "hit": frame["hit"]}]
            if frame["wing_px"] is not None else [])


def _labelled_targets(frame):
    return [{"id": "labelled", "range_m": None, "hit": frame["hit"]}] if frame["labelled"] else []


def merge(plan, results):
    """The report from a plan's unit results (``Outcome.results``), and the rendered frames (for
    the plots). Data sets whose units all failed are left out."""
    def of(key):
        prefix = plan.datasets.get(key)
        return {name[len(prefix) + 1:]: result for name, result in results.items()
                if prefix and name.startswith(f"{prefix}/")}

    report = {"board": plan.board, "build": plan.build.as_dict()}
    field, rendered_frames = {}, []
    if of("rendered"):
        report["rendered"], rendered_frames = evaluate.merge_rendered(plan.suite, of("rendered"),
                                                                    plan.build)
        field["rendered"] = _field(of("rendered"), _rendered_targets)
    for key in ("halmstad_dev", "halmstad"):
        if of(key):
            report[key], _ = evaluate.merge_clips(of(key))
            field[key] = _field(of(key), _labelled_targets)
    if "aot_false_alarms" in results:
        report["aot_false_alarms"] = results["aot_false_alarms"]
    if of("aot"):
        report["aot"], _ = evaluate.merge_clips(of("aot"), "flights")
        field["aot"] = _field(of("aot"), lambda frame: frame["targets"])
    if "rendered" in report:
        report["targets"] = evaluate.targets(report["rendered"], rendered_frames,
                                             report.get("halmstad_dev"))
    report["field"] = {"rule": AOT._asdict(), **field}
    return report, rendered_frames


def run(engine, plan, out_dir, resume=False, progress=None):
    """Run a plan's units on ``engine``, write the report, its plots and the field's plots into
    ``out_dir``; return the report (its ``failed_units`` names every unit that failed)."""
    outcome = engine.run(plan.units, out_dir, resume, BAD_INPUT, progress)
    report, rendered_frames = merge(plan, outcome.results)
    report["failed_units"] = outcome.failures
    evaluate.write_report(out_dir, report, rendered_frames)
    write_field_plots(out_dir, {key: value for key, value in report["field"].items()
                                if key != "rule"})
    return report
