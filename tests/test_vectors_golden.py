"""The golden model against frozen vectors: the Kalman block's words, the system's records and
the device's bytes for fixed inputs, as ``tests/data/make_vectors.py`` derived them from the
documents with an independent model (never from the golden model). A rounding or a rule that
drifts from its document fails here even when golden and gateware drift together."""

import pytest

from lanner.golden.kalman import F_POS, Kalman, Params
from lanner.golden.protocol import RESULT, encode_record
from lanner.golden.system import System
from lanner.golden.top import Device
from vectors import FIELDS, device_vectors, kalman_vectors, system_vectors


@pytest.mark.parametrize("vectors", kalman_vectors(), ids=lambda v: v["name"])
def test_kalman_vectors(vectors):
    model = Kalman(Params(**vectors["params"]))
    for n, (step, want) in enumerate(zip(vectors["steps"], vectors["predictions"])):
        got = list(model.step(None if step is None else tuple(step)))
        assert got == want, f"step {n}: {got} != {want}"


@pytest.mark.parametrize("sequence", system_vectors(), ids=lambda s: s[0])
def test_system_vectors(sequence):
    name, config, frames, horizons, records = sequence
    system = System(config)
    for n, (frame, horizon, want) in enumerate(zip(frames, horizons, records, strict=True)):
        got = list(RESULT.unpack(encode_record(system.step(frame, horizon))))
        wrong = [field for field, a, b in zip(FIELDS, got, want) if a != b]
        assert not wrong, f"frame {n}: {', '.join(wrong)} differ: {got} != {want}"


def test_device_vectors():
    stream, answer = device_vectors()
    assert Device().feed(stream) == answer


def test_the_vectors_cover_the_rules():
    """The vectors are worth freezing only if they reach the rules: every track status, every
    flag, detections, saturation, in every sequence a detection, weighted centroids that are
    not the binary ones and a silhouette the growth rule rejects (docs/system.md step 8)."""
    records = [r for *_, rs in system_vectors() for r in rs]
    column = {name: [r[FIELDS.index(name)] for r in records] for name in FIELDS}
    assert set(column["status"]) == {0, 1, 2, 3}
    assert {f & bit for f in column["flags"] for bit in (1, 4)} == {0, 1, 4}
    assert any(column["detected"]) and not all(column["detected"])
    for name, _, _, _, rows in system_vectors():
        detected = [dict(zip(FIELDS, r)) for r in rows if r[FIELDS.index("detected")]]
        assert detected, f"{name}: no detection"
        binary = [tuple((r[f"roi.{a}"] << F_POS) + (2 * (r[f"silhouette.sum_{a}"] << F_POS)
                                                     + r["silhouette.count"])
                        // (2 * r["silhouette.count"]) for a in "xy") for r in detected]
        assert any((r["x"], r["y"]) != b for r, b in zip(detected, binary)), name
    # The growth rule (docs/system.md step 8): a silhouette under blob_max, rejected.
    assert any(r[FIELDS.index("flags")] & 4 and max(
        r[FIELDS.index("silhouette.xmax")] - r[FIELDS.index("silhouette.xmin")],
        r[FIELDS.index("silhouette.ymax")] - r[FIELDS.index("silhouette.ymin")]) < config.blob_max
        for _, config, _, _, rows in system_vectors() for r in rows)
    predictions = [p for v in kalman_vectors() for p in v["predictions"]]
    assert {p[6] for p in predictions} == {0, 1, 2, 3} and any(p[8] for p in predictions)
