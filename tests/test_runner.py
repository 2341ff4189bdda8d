"""The Verilator/cocotb runner's errors: one line that names the log, never a traceback."""

import pytest
from lanner.sim import runner

def test_simulator_that_cannot_start_is_one_error(tmp_path):
    executable = tmp_path / "top"
    executable.write_text("#!/bin/sh\necho 'libcocotbvpi_verilator.so: cannot open' >&2\nexit 127\n")
    executable.chmod(0o755)
    build = runner.VerilatorBuild("top", tmp_path / "top.v", tmp_path)
    with pytest.raises(runner.SimulationFailed, match="return code: 127"):
        runner.run(build, "lanner.sim.testbench.top", "throughput", {}, tmp_path / "run")
