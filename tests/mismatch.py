"""The check of the tests' deliberately wrong expectations, in Amaranth's simulator and in
cocotb: the failure names where the golden value was changed and the waveform it left behind."""

import re
from contextlib import contextmanager

import pytest

from lanner.sim import runner
from lanner.sim.frames import FrameMismatch


@contextmanager
def fails_at(location, vcd):
    """Expect a :class:`~lanner.sim.frames.FrameMismatch` whose message starts with ``location``
    (a regular expression) and ends naming the waveform ``vcd``, which must be there."""
    with pytest.raises(FrameMismatch, match=rf"^{location}.* \(waveform: {re.escape(str(vcd))}\)$"):
        yield
    assert vcd.stat().st_size > 0, "no waveform kept"


@contextmanager
def cocotb_fails_at(location, run_dir):
    """Expect a :class:`~lanner.sim.runner.SimulationFailed` whose message holds ``location``
    (plain text), the run having left its waveform ``dump.vcd`` in ``run_dir``."""
    with pytest.raises(runner.SimulationFailed) as failure:
        yield
    assert location in str(failure.value)
    assert (run_dir / "dump.vcd").stat().st_size > 0, "no waveform kept"
