"""A board's bitstream with Amaranth's build and the YoWASP tools, and its report.

:func:`build` writes Amaranth's build plan into the output folder, runs its script with the
project's tools (``YOSYS``, ``NEXTPNR_ECP5``, ``ECPPACK`` from :mod:`lanner.sim.toolchain`),
and turns nextpnr's own JSON report (``--report``) into ``report.json``: cells used, Fmax and
target per clock, whether timing is met, and the margin to the target's data-sheet budget.
"""

import json
import subprocess
import time
import warnings
from pathlib import Path

from ..sim.toolchain import tool_environ
from .boards import target as find_target

__all__ = ["BuildError", "build", "parse_nextpnr_report"]

NAME = "lanner"
NEXTPNR_REPORT = "nextpnr-report.json"
# nextpnr's cell types for the report's resources.
_CELLS = {"lut4": "TRELLIS_COMB", "ff": "TRELLIS_FF", "ebr": "DP16KD", "mult18": "MULT18X18D",
          "lutram": "TRELLIS_RAMW", "pll": "EHXPLLL", "io": "TRELLIS_IO"}


class BuildError(RuntimeError):
    """The build could not run or failed; one line for the user."""


def _clock_name(net):
    """A domain's name from nextpnr's clock net: LUNA names its clocks ``clk_<domain>``
    (``$glbnet$clocks.clk_usb`` → ``usb``), Amaranth ``<domain>_clk``, and ``clk`` for
    ``sync`` (``$glbnet$clocks.pll.clk`` → ``sync``)."""
    name = net.rsplit("$", 1)[-1].rsplit(".", 1)[-1]
    if name == "clk":
        return "sync"
    if name.startswith("clk_"):
        return name[4:]
    return name[:-4] if name.endswith("_clk") else name


def parse_nextpnr_report(report, budget=None):
    """The fields of ``report.json`` from nextpnr's ``--report`` JSON (a dict).

    Returns
    -------
    dict
        ``lut4``, ``ff``, ``ebr``, ``mult18``, ``lutram``, ``pll``, ``io`` (cells used);
        ``fmax_mhz`` and ``target_mhz`` per clock; ``slack_mhz`` per clock (Fmax − target);
        ``timing_met``; with a ``budget``: ``budget``, ``margin`` (budget − used, per
        resource) and ``budget_met``.
    """
    try:
        utilization = report["utilization"]
        fmax = report["fmax"]
        used = {key: int(utilization.get(cell, {"used": 0})["used"])
                for key, cell in _CELLS.items()}
        achieved = {_clock_name(net): round(float(clock["achieved"]), 2)
                    for net, clock in fmax.items()}
        wanted = {_clock_name(net): round(float(clock["constraint"]), 2)
                  for net, clock in fmax.items()}
    except (AttributeError, KeyError, TypeError, ValueError) as error:
        raise BuildError(f"nextpnr's report is not in the expected form ({error!r})") from None
    if not achieved:
        raise BuildError("nextpnr's report names no clock: the design has no clocked logic")
    fields = dict(used)
    fields["fmax_mhz"] = achieved
    fields["target_mhz"] = wanted
    fields["slack_mhz"] = {name: round(achieved[name] - wanted[name], 2) for name in achieved}
    fields["timing_met"] = all(achieved[name] >= wanted[name] for name in achieved)
    if budget is not None:
        fields["budget"] = dict(budget)
        fields["margin"] = {key: limit - used[key] for key, limit in budget.items()}
        fields["budget_met"] = all(margin >= 0 for margin in fields["margin"].values())
    return fields


def nextpnr_options(seed):
    """nextpnr's options: its JSON report, the placement seed."""
    # A missed target is reported, not fatal: report.json says by how much.
    return f"--report {NEXTPNR_REPORT} --seed {seed} --timing-allow-fail"


def build(board, out_dir, *, seed=None):
    """Build ``board``'s bitstream into ``out_dir``; write and return its report.

    ``seed``: nextpnr's placement seed; None: the board's (:attr:`Target.seed`).

    Raises
    ------
    ValueError
        Unknown board.
    BuildError
        A tool failed (the message names its log) or its report is unreadable.
    """
    target = find_target(board)
    seed = target.seed if seed is None else seed
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    platform = target.platform()
    with warnings.catch_warnings():
        # LUNA builds on Amaranth's deprecated Record; that is its business, not the user's.
        warnings.simplefilter("ignore", DeprecationWarning)
        plan = platform.prepare(target.design(), NAME,
                                **target.overrides, nextpnr_opts=nextpnr_options(seed))
    plan.extract(out_dir)
    log = out_dir / "build.log"
    with open(log, "w") as output:
        result = subprocess.run(["sh", f"{plan.script}.sh"], cwd=out_dir, env=tool_environ(),
                                stdout=output, stderr=subprocess.STDOUT)
    if result.returncode != 0:
        raise BuildError(f"the build of {board} failed ({_failed_step(log)}); see {log}")
    try:
        nextpnr = json.loads((out_dir / NEXTPNR_REPORT).read_text())
    except (OSError, ValueError) as error:
        raise BuildError(f"nextpnr wrote no readable report ({error})") from None
    report = {
        "board": target.board,
        "device": target.device,
        "build": target.build.as_dict(),
        **parse_nextpnr_report(nextpnr, target.budget),
        "bitstream": str(out_dir / f"{NAME}.bit"),
        "seed": seed,
        "seconds": round(time.monotonic() - started, 1),
    }
    (out_dir / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def _failed_step(log):
    """The line of a build log that says what failed, for a one-line message: the first a tool
    starts with ``ERROR``, else the last that mentions an error (a tally such as "0 warnings,
    1 error" says nothing)."""
    lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    for line in lines:
        if line.startswith("ERROR"):
            return line[:200]
    for line in reversed(lines):
        if "error" in line.lower():
            return line[:200]
    return lines[-1][:200] if lines else "no output"
