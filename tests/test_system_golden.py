"""The golden per-frame system: acquisition, tracking, gating, coasting, loss, confirmation, sky
limit, blob selection, result contract."""

import csv

import cv2
import numpy as np
import pytest

from lanner.golden.centroid import Moments, centroid
from lanner.golden.contrast import contrast, score
from lanner.golden.kalman import F_POS, Params, Prediction
from lanner.golden.roi import Window
from lanner.golden.segment import segment
from lanner.golden.system import (CONTRAST_CELL, CONTRAST_DISTANCE, Config, Flags, Record, Status,
                                  System, run)
from lanner.golden.threshold import Polarity, adaptive_threshold
from lanner.golden.weighted import weighted_moments
from lanner.host.data import demo_frame_path
from synthetic import colour, cross_with_block, moving_target


def test_acquires_and_tracks_a_moving_target():
    frames, truth = moving_target()
    records = run(frames)
    # Frame 0 has no sky rows (no horizon, no estimate yet), frame 1 acquires, measured from
    # frame 2 on; reported once 3 of the last 4 frames were measured.
    assert records[0].sky == 0 and records[1].sky > 0
    assert [r.status for r in records[:3]] == [Status.ACQUIRING] * 2 + [Status.TRACKING]
    assert [r.measured for r in records[:5]] == [False, False, True, True, True]
    assert [r.detected for r in records[:5]] == [False, False, False, False, True]
    for record, (x, y) in zip(records[4:], truth[4:]):
        assert record.status == Status.TRACKING and record.detected
        # The silhouette may take a neighbour pixel: its centroid is within a pixel of the centre.
        assert abs(record.x / (1 << F_POS) - x) < 1 and abs(record.y / (1 << F_POS) - y) < 1
        # The wingspan is the silhouette's bounding-box width (docs/system.md step 8), and the
        # silhouette holds the whole 9-pixel cross. Sky beside a dark target is brighter than
        # the local mean, which the target pulls down: the bright ROI threshold marks some of
        # it, so the silhouette may be a few pixels wider.
        s = record.silhouette
        assert record.wing == (s.xmax - s.xmin + 1) << F_POS and record.wing >> F_POS <= 15
        assert s.xmin + record.roi.x <= x - 4 and s.xmax + record.roi.x >= x + 4


def test_coasts_through_a_gap_then_loses_the_track():
    config = Config(kalman=Params(miss_limit=3))
    frames, _ = moving_target(frames=20, hidden=set(range(8, 20)))
    statuses = [r.status for r in run(frames, config)]
    assert statuses[7] == Status.TRACKING
    assert statuses[8:11] == [Status.COASTING] * 3
    assert statuses[11] == Status.LOST
    assert statuses[12] == Status.ACQUIRING


def test_recovers_after_a_short_gap():
    frames, truth = moving_target(frames=20, hidden={9, 10})
    records = run(frames)
    assert [r.status for r in records[9:11]] == [Status.COASTING] * 2
    assert records[11].status == Status.TRACKING
    assert abs(records[11].x / (1 << F_POS) - truth[11][0]) < 1


def test_gate_ignores_a_distractor_while_tracking():
    frames, _ = moving_target(frames=10)
    for frame in frames[5:]:
        frame[100:110, 180:190] = 20     # a dark cloud corner far from the target
    records = run(frames)
    for record in records[5:]:
        assert record.status == Status.TRACKING
        g = record.global_moments
        assert g.count and g.xmax < 180, "the gate should keep the distractor out"


def test_acquisition_takes_the_largest_compact_blob_without_the_local_contrast():
    frames, truth = moving_target(frames=6)
    for frame in frames:
        frame[5:8, 5] = 90          # a 3-pixel speck: smaller than the target
        frame[100:103, :] = 60      # a band across the frame: too wide to be a candidate
    records = run(frames, Config(c_g=20, polarity_l=Polarity(0)))
    # Frame 0 has no sky rows (no horizon, no estimate yet): frame 1 acquires.
    assert records[1].blob.xmin == truth[1][0] - 4
    assert records[2].measured and abs((records[2].silhouette.xmin + records[2].roi.x)
                                       - (truth[2][0] - 4)) <= 1


def test_acquisition_takes_the_highest_peak_then_the_largest():
    """With the local contrast the blob of the highest peak score wins: the isolated speck
    stands out more than the target's cross, whose arms reach its neighbour cells; among blobs
    of equal peaks the largest. The global threshold's marks join (``c_g`` 20), so that the
    target's blob is its whole cross."""
    cfg = Config(c_g=20)
    frames, truth = moving_target(frames=1)
    frame = frames[0]
    frame[5:8, 5] = 90
    peaks = [int(score(frame)[ys, xs].max()) for ys, xs in
             ((slice(5, 8), 5), (slice(truth[0][1] - 1, truth[0][1] + 2),
                                 slice(truth[0][0] - 4, truth[0][0] + 5)))]
    assert peaks[0] > peaks[1]
    blob = run([frame, frame], cfg)[1].blob     # frame 0 has no sky rows: frame 1 acquires
    assert blob.xmin <= 5 <= blob.xmax and blob.ymax <= 8
    twin = frame.copy()
    twin[5:8, 5] = frame[5:8, 9]    # no speck: the target is the one candidate
    assert run([twin, twin], cfg)[1].blob.xmin == truth[0][0] - 4


def test_nothing_below_the_sky_limit():
    frames, truth = moving_target(frames=8)
    below = truth[0][1] - 5 + 8      # the horizon 5 rows above the target, plus the margin
    records = run(frames, horizons=[below] * 8)
    assert not any(r.measured for r in records)
    assert all(r.sky == below - 8 and r.global_moments.count == 0 for r in records)
    assert any(r.detected for r in run(frames, horizons=[119] * 8))


def test_sky_limit_from_dense_rows_without_attitude():
    frames, _ = moving_target(frames=6)
    for frame in frames:
        frame[100:] = np.where(np.arange(200) % 3, 60, 200).astype(np.uint8)   # "ground"
    records = run(frames)
    # The first frame has no estimate yet: no sky rows, nothing searched.
    assert records[0].sky == 0 and records[0].blob.count == 0
    assert all(r.sky < 100 for r in records[1:]) and records[-1].detected
    # With the estimate off, every row is sky from the first frame on: the ground is gated in.
    records = run(frames, Config(sky_step=0))
    assert all(r.sky == 120 for r in records) and records[0].global_moments.ymax >= 100


def test_oversized_silhouette_is_no_measurement():
    frames, _ = moving_target(frames=6)
    records = run(frames, Config(blob_max=8))     # the cross is 9 px wide
    assert not any(r.measured for r in records)
    frames, _ = moving_target(frames=6, speed=(0.0, 0.0))
    frames[3][30:50, 50:70] = 90                  # the ROI grows into a block
    record = run(frames, Config(blob_max=12))[3]
    assert not record.measured and record.flags & Flags.REJECTED


def test_rejection_at_the_blob_max_bound():
    """A silhouette whose box side (xmax - xmin or ymax - ymin) reaches blob_max is rejected;
    with blob_max one larger it is measured."""
    frames, truth = moving_target(frames=4, speed=(0.0, 0.0))
    x, y = truth[0]
    for frame in frames:
        frame[y, x + 5:x + 7] = 140     # seen by the ROI thresholds (c_r 8), not by b1 (c_g 20)
    record = run(frames)[2]             # frame 1 acquires (frame 0 has no sky rows)
    s, blob = record.silhouette, record.blob
    side = max(s.xmax - s.xmin, s.ymax - s.ymin)
    # The acquisition blob (the cross in b1) must fit either way, for the ROI to be placed.
    # (record.blob is frame 2's own blob, as frame 1's: the target stands still.)
    assert record.measured and max(blob.xmax - blob.xmin, blob.ymax - blob.ymin) < side
    assert run(frames, Config(blob_max=side + 1))[2].measured
    bound = run(frames, Config(blob_max=side))[2]
    assert not bound.measured and bound.flags & Flags.REJECTED


def measurements(image, record, cfg):
    """A record's binary and weighted measurements (x, y) in F_POS fraction bits, by hand from
    the operators' definitions on its frame and ROI; the weighted one None when Σw = 0."""
    binary = adaptive_threshold(image, cfg.k_g, cfg.c_g, cfg.polarity)
    if cfg.polarity_l:
        binary |= contrast(image, CONTRAST_CELL, CONTRAST_DISTANCE, cfg.c_l, cfg.polarity_l)
    x0, y0, w, h = record.roi
    gray_roi, marker_roi = image[y0:y0 + h, x0:x0 + w], binary[y0:y0 + h, x0:x0 + w]
    silhouette = segment(gray_roi, marker_roi, cfg.k_r, cfg.c_r, cfg.max_passes).silhouette
    moments = centroid(silhouette)
    assert moments == record.silhouette
    weights = weighted_moments(gray_roi, marker_roi, silhouette)

    def fixed(origin, total, n):     # origin + total / n, rounded half up
        return (origin << F_POS) + (2 * (total << F_POS) + n) // (2 * n)

    plain = fixed(x0, moments.sum_x, moments.count), fixed(y0, moments.sum_y, moments.count)
    if not weights.weight:
        return plain, None
    return plain, (fixed(x0, weights.sum_x, weights.weight), fixed(y0, weights.sum_y, weights.weight))


@pytest.mark.parametrize("weighted", [1, 0])
def test_the_measurement_is_the_weighted_or_the_binary_centroid(weighted):
    """A cross with a faint right wingtip: the binary centroid counts the tip's pixels as the
    core's, the weighted one (docs/system.md step 8) by their contrast, so the two differ."""
    frames, truth = moving_target(frames=8)
    for frame, (x, y) in zip(frames, truth):
        frame[y, x + 3:x + 5] = 140
    cfg = Config(weighted=weighted)
    detected = [(frame, r) for frame, r in zip(frames, run(frames, cfg)) if r.detected]
    assert len(detected) >= 4
    for frame, record in detected:
        plain, weighted_xy = measurements(frame, record, cfg)
        assert weighted_xy not in (None, plain)
        assert (record.x, record.y) == (weighted_xy if weighted else plain)


def test_a_silhouette_at_the_background_level_is_measured_by_its_binary_centroid():
    """A sky ramp darkening to the right and a cross near the left edge, where the ROI is cut
    by the frame at column 0: the ROI's background (the mean of its unmarked pixels) is the
    sky's level at the ROI's middle column 14, 207, and a target at that level stands out from
    its own sky (231) but weighs nothing: Σw = 0, so the binary centroid stands."""
    ramp = (249 - 3 * np.arange(64)).astype(np.uint8)
    frame = np.tile(ramp, (60, 1))
    frame[30, 2:9] = frame[29:32, 6] = 207      # the left arm longer: the centroid off-column
    cfg = Config(c_g=20, polarity=Polarity.DARK, polarity_l=Polarity(0), sky_step=0)
    records = run([frame] * 6, cfg)
    assert records[-1].detected
    for record in records:
        if record.detected:
            plain, weighted_xy = measurements(frame, record, cfg)
            assert weighted_xy is None and (record.x, record.y) == plain
            assert record.x % (1 << F_POS)


def test_an_unconfirmed_track_reports_nothing():
    frames, _ = moving_target(frames=12, hidden={3, 5, 7, 9, 11})    # acquired in frame 1
    records = run(frames, Config(confirm_n=3, confirm_m=3))
    assert any(r.measured for r in records) and not any(r.detected for r in records)


@pytest.mark.parametrize("field, value, message", [
    ("blob_max", 0, "blob_max must be a positive integer, not 0"),
    ("confirm_n", 5, "confirm_n must be at most confirm_m"),
    ("sky_margin", -1, "sky_margin must not be negative, not -1"),
])
def test_rejects_bad_config(field, value, message):
    with pytest.raises(ValueError, match=message):
        System(Config()._replace(**{field: value}))


def test_record_contract_values():
    """as_json of two hand-made records, field by field (docs/system.md)."""
    px = 1 << F_POS
    silhouette = Moments(5, 30, 45, 4, 8, 9, 9)
    prediction = Prediction(53 * px, 20 * px + px // 4, 5 * px, 99, 98, 200, 1, 0, 4)
    detected = Record(7, Status.TRACKING, Flags.NOT_CONVERGED | Flags.SATURATED,
                      Moments(6, 300, 120, 48, 56, 19, 21), Moments(6, 300, 120, 48, 56, 19, 21),
                      100, Window(44, 11, 17, 17), 3, silhouette, True, True,
                      52 * px + px // 2, 20 * px, 5 * px, prediction)
    moments = {"count": 5, "sum_x": 30, "sum_y": 45, "xmin": 4, "xmax": 8, "ymin": 9, "ymax": 9}
    found = {"count": 6, "sum_x": 300, "sum_y": 120, "xmin": 48, "xmax": 56, "ymin": 19, "ymax": 21}
    assert detected.as_json() == {
        "frame": 7, "detected": True, "x": 52.5, "y": 20.0, "wing_px": 5.0, "status": "tracking",
        "flags": ["not_converged", "saturated"], "roi": [44, 11, 17, 17], "recall_passes": 3,
        "measured": True, "sky_rows": 100, "global": found, "blob": found,
        "silhouette": moments, "predicted": {"x": 53.0, "y": 20.25, "wing": 5.0}}
    coasting = detected._replace(status=Status.COASTING, flags=Flags.REJECTED, measured=False,
                                 detected=False, x=0, y=0, wing=0)
    assert coasting.as_json() == {
        **detected.as_json(), "detected": False, "x": None, "y": None, "wing_px": None,
        "status": "coasting", "flags": ["rejected"], "measured": False}


def test_colour_frames_are_converted_as_opencv_does():
    frames, _ = moving_target(frames=6)
    bgr = colour(frames)
    records = run(bgr)
    assert records == run([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in bgr])
    assert records != run([f[..., ::-1].copy() for f in bgr]), "R and B must matter here"
    assert any(r.detected for r in records)


def test_the_bundled_real_colour_frame():
    """The real colour frame (the aircraft drifting over it): the records of OpenCV's gray."""
    image = cv2.imread(str(demo_frame_path()), cv2.IMREAD_COLOR)
    frames = [np.roll(image, (n // 2, n), axis=(0, 1)) for n in range(3)]
    records = run(frames)
    assert records == run([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames])
    assert records != run([f[..., ::-1].copy() for f in frames]), "R and B must matter here"


def test_rejects_bad_frames():
    system = System()
    with pytest.raises(ValueError, match="uint8"):
        system.step(np.zeros((4, 4), np.float32))
    with pytest.raises(ValueError, match="empty"):
        system.step(np.zeros((0, 4), np.uint8))


def test_real_clip_detects_inside_the_labels(halmstad_frames):
    """The first 10 colour frames of a real clip: the records of OpenCV's gray of them; the
    aircraft is detected once confirmed, every detection inside its labelled box."""
    clips = halmstad_frames[0].parent.parent / "clips"
    capture = cv2.VideoCapture(str(clips / "V_AIRPLANE_012.mp4"))
    frames = []
    while len(frames) < 10:
        ok, frame = capture.read()
        assert ok, f"cannot read {clips}"
        frames.append(frame)
    records = run(frames)
    assert records == run([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames])
    with (clips / "V_AIRPLANE_012_LABELS.csv").open() as labels:
        boxes = {int(row["frame"]): [float(row[k]) for k in ("x", "y", "width", "height")]
                 for row in csv.DictReader(labels)}
    detections = [r.as_json() for r in records if r.detected]
    assert len(detections) >= 5
    for d in detections:
        x, y, w, h = boxes[d["frame"]]
        assert x - 1 <= d["x"] <= x + w + 1 and y - 1 <= d["y"] <= y + h + 1, d


@pytest.mark.parametrize("width, kept", [(16, True), (17, False)])
def test_growth_rule_rejects_a_silhouette_that_jumps(width, kept):
    """While tracking, a silhouette as wide as 2·max(span, growth) + growth is no measurement
    (docs/system.md step 8): the cross's span is 7, so the limit is 2·8 + 8 = 24 px of side
    (xmax − xmin); the 24 px wide silhouette (side 23) stays, kept by the floor (2·7 + 8 = 22
    would reject it), the 25 px one (side 24, the limit itself) is rejected and the track
    coasts; blob_max alone (96) would keep both, and the growth 128 does."""
    frames = cross_with_block(width)
    records = run(frames, horizons=[60] * len(frames))
    before, jump = records[6], records[7]
    assert before.status == Status.TRACKING and before.silhouette.width < 10
    assert before.prediction.wing >> F_POS < 8         # the span, rounded, is below the floor
    assert jump.silhouette.width == (24 if kept else 25)
    assert jump.measured == kept and bool(jump.flags & Flags.REJECTED) == (not kept)
    assert jump.status == (Status.TRACKING if kept else Status.COASTING)
    assert all(r.measured for r in run(frames, Config(growth=128), horizons=[60] * len(frames))[1:])
