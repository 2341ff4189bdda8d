# amaranth: UnusedElaboratable=no
"""Yosys synth_ecp5 (YoWASP) on one small kernel: the resource figures of docs/ stay reproducible."""

from lanner.bitstream.synth import blocks, synthesize
from lanner.rtl.morph import Morph


def test_synthesize_small_kernel(tmp_path):
    figures = synthesize(Morph(operation="dilate", max_width=64), "morph", tmp_path)
    assert figures["lut4"] > 0 and figures["ff"] > 0
    assert figures["ebr"] <= 1 and figures["mult18"] == 0



def test_blocks_of_a_composite_kernel(tmp_path):
    # The closing is a dilation then an erosion: one row each, carries counted as two LUT4.
    table = blocks(Morph(operation="close", max_width=64), "close", tmp_path)
    assert {"dilate", "erode"} <= set(table)
    assert all(table[block]["lut4"] > 0 and table[block]["ff"] > 0 for block in ("dilate", "erode"))
    assert table["dilate"]["mult18"] == table["erode"]["mult18"] == 0
