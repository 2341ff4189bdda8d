# amaranth: UnusedElaboratable=no
"""The 3×3 morphology kernels in Amaranth's simulator: the fast path, lanes 1, 2 and 4."""

import numpy as np
import pytest

from lanner import golden
from lanner.rtl.morph import OPERATIONS, Morph
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import check_stream_kernel
from lanner.sim.frames import seed_gaps
from mismatch import fails_at

# The top builds its kernels without the malformed-frame checks (docs/malformed.md): one seed of
# each case runs that build too, bit-exact on the same well-formed frames.
CHECKS = [(1, False), (2, False), (3, False), (1, True)]


def run(operation, frames, expected, seed, lanes, tmp_path, well_formed=False):
    check_stream_kernel(
        lambda: Morph(operation=operation, max_width=64, lanes=lanes, well_formed=well_formed),
        frames, expected,
        lanes=lanes, in_layout=pixel_layout(1, lanes), out_layout=pixel_layout(1, lanes),
        seed=seed, gaps=seed_gaps(seed), vcd=tmp_path / "morph.vcd", idle_limit=2000)


@pytest.mark.parametrize("seed, well_formed", CHECKS)
@pytest.mark.parametrize("lanes", [1, 2, 4])
@pytest.mark.parametrize("operation", OPERATIONS)
def test_morph_amaranth(operation, lanes, seed, well_formed, tmp_path):
    rng = np.random.default_rng(seed)
    shapes = [(1, 4), (7, 4), (5, 12), (13, 8)] if lanes > 1 else \
             [(1, 1), (7, 3), (3, 7), (1, 9), (9, 1), (13, 11)]
    frames = [rng.random(s) < rng.uniform(0.1, 0.9) for s in shapes]
    frames += [np.zeros(shapes[-1], bool), np.ones(shapes[-1], bool)]
    expected = [getattr(golden, operation)(f).astype(int) for f in frames]
    run(operation, [f.astype(int) for f in frames], expected, seed, lanes, tmp_path, well_formed)


def test_morph_amaranth_wrong_expectation_fails(tmp_path):
    frame = np.random.default_rng(7).random((6, 9)) < 0.4
    expected = golden.close(frame).astype(int)
    expected[3, 4] ^= 1
    with fails_at(r"frame 0, row 3, column 4: expected \d, got \d", tmp_path / "morph.vcd"):
        run("close", [frame.astype(int)], [expected], 1, 1, tmp_path)


def test_morph_rejects_bad_build_parameters():
    with pytest.raises(ValueError, match="Operation must be one of dilate, erode, close, not 'open'"):
        Morph(operation="open", max_width=64)
    with pytest.raises(ValueError, match="Maximum width must be a positive integer, not 0"):
        Morph(operation="close", max_width=0)
