"""The golden per-frame system: acquisition, tracking, gating, coasting, loss, confirmation, sky
limit, blob selection, result contract."""

import cv2
import numpy as np
import pytest

from lanner.golden.kalman import F_POS, Params
from lanner.golden.system import Config, Flags, Status, System, run
from synthetic import moving_target


def test_acquires_and_tracks_a_moving_target():
    frames, truth = moving_target()
    records = run(frames)
    assert records[0].status == Status.ACQUIRING and not records[0].detected
    # Measured from frame 1 on; reported once 3 of the last 4 frames were measured.
    assert [r.measured for r in records[:4]] == [False, True, True, True]
    assert [r.detected for r in records[:4]] == [False, False, False, True]
    for record, (x, y) in zip(records[3:], truth[3:]):
        assert record.status == Status.TRACKING and record.detected
        # The silhouette may take a neighbour pixel: its centroid is within a pixel of the centre.
        assert abs(record.x / (1 << F_POS) - x) < 1 and abs(record.y / (1 << F_POS) - y) < 1
        # Sky beside a dark target is brighter than the local mean, which the target pulls down:
        # the bright ROI threshold marks some of it, so the silhouette is a few pixels wider.
        assert 9 <= record.wing >> F_POS <= 15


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


def test_acquisition_takes_the_largest_compact_blob():
    frames, truth = moving_target(frames=6)
    for frame in frames:
        frame[5:8, 5] = 90          # a 3-pixel speck: smaller than the target
        frame[100:103, :] = 60      # a band across the frame: too wide to be a candidate
    records = run(frames)
    assert records[0].blob.xmin == truth[0][0] - 4
    assert records[1].measured and abs((records[1].silhouette.xmin + records[1].roi.x)
                                       - (truth[1][0] - 4)) <= 1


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
    assert records[0].sky == 120 and all(r.sky < 100 for r in records[1:])
    assert records[-1].detected


def test_oversized_silhouette_is_no_measurement():
    frames, _ = moving_target(frames=6)
    records = run(frames, Config(blob_max=8))     # the cross is 9 px wide
    assert not any(r.measured for r in records)
    frames, _ = moving_target(frames=6, speed=(0.0, 0.0))
    frames[3][30:50, 50:70] = 90                  # the ROI grows into a block
    record = run(frames, Config(blob_max=12))[3]
    assert not record.measured and record.flags & Flags.REJECTED


def test_an_unconfirmed_track_reports_nothing():
    frames, _ = moving_target(frames=12, hidden={2, 4, 6, 8, 10})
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


def test_record_contract_fields():
    frames, _ = moving_target(frames=3)
    for n, record in enumerate(run(frames)):
        data = record.as_json()
        for key in ("frame", "detected", "x", "y", "wing_px", "status"):
            assert key in data
        assert data["frame"] == n
        assert (data["x"] is None) == (not data["detected"])


def test_colour_frames_are_converted_to_gray():
    frames, _ = moving_target(frames=4)
    colour = [np.repeat(f[..., None], 3, axis=2) for f in frames]
    assert [r.as_json() for r in run(colour)] == [r.as_json() for r in run(frames)]


def test_rejects_bad_frames():
    system = System()
    with pytest.raises(ValueError, match="uint8"):
        system.step(np.zeros((4, 4), np.float32))
    with pytest.raises(ValueError, match="empty"):
        system.step(np.zeros((0, 4), np.uint8))


def test_real_clip_runs(halmstad_frames):
    clip = halmstad_frames[0].parent.parent / "clips" / "V_AIRPLANE_012.mp4"
    capture = cv2.VideoCapture(str(clip))
    frames = []
    while len(frames) < 10:
        ok, frame = capture.read()
        assert ok, f"cannot read {clip}"
        frames.append(frame)
    records = run(frames)
    assert len(records) == 10 and all(r.frame == n for n, r in enumerate(records))
