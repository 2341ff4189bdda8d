# amaranth: UnusedElaboratable=no
"""ROI segmentation (thresholds, closing, recall, moments) in Amaranth's simulator, against golden."""

import cv2
import numpy as np
import pytest

from lanner import golden
from lanner.golden.segment import segment
from lanner.host.data import DEMO_LABEL, demo_frame_path
from lanner.rtl.centroid import moments_layout
from lanner.rtl.recall import status_layout
from lanner.rtl.segment import RoiSegment
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import simulate_ports, waveform_on_failure
from lanner.sim.frames import check_beats, check_records, frame_beats, seed_gaps
from mismatch import fails_at

MAX_ROI = 48


def real_rois():
    """ROIs around the aircraft of the bundled frame, with the global threshold as marker."""
    gray = golden.gray(cv2.imread(str(demo_frame_path()), cv2.IMREAD_COLOR))
    marker = golden.adaptive_threshold(gray, 7, 20, golden.Polarity.BOTH)
    x, y = int(DEMO_LABEL[0]) + 10, int(DEMO_LABEL[1]) + 4
    return [(gray[y:y + h, x:x + w], marker[y:y + h, x:x + w]) for w, h in ((46, 30), (33, 21))]


def synthetic_roi(rng, rows, cols):
    """A small dark aircraft-like cross on a noisy sky, with a cloud edge."""
    gray = rng.normal(150, 3, (rows, cols))
    gray[:, : cols // 5] += 25
    cy, cx = rows // 2, cols // 2
    gray[cy, max(cx - 6, 0):cx + 7] -= 60
    gray[max(cy - 2, 0):cy + 3, cx] -= 60
    gray = np.clip(gray, 0, 255).astype(np.uint8)
    marker = np.zeros((rows, cols), bool)
    marker[cy, cx] = True
    return gray, marker


def run(cases, k, c, seed, tmp_path, *, results=None, max_passes=golden.recall.__defaults__[0],
        standalone=True, well_formed=False):
    """The cases through a RoiSegment, checked against ``results`` (by default golden's), with
    a waveform on a mismatch. Not standalone (the top's), it takes the ROI thresholds' mask
    instead of the gray ROI and gives no moments."""
    if results is None:
        results = [segment(g, mk, k, c, max_passes) for g, mk in cases]
    pixels = sum(gray.size for gray, _ in cases)
    markers = [b for _, mk in cases for b in frame_beats(mk.astype(int))]
    outputs = {"silhouette": (pixel_layout(1), pixels), "status": (status_layout, len(cases))}
    if standalone:
        build = {"k": k}
        first = {"gray": (pixel_layout(8), [b for g, _ in cases for b in frame_beats(g)])}
        outputs["moments"] = (moments_layout(MAX_ROI, MAX_ROI), len(cases))
    else:
        build = {"standalone": False}
        masks = [golden.adaptive_threshold(g, k, c, golden.Polarity.BOTH).astype(int)
                 for g, _ in cases]
        first = {"mask": (pixel_layout(1), [b for mask in masks for b in frame_beats(mask)])}

    def setup(ctx, dut):
        if standalone:
            ctx.set(dut.c, c)
        ctx.set(dut.max_passes, max_passes)

    def simulate(vcd):
        return simulate_ports(
            RoiSegment(max_roi=MAX_ROI, well_formed=well_formed, **build),
            inputs={**first, "marker": (pixel_layout(1), markers)}, outputs=outputs,
            seed=seed, gaps=seed_gaps(seed), setup=setup, idle_limit=50_000, vcd=vcd)

    def compare(got):
        check_records([{"passes": r.passes, "not_converged": int(not r.converged)}
                       for r in results], got["status"])
        if standalone:
            check_records([r.moments._asdict() for r in results], got["moments"])
        check_beats([r.silhouette.astype(int) for r in results], got["silhouette"])

    waveform_on_failure(simulate, tmp_path / "segment.vcd", check=compare)
    return results


def cases(seed):
    rng = np.random.default_rng(seed)
    return real_rois() + [synthetic_roi(rng, 21, 27), synthetic_roi(rng, 9, 13)]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_segment_amaranth(seed, tmp_path):
    results = run(cases(seed), 7, 8, seed, tmp_path)
    assert results[0].moments.count > 0, "the aircraft's silhouette should not be empty"


@pytest.mark.parametrize("seed, well_formed", [(4, False), (5, True)])
def test_segment_amaranth_on_a_thresholded_mask(seed, well_formed, tmp_path):
    """The top's mode: the closing and the recall alone, on the shared threshold's mask; as the
    top builds it, without the malformed-frame checks (docs/malformed.md), for one seed."""
    results = run(cases(seed), 7, 8, seed, tmp_path, standalone=False, well_formed=well_formed)
    assert results[0].moments.count > 0


def test_segment_amaranth_wrong_expectation_fails(tmp_path):
    case = synthetic_roi(np.random.default_rng(6), 9, 13)
    result = segment(*case, 7, 8)
    silhouette = result.silhouette.copy()
    silhouette[4, 6] ^= True
    with fails_at(r"frame 0, row 4, column 6: expected \d, got \d", tmp_path / "segment.vcd"):
        run([case], 7, 8, 1, tmp_path, results=[result._replace(silhouette=silhouette)])


def test_segment_k_only_when_standalone():
    with pytest.raises(ValueError, match="only a standalone segmentation has, not k=7"):
        RoiSegment(k=7, standalone=False)
    with pytest.raises(ValueError, match="odd integer of at least 3, not None"):
        RoiSegment()
