# amaranth: UnusedElaboratable=no
"""Verilator lint of the exported kernels: only Amaranth's width warnings are tolerated."""

import pytest

from lanner.rtl.contrast import LocalContrast
from lanner.rtl.morph import OPERATIONS, Morph
from lanner.rtl.threshold import AdaptiveThreshold
from lanner.rtl.weighted import WeightedCentroid
from lanner.sim import runner


@pytest.mark.parametrize("k, lanes", [(3, 1), (31, 1), (5, 4)])
def test_threshold_lint(k, lanes, tmp_path):
    runner.lint(AdaptiveThreshold(max_width=64, k=k, lanes=lanes), "threshold", tmp_path)


@pytest.mark.parametrize("operation", OPERATIONS)
def test_morph_lint(operation, tmp_path):
    runner.lint(Morph(operation=operation, max_width=64), "morph", tmp_path)


@pytest.mark.parametrize("s, d, lanes", [(3, 3, 1), (1, 1, 1), (5, 2, 4)])
def test_contrast_lint(s, d, lanes, tmp_path):
    runner.lint(LocalContrast(max_width=64, s=s, d=d, lanes=lanes), "contrast", tmp_path)


def test_weighted_lint(tmp_path):
    runner.lint(WeightedCentroid(max_roi=24), "weighted", tmp_path)
