# amaranth: UnusedElaboratable=no
"""Yosys synth_ecp5 (YoWASP) on one small kernel: the resource figures of docs/ stay reproducible."""

from lanner.bitstream.synth import synthesize
from lanner.rtl.morph import Morph


def test_synthesize_small_kernel(tmp_path):
    figures = synthesize(Morph(operation="dilate", max_width=64), "morph", tmp_path)
    assert figures["lut4"] > 0 and figures["ff"] > 0
    assert figures["ebr"] <= 1 and figures["mult18"] == 0

