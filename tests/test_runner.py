"""The Verilator/cocotb runner: its errors in one line that names the log, never a traceback;
its build cache per cocotb install."""

import pytest

from lanner.host.bench import COCOTB_BUILD
from lanner.sim import runner


def test_simulator_that_cannot_start_is_one_error(tmp_path):
    executable = tmp_path / "top"
    executable.write_text("#!/bin/sh\necho 'libcocotbvpi_verilator.so: cannot open' >&2\nexit 127\n")
    executable.chmod(0o755)
    build = runner.VerilatorBuild("top", tmp_path / "top.v", tmp_path)
    with pytest.raises(runner.SimulationFailed, match="return code: 127"):
        runner.run(build, "lanner.sim.testbench.top", "throughput", {}, tmp_path / "run")


def test_cached_build_is_per_cocotb_install(monkeypatch):
    """The cached executable links to one venv's cocotb libraries: another venv builds anew."""
    from cocotb_tools import config

    here = runner._cache_folder(COCOTB_BUILD)
    monkeypatch.setattr(config, "libs_dir", config.libs_dir.parent / "elsewhere")
    assert runner._cache_folder(COCOTB_BUILD) != here
