"""The golden N-of-M confirmation against its definition, written without its state."""

import random

import pytest

from lanner.golden.confirm import Confirmation


def by_definition(measured, tracking, n, m):
    """Frame t is a detection when it has a measurement and its track (the run of tracking
    frames holding t) had, at some frame s of the run up to t, n measurements in frames
    s - m + 1 to s (frames before the run count)."""
    found = []
    for t in range(len(measured)):
        start = t
        while start > 0 and tracking[start - 1]:
            start -= 1
        confirmed = tracking[t] and any(sum(measured[max(0, s - m + 1):s + 1]) >= n
                                        for s in range(start, t + 1))
        found.append(bool(measured[t] and confirmed))
    return found


@pytest.mark.parametrize("seed", range(6))
def test_confirmation_follows_its_definition(seed):
    rng = random.Random(seed)
    for _ in range(40):
        m = rng.randint(1, 8)
        n = rng.randint(1, m)
        density, lost = rng.random(), rng.choice([0.0, 0.1, 0.3])
        measured = [rng.random() < density for _ in range(60)]
        tracking = [rng.random() >= lost for _ in range(60)]
        state = Confirmation(n, m)
        assert [state.step(a, b) for a, b in zip(measured, tracking)] == \
            by_definition(measured, tracking, n, m), (n, m, measured, tracking)


def test_a_new_track_counts_the_frames_before_it():
    state = Confirmation(3, 4)
    # Measurements while the filter has no track yet, then the track starts: confirmed at once.
    assert [state.step(True, t) for t in (False, False, True)] == [False, False, True]


@pytest.mark.parametrize("n, m, message", [
    (0, 4, "n must be a positive integer, not 0"),
    (3, 9, "m must be at most 8, not 9"),
    (5, 4, r"n must be at most m \(4\), not 5"),
])
def test_confirmation_rejects_bad_parameters(n, m, message):
    with pytest.raises(ValueError, match=message):
        Confirmation(n, m)
