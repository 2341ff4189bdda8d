"""Data bundled with lanner: a real sky frame with an aircraft (CC0, see ``assets/README.md``)."""

from importlib.resources import files

__all__ = ["DEMO_FRAME", "DEMO_LABEL", "DEMO_BAND", "demo_frame_path"]

DEMO_FRAME = "V_AIRPLANE_012_f100.png"
#: The dataset's box around the aircraft: x, y (top-left corner), width, height, in pixels.
DEMO_LABEL = (399.01, 338.11, 65.74, 35.36)
#: Rows (start, stop) of the frame around the aircraft, whole lines: a quarter of the frame's
#: pixels, for testbenches that run the real frame at a few thousand pixels a second.
DEMO_BAND = (280, 409)


def demo_frame_path():
    """Path of the bundled demo frame."""
    return files(__package__).joinpath("assets", DEMO_FRAME)
