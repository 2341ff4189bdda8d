"""The recall propagation wave in Verilator through cocotb: image, pass count and convergence."""

import numpy as np
import pytest

from lanner.rtl.recall import Recall
from lanner.sim import runner
from recall_cases import ADVERSARIAL
from mismatch import cocotb_fails_at

MODULE = "lanner.sim.testbench.recall"
SIZE = (40, 48)   # build maximum (rows, columns): small enough for quick full-size frames


@pytest.fixture(scope="module")
def recall_build(build_root):
    return runner.build(Recall(max_width=SIZE[1], max_height=SIZE[0]), "recall",
                        build_root / "recall")


def _config(**extra):
    return {"max_width": SIZE[1], "max_height": SIZE[0], "seeds": [1, 2, 3], **extra}


def adversarial_config():
    cases, serpentine = [], None
    for name in sorted(ADVERSARIAL):
        mask, (y, x) = ADVERSARIAL[name]()
        marker = np.zeros_like(mask)
        marker[y, x] = True
        if name == "serpentine from the end":
            serpentine = len(cases)
        cases.append((marker.astype(int).tolist(), mask.astype(int).tolist()))
    mask = np.zeros((5, 6), int)
    mask[1:4, 1:4] = 1
    outside = np.zeros_like(mask)
    outside[0, 5] = 1
    for marker in (outside, np.zeros_like(mask), np.ones_like(mask)):
        cases.append((marker.tolist(), mask.tolist()))
    return {"cases": cases, "serpentine": serpentine}


@pytest.mark.parametrize("testcase", ["random_frames", "malformed"])
def test_recall_cocotb(recall_build, testcase, build_root):
    runner.run(recall_build, MODULE, testcase, _config(), build_root / "recall" / testcase)


def test_recall_cocotb_adversarial(recall_build, build_root):
    runner.run(recall_build, MODULE, "adversarial", _config(**adversarial_config()),
               build_root / "recall" / "adversarial")


def test_recall_cocotb_wrong_expectation_fails(recall_build, build_root):
    run_dir = build_root / "recall" / "wrong"
    with cocotb_fails_at("frame 0, row 1, column 2: expected", run_dir):
        runner.run(recall_build, MODULE, "deliberately_wrong_expectation",
                   _config(flip=[1, 2]), run_dir)
