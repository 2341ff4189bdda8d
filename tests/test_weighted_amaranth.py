# amaranth: UnusedElaboratable=no
"""The contrast-weighted centroid's sums in Amaranth's simulator, against golden: random ROIs of
odd sizes, the named edge cases, the largest sums, the well-formed build."""

import numpy as np
import pytest

from lanner.rtl.stream import pixel_layout
from lanner.rtl.weighted import WeightedCentroid, weighted_layout
from lanner.sim.amaranth_stream import simulate_ports, waveform_on_failure
from lanner.sim.frames import check_records, frame_beats, seed_gaps
from lanner.sim.testbench.weighted import edge_cases, expected, largest_case, random_cases, \
    roi_frame
from mismatch import fails_at

# The top builds its kernels without the malformed-frame checks (docs/malformed.md): one seed of
# each case runs that build too, bit-exact on the same well-formed frames.
CHECKS = [(1, False), (2, False), (3, False), (1, True)]


def check(cases, tmp_path, *, want=None, seed=1, max_roi=24, well_formed=False):
    """The (gray, marker, silhouette) cases through the kernel against ``want`` (by default
    golden's), a waveform on a mismatch."""
    if want is None:
        want = [expected(*case) for case in cases]
    layout = weighted_layout(max_roi)

    def simulate(vcd):
        dut = WeightedCentroid(max_roi=max_roi, well_formed=well_formed)
        inputs = {"roi": (pixel_layout(9), [b for g, k, _ in cases
                                            for b in frame_beats(roi_frame(g, k))]),
                  "silhouette": (pixel_layout(1), [b for _, _, s in cases
                                                   for b in frame_beats(s.astype(int))])}
        return simulate_ports(dut, inputs, {"o": (layout, len(cases))}, seed=seed,
                              gaps=seed_gaps(seed), idle_limit=20 * max_roi ** 2 + 2000,
                              vcd=vcd)["o"]

    waveform_on_failure(simulate, tmp_path / "weighted.vcd",
                        check=lambda records: check_records(want, records))


@pytest.mark.parametrize("seed, well_formed", CHECKS)
def test_weighted_amaranth_random(seed, well_formed, tmp_path):
    check(random_cases(np.random.default_rng(seed), 8, 19), tmp_path, seed=seed,
          well_formed=well_formed)


@pytest.mark.parametrize("name", sorted(edge_cases()))
def test_weighted_amaranth_edge_case(name, tmp_path):
    check([edge_cases()[name]], tmp_path)


def test_weighted_amaranth_largest_sums(tmp_path):
    check([largest_case(24)], tmp_path, max_roi=24)


def test_weighted_widths_hold_a_full_roi():
    layout = weighted_layout(128)
    pixels = 128 * 128
    for field, largest in [("weight", 255 * pixels), ("sum_x", 255 * 127 * pixels),
                           ("sum_y", 255 * 127 * pixels)]:
        assert largest < 2 ** layout[field].shape.width, field


def test_weighted_amaranth_wrong_expectation_fails(tmp_path):
    case = random_cases(np.random.default_rng(7), 1, 9)[0]
    want = expected(*case)
    want["sum_y"] += 1
    with fails_at("frame 0, record field sum_y: expected", tmp_path / "weighted.vcd"):
        check([case], tmp_path, want=[want])
