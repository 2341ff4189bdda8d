"""The controller's restoring divider in Verilator through cocotb against Python's integer division:
random widths, the extremes, a zero denominator, divisions chained as the controller chains them."""

import pytest

from lanner.rtl.divider import Divider
from lanner.sim import runner
from lanner.sim.testbench.divider import WIDTHS
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.divider"


@pytest.fixture(scope="module", params=WIDTHS, ids=lambda w: f"{w[0]}by{w[1]}")
def divider_build(request, build_root):
    bits = request.param
    return bits, runner.build(Divider(*bits), "divider", build_root / f"divider_{bits[0]}by{bits[1]}")


def _config(bits, **extra):
    return {"numerator_bits": bits[0], "denominator_bits": bits[1], "seeds": [1, 2, 3],
            "count": 300, **extra}


def test_divider_cocotb(divider_build, build_root):
    bits, build = divider_build
    runner.run(build, MODULE, "random_divisions", _config(bits),
               build_root / f"divider_{bits[0]}by{bits[1]}" / "random")


@pytest.mark.parametrize("divider_build", [WIDTHS[0]], indirect=True, ids=["8by4"])
def test_divider_cocotb_wrong_expectation_fails(divider_build, build_root):
    bits, build = divider_build
    run_dir = build_root / f"divider_{bits[0]}by{bits[1]}" / "wrong"
    with cocotb_fails_at("seed 1, division 9 (", run_dir):
        runner.run(build, MODULE, "random_divisions", _config(bits, flip=9), run_dir)
