# amaranth: UnusedElaboratable=no
"""The centroid/bbox accumulator in Amaranth's simulator: lanes 1, 2, 4, gates, full-size sums."""

import numpy as np
import pytest

from lanner import golden
from lanner.rtl.centroid import Centroid, gate_layout, moments_layout
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import check_record_kernel
from lanner.sim.frames import pack, seed_gaps
from mismatch import fails_at

# The top builds its kernels without the malformed-frame checks (docs/malformed.md): one seed of
# each case runs that build too, bit-exact on the same well-formed frames.
CHECKS = [(1, False), (2, False), (3, False), (1, True)]


def run(frames, gates, tmp_path, *, want=None, lanes=1, seed=1, max_width=64, max_height=64,
        well_formed=False):
    """The frames through Centroid, each with its gate, against ``want`` (by default golden's)."""
    if want is None:
        want = [golden.centroid(f, g)._asdict() for f, g in zip(frames, gates)]

    def setup(ctx, dut, n):
        ctx.set(dut.gate_en, gates[n] is not None)
        layout = gate_layout(max_width, max_height)
        ctx.set(dut.gate.as_value(), pack(layout, dict(zip("xywh", gates[n] or (0, 0, 0, 0)))))

    check_record_kernel(
        lambda: Centroid(max_width=max_width, max_height=max_height, lanes=lanes,
                         well_formed=well_formed),
        [f.astype(int) for f in frames], want, lanes=lanes, in_layout=pixel_layout(1, lanes),
        out_layout=moments_layout(max_width, max_height), seed=seed, gaps=seed_gaps(seed),
        setup=setup, idle_limit=max(2000, 4 * max_width), vcd=tmp_path / "centroid.vcd")


@pytest.mark.parametrize("seed, well_formed", CHECKS)
@pytest.mark.parametrize("lanes", [1, 2, 4])
def test_centroid_amaranth(lanes, seed, well_formed, tmp_path):
    rng = np.random.default_rng(seed)
    shapes = [(1, 4), (7, 4), (5, 12), (13, 8), (3, 64)] if lanes > 1 else \
             [(1, 1), (7, 3), (3, 7), (1, 9), (9, 1), (13, 11)]
    frames = [rng.random(s) < rng.choice([0.0, 0.02, 0.3, 1.0]) for s in shapes]
    gates = [None, (2, 1, 3, 4), None, (-3, -2, 50, 50), (1, 0, 2, 1), (40, 40, 3, 3)][:len(frames)]
    run(frames, gates, tmp_path, lanes=lanes, seed=seed, well_formed=well_formed)


@pytest.mark.parametrize("lanes", [1, 2, 4])
def test_centroid_amaranth_gate_edges(lanes, tmp_path):
    """Full frames and gates inside them (and one pixel past a corner, and empty): a pixel on
    each side of every gate edge is set, so an edge off by one changes the count."""
    frame = np.ones((9, 12), bool)
    gates = [(2, 3, 5, 4), (0, 0, 1, 1), (11, 8, 1, 1), (-1, -1, 3, 3), (3, 2, 0, 5), (4, 1, 7, 8)]
    run([frame] * len(gates), gates, tmp_path, lanes=lanes, seed=lanes)


@pytest.mark.parametrize("shape", [(1, 4096), (4096, 1)])
def test_centroid_amaranth_full_size_sums(shape, tmp_path):
    """All-ones first line and first column of a 4096 × 4096 build: the largest Σx and Σy."""
    frame = np.ones(shape, bool)
    run([frame], [None], tmp_path, max_width=4096, max_height=4096, seed=0)


def test_centroid_widths_hold_a_full_frame():
    layout = moments_layout(4096, 4096)
    pixels = 4096 * 4096
    for field, largest in [("count", pixels), ("sum_x", 4095 * pixels), ("sum_y", 4095 * pixels),
                           ("xmax", 4095), ("ymax", 4095)]:
        assert largest < 2 ** layout[field].shape.width, field


def test_centroid_amaranth_wrong_expectation_fails(tmp_path):
    frame = np.random.default_rng(7).random((6, 9)) < 0.4
    want = golden.centroid(frame)._asdict()
    want["xmax"] += 1
    with fails_at("frame 0, record field xmax: expected", tmp_path / "centroid.vcd"):
        run([frame], [None], tmp_path, want=[want])
