"""The check of the Amaranth tests' deliberately wrong expectations: the failure names where the
golden value was changed and the waveform it left behind."""

import re
from contextlib import contextmanager

import pytest

from lanner.sim.frames import FrameMismatch


@contextmanager
def fails_at(location, vcd):
    """Expect a :class:`~lanner.sim.frames.FrameMismatch` whose message starts with ``location``
    (a regular expression) and ends naming the waveform ``vcd``, which must be there."""
    with pytest.raises(FrameMismatch, match=rf"^{location}.* \(waveform: {re.escape(str(vcd))}\)$"):
        yield
    assert vcd.stat().st_size > 0, "no waveform kept"
