"""The golden per-frame system: acquisition, tracking, gating, coasting, loss, result contract."""

import cv2
import numpy as np
import pytest

from lanner.golden.kalman import F_POS, Params
from lanner.golden.system import Config, Status, System, run
from synthetic import moving_target


def test_acquires_and_tracks_a_moving_target():
    frames, truth = moving_target()
    records = run(frames)
    assert records[0].status == Status.ACQUIRING and not records[0].detected
    for record, (x, y) in zip(records[1:], truth[1:]):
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
