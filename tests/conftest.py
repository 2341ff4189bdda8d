from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"
HALMSTAD_FRAMES = SHARED / "data" / "real" / "halmstad" / "dev" / "frames"


@pytest.fixture(scope="session")
def build_root():
    """Where simulator builds and runs (logs, waveforms) are kept after the tests."""
    root = REPO / "build" / "tests"
    root.mkdir(parents=True, exist_ok=True)
    return root


@pytest.fixture(scope="session")
def halmstad_frames():
    """The real dev frames from ../shared, or a skip when the shared data is absent."""
    frames = sorted(HALMSTAD_FRAMES.glob("*.png"))
    if not frames:
        pytest.skip(f"shared data not found at {HALMSTAD_FRAMES}")
    return frames


AOT_FRAMES = SHARED / "data" / "real" / "aot"


@pytest.fixture(scope="session")
def aot_frames():
    """The folder of ../shared's ten AOT frames, or a skip when the shared data is absent."""
    if not (AOT_FRAMES / "approx_locations_NOT_GROUND_TRUTH.json").is_file():
        pytest.skip(f"shared AOT frames not found at {AOT_FRAMES}")
    return AOT_FRAMES
