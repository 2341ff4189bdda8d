# amaranth: UnusedElaboratable=no
"""Yosys synth_ecp5 (YoWASP) on the closing: the resource figures of docs/kernels.md stay
reproducible (the tools are pinned exactly, so the counts are too)."""

from pathlib import Path

from lanner.bitstream.synth import blocks, synthesize
from lanner.rtl.morph import Morph

KERNELS_MD = Path(__file__).resolve().parents[1] / "docs" / "kernels.md"


def documented(kernel):
    """LUT4, FF, EBR and MULT18X18D of ``kernel``'s row in docs/kernels.md's resource table."""
    for line in KERNELS_MD.read_text().splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if cells[0] == kernel:
            return dict(zip(("lut4", "ff", "ebr", "mult18"), map(int, cells[1:5])))
    raise AssertionError(f"docs/kernels.md has no row {kernel!r}")


def test_closing_as_documented(tmp_path):
    figures = synthesize(Morph(operation="close", max_width=2304), "morph", tmp_path)
    want = documented("morph close, max width 2304")
    assert {key: figures[key] for key in want} == want


def test_blocks_of_a_composite_kernel(tmp_path):
    # The closing is a dilation then an erosion, alike but for OR against AND: the same cells
    # each, one block RAM each at 2304 (the documented 2 EBR).
    table = blocks(Morph(operation="close", max_width=2304), "close", tmp_path)
    assert {"dilate", "erode"} <= set(table) and table["dilate"] == table["erode"]
    assert 2 * table["dilate"]["ebr"] == documented("morph close, max width 2304")["ebr"]
