"""The per-frame system of DESIGN §5, in the gateware's exact integer arithmetic.

For every frame: global adaptive threshold → gated centroid → ROI capture (the window was fixed
before the frame) → ROI segmentation with recall → measurement → integer Kalman step → the next
frame's ROI and gate. :class:`System` emits one :class:`Record` per frame; the gateware top will
have to produce the same records, byte for byte.

Choices this model fixes (``docs/system.md``):

* The measurement is the silhouette's centroid in image coordinates and its bounding-box width,
  in 16 fraction bits: ``x = (x0 << 16) + (Σx · 2¹⁶ + n/2) // n`` (rounded half up).
* While a track exists (tracking or coasting) the ROI is centred on the prediction, of side
  ``wing + 2·margin + 1`` (predicted wingspan rounded to pixels), and the global centroid counts
  only pixels inside it (the gate). While acquiring, the ROI is centred on the previous frame's
  global centroid, of side ``global bbox width + 2·margin + 1``; with no global pixel there is no
  ROI. Sides are cut to the build's maximum ROI.
* A frame is a detection when the silhouette is not empty.
"""

import enum
from typing import NamedTuple

import numpy as np

from . import _check
from .centroid import Moments, centroid
from .gray import gray as to_gray
from .kalman import F_POS, Kalman, Params, Status as TrackStatus
from .recall import MAX_PASSES
from .roi import MAX_ROI, Window, capture
from .segment import segment
from .threshold import Polarity, adaptive_threshold

EMPTY = Moments(0, 0, 0, 0, 0, 0, 0)


class Status(enum.IntEnum):
    """Per-frame status of the record."""
    ACQUIRING = 0
    TRACKING = 1
    COASTING = 2
    LOST = 3


class Flags(enum.IntFlag):
    """Error bits of a record."""
    NONE = 0
    NOT_CONVERGED = 1    # the recall wave hit its pass cap
    SATURATED = 2        # a Kalman result was clamped


class Config(NamedTuple):
    """Runtime parameters, sent by the host (defaults documented in ``docs/system.md``).

    Members
    -------
    k_g, c_g, polarity : global threshold window, offset and polarity.
    k_r, c_r : ROI thresholds' window and offset (both polarities).
    margin : ROI margin around the wingspan, px.
    max_passes : recall pass cap.
    kalman : :class:`~lanner.golden.kalman.Params`.
    """
    k_g: int = 15
    c_g: int = 20
    polarity: Polarity = Polarity.BOTH
    k_r: int = 7
    c_r: int = 8
    margin: int = 20
    max_passes: int = MAX_PASSES
    kalman: Params = Params()


class Record(NamedTuple):
    """One frame's result."""
    frame: int
    status: int
    flags: int
    global_moments: Moments
    roi: Window
    passes: int
    silhouette: Moments
    detected: bool
    x: int          # measurement, image px with F_POS fraction bits (0 when not detected)
    y: int
    wing: int
    prediction: tuple

    def as_json(self):
        """The DESIGN §9 result fields plus everything else, JSON-ready."""
        scale = 1 << F_POS
        return {
            "frame": self.frame,
            "detected": self.detected,
            "x": self.x / scale if self.detected else None,
            "y": self.y / scale if self.detected else None,
            "wing_px": self.wing / scale if self.detected else None,
            "status": Status(self.status).name.lower(),
            "flags": [f.name.lower() for f in Flags if f and self.flags & f],
            "roi": list(self.roi),
            "recall_passes": self.passes,
            "global": self.global_moments._asdict(),
            "silhouette": self.silhouette._asdict(),
            "predicted": {"x": self.prediction.x / scale, "y": self.prediction.y / scale,
                          "wing": self.prediction.wing / scale},
        }


def _round_div(numerator, denominator):
    return (2 * numerator + denominator) // (2 * denominator)


def _square(cx, cy, wing_px, margin, max_roi):
    half = min(wing_px // 2 + margin, (max_roi - 1) // 2)
    return Window(cx - half, cy - half, 2 * half + 1, 2 * half + 1)


class System:
    """Runs frames through the per-frame semantics; call :meth:`step` for each frame in order.

    Parameters
    ----------
    config : Config
        Runtime parameters.
    max_roi : int
        Build parameter: largest ROI side.
    """

    def __init__(self, config=Config(), max_roi=MAX_ROI):
        self.config = config
        self.max_roi = _check.positive(max_roi, "max_roi")
        self.kalman = Kalman(config.kalman)
        self.frame = 0
        self.window = Window(0, 0, 0, 0)   # no ROI before the first frame
        self.gated = False

    def step(self, image):
        """Process one frame (2-D uint8 gray, or H×W×3 uint8 BGR); return its :class:`Record`."""
        image = np.asarray(image)
        if image.ndim == 3:
            image = to_gray(image)
        image = _check.gray_image(image)
        cfg = self.config
        window, gated = self.window, self.gated

        binary = adaptive_threshold(image, cfg.k_g, cfg.c_g, cfg.polarity)
        moments = centroid(binary, tuple(window) if gated else None)
        gray_roi, stored = capture(image, window, self.max_roi)
        marker_roi, _ = capture(binary, window, self.max_roi)

        flags = Flags.NONE
        passes, silhouette = 0, EMPTY
        if stored.w and stored.h:
            seg = segment(gray_roi, marker_roi, cfg.k_r, cfg.c_r, cfg.max_passes)
            passes, silhouette = seg.passes, seg.moments
            if not seg.converged:
                flags |= Flags.NOT_CONVERGED
        detected = silhouette.count > 0
        x = y = wing = 0
        if detected:
            n = silhouette.count
            x = (stored.x << F_POS) + _round_div(silhouette.sum_x << F_POS, n)
            y = (stored.y << F_POS) + _round_div(silhouette.sum_y << F_POS, n)
            wing = silhouette.width << F_POS
        prediction = self.kalman.step((x, y, wing) if detected else None)
        if prediction.saturated:
            flags |= Flags.SATURATED
        status = {TrackStatus.IDLE: Status.ACQUIRING, TrackStatus.TRACKING: Status.TRACKING,
                  TrackStatus.COASTING: Status.COASTING, TrackStatus.LOST: Status.LOST}[prediction.status]

        # The next frame's ROI and gate, fixed now.
        half_px = 1 << (F_POS - 1)
        if status in (Status.TRACKING, Status.COASTING):
            self.window = _square((prediction.x + half_px) >> F_POS, (prediction.y + half_px) >> F_POS,
                                  max((prediction.wing + half_px) >> F_POS, 0), cfg.margin,
                                  self.max_roi)
            self.gated = True
        elif moments.count:
            self.window = _square(_round_div(moments.sum_x, moments.count),
                                  _round_div(moments.sum_y, moments.count),
                                  moments.xmax - moments.xmin + 1, cfg.margin, self.max_roi)
            self.gated = False
        else:
            self.window, self.gated = Window(0, 0, 0, 0), False

        record = Record(self.frame, int(status), int(flags), moments, stored, passes, silhouette,
                        detected, x, y, wing, prediction)
        self.frame += 1
        return record


def run(frames, config=Config(), max_roi=MAX_ROI):
    """Records of a whole frame sequence."""
    system = System(config, max_roi)
    return [system.step(frame) for frame in frames]
