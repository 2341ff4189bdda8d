"""Build a kernel with Verilator and run its cocotb testbench, from pytest or the CLI.

A failing run is repeated with tracing on, so that every reported mismatch leaves a waveform
(``dump.vcd`` in the run's folder) next to its message.
"""

import fcntl
import json
import subprocess
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from .export import export_verilog
from .toolchain import cache_root, tool_environ, use_project_tools

__all__ = ["VerilatorBuild", "SimulationFailed", "build", "cached_build", "run", "lint"]

# Amaranth's Verilog trips Verilator's width warnings; everything else stays fatal in `lint`.
_WIDTH_WARNINGS = ["-Wno-WIDTHEXPAND", "-Wno-WIDTHTRUNC", "-Wno-WIDTH"]


class SimulationFailed(AssertionError):
    """A cocotb test failed; the message holds its reason and the waveform's path."""


@dataclass(frozen=True)
class VerilatorBuild:
    """A kernel compiled by Verilator with cocotb's VPI harness (tracing compiled in)."""
    name: str
    verilog: Path
    build_dir: Path


def build(component, name, build_dir):
    """Export ``component`` as module ``name`` and compile it in ``build_dir``."""
    from cocotb_tools.runner import get_runner

    use_project_tools()
    build_dir = Path(build_dir).resolve()
    build_dir.mkdir(parents=True, exist_ok=True)
    # pytest-xdist workers may build the same kernel at once; two makes in one folder corrupt
    # each other's precompiled headers.
    with open(build_dir / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        source = export_verilog(component, name, build_dir / f"{name}.v")
        runner = get_runner("verilator")
        runner.build(
            sources=[source], hdl_toplevel=name, build_dir=build_dir, waves=True,
            build_args=["-Wno-fatal", *_WIDTH_WARNINGS, "-O2"],
            log_file=build_dir / "build.log",
        )
    return VerilatorBuild(name, source, build_dir)


def cached_build(make, name, device_build):
    """The Verilator build of ``make(device_build)`` (a :class:`~lanner.golden.build.Build`, e.g.
    the top's), made once per gateware version and build in the user's cache
    (``~/.cache/lanner/cocotb/``, keyed like the fast model's), so that ``lanner bench`` and the
    top's cocotb tests share one Verilator build."""
    build_dir = _cache_folder((name, device_build))
    build_dir.mkdir(parents=True, exist_ok=True)
    with open(build_dir / ".cached", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if (build_dir / name).is_file():
            return VerilatorBuild(name, build_dir / f"{name}.v", build_dir)
        made = build(make(device_build), name, build_dir)
        # Runs need only the executable; the precompiled headers and objects (~180 MB of a
        # top's build) would stay in the cache for every gateware version ever built.
        for scratch in build_dir.iterdir():
            if scratch.suffix in (".gch", ".o", ".a"):
                scratch.unlink()
        return made


def _cache_folder(params):
    """Where :func:`cached_build` keeps a build. The key also holds the cocotb install the
    executable links to (its ``RUNPATH`` names that folder), so that a build made from another
    virtual environment, perhaps deleted since, is not reused."""
    import cocotb
    from cocotb_tools import config

    from .fast import _digest

    key = _digest((params, "cocotb", cocotb.__version__, str(Path(config.libs_dir).resolve())))
    return (cache_root() / "cocotb" / key).resolve()


def _failures(results_xml):
    root = ElementTree.parse(results_xml).getroot()
    ran, failed = 0, []
    for case in root.iter("testcase"):
        ran += 1
        for tag in ("failure", "error"):
            for element in case.findall(tag):
                reason = element.get("message") or element.text or tag
                failed.append((case.get("name"), reason))
    return ran, failed


def run(verilator_build, test_module, testcase, config, run_dir, seed=1):
    """Run one cocotb testcase of ``test_module`` against a build.

    ``config`` (JSON-serialisable) reaches the testbench as ``lanner.sim.cocotb_stream.config()``.
    Returns the number of tests run; raises :class:`SimulationFailed` if any failed, after
    re-running with tracing so the waveform is kept.
    """
    from cocotb_tools.runner import get_runner

    use_project_tools()
    run_dir = Path(run_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(config))

    def attempt(waves):
        runner = get_runner("verilator")
        try:
            runner.test(
                test_module=test_module, testcase=testcase, hdl_toplevel=verilator_build.name,
                hdl_toplevel_lang="verilog", results_xml=str(run_dir / "results.xml"),
                build_dir=verilator_build.build_dir, test_dir=run_dir, seed=seed, waves=waves,
                extra_env={"LANNER_TB_CONFIG": str(run_dir / "config.json")},
                log_file=run_dir / ("sim-waves.log" if waves else "sim.log"),
            )
        except SystemExit:
            pass  # under pytest the runner exits on a failed test; results.xml says which
        except RuntimeError as error:   # the simulator itself failed (to start)
            log = run_dir / ("sim-waves.log" if waves else "sim.log")
            raise SimulationFailed(f"{error} (see {log})") from None
        results = run_dir / "results.xml"
        if not results.is_file():
            raise SimulationFailed(f"simulation ended abnormally, no {results} (see its log)")
        return _failures(results)

    ran, failed = attempt(waves=False)
    if ran == 0:
        raise SimulationFailed(f"{test_module}:{testcase} ran no test (see {run_dir}/sim.log)")
    if failed:
        attempt(waves=True)
        waves = run_dir / "dump.vcd"
        details = "; ".join(f"{name}: {reason}" for name, reason in failed)
        raise SimulationFailed(f"{details} (waveform: {waves}, log: {run_dir / 'sim.log'})")
    return ran


def lint(component, name, work_dir):
    """Lint the exported Verilog; every warning but the width ones is an error.

    Returns Verilator's output; raises :class:`AssertionError` with it on any warning.
    """
    source = export_verilog(component, name, Path(work_dir) / f"{name}.v")
    result = subprocess.run(
        ["verilator", "--lint-only", *_WIDTH_WARNINGS,
         "--top-module", name, str(source)],
        env=tool_environ(), capture_output=True, text=True)
    if result.returncode != 0 or "%Warning" in result.stderr or "%Error" in result.stderr:
        raise AssertionError(f"Verilator lint of {name} failed:\n{result.stderr}")
    return result.stderr
