"""The per-frame system of ``docs/system.md``, in the gateware's exact integer arithmetic.

For every frame: global adaptive threshold, ORed with the local contrast → gate (sky rows while acquiring, the ROI while
tracking) → gated centroid and blob table, each blob with its peak local-contrast score → ROI capture (the window was fixed before the frame)
→ ROI segmentation with recall → measurement → integer Kalman step → confirmation → the next
frame's ROI and gate. :class:`System` emits one :class:`Record` per frame; the gateware top
(:mod:`lanner.rtl.top`) produces the same records, byte for byte, its per-frame controller
:class:`lanner.rtl.system.System` being this class's twin.

Choices this model fixes (``docs/system.md``):

* The measurement is the silhouette's centroid in image coordinates and its bounding-box width,
  in 16 fraction bits: ``x = (x0 << 16) + (Σx · 2¹⁶ + n/2) // n`` (rounded half up), or with
  ``weighted`` its contrast-weighted centroid (:mod:`~lanner.golden.weighted`: Σw·x and Σw in
  place of Σx and n) when its weights sum above 0. A silhouette wider or taller than
  ``blob_max`` is no measurement (it is clutter the ROI grew into), nor, while a track exists,
  one as wide or tall as twice the predicted wingspan (at least ``growth``) plus ``growth``: an
  aircraft's image grows by a few per cent a frame, a cloud's silhouette jumps.
* The sky limit: rows at or below ``limit - sky_margin`` are outside every gate and every ROI.
  ``limit`` is the horizon row the host computes from attitude data, or, without it, the first
  row of the previous frame whose gray sum steps against the row :data:`SKY_DISTANCE` above
  (:func:`~lanner.golden.blobs.sky_step_limit`); on the first frame without a horizon there are
  no sky rows (with ``sky_step`` 0, all rows).
* While a track exists (tracking or coasting) the ROI is centred on the prediction, of side
  ``wing + 2·margin + 1`` (predicted wingspan rounded to pixels), and the gate is the ROI. While
  acquiring, the ROI is centred on the previous frame's selected blob (among those that fit a
  ``blob_max`` square, of at least ``blob_min`` pixels: the one of the highest peak local-contrast
  score, then the largest; without the local contrast, the largest), of side
  ``blob width + 2·margin + 1``; no blob, no ROI. Sides are cut to the build's maximum ROI.
* A track is confirmed once ``confirm_n`` of the last ``confirm_m`` frames (this one included)
  had a measurement, and stays confirmed until it is lost. A frame is a detection when it has a
  measurement and its track is confirmed.
"""

import enum
from typing import Callable, NamedTuple

import numpy as np

from . import _check
from .blobs import fast_gated_candidate, fast_sky_step_limit, gated_candidate, sky_step_limit
from .centroid import EMPTY, Moments
from .confirm import Confirmation
from .contrast import contrast_and_score, fast_contrast_and_score
from .gray import fast_gray, gray
from .kalman import F_POS, Kalman, Params, Status as TrackStatus
from .recall import MAX_PASSES
from .roi import MAX_ROI, Window, capture
from .segment import fast_segment, segment
from .threshold import Polarity, adaptive_threshold, fast_adaptive_threshold
from .weighted import weighted_moments

#: The local-contrast stage's cells: 3×3 at distance 3 (``docs/system.md`` step 2).
CONTRAST_CELL, CONTRAST_DISTANCE = 3, 3
#: The sky limit compares a row's gray sum with the sum this many rows above (step 3).
SKY_DISTANCE = 8


class Stages(NamedTuple):
    """The pixel operators that :meth:`System.step` runs, one function per stage.

    Each stage has two implementations with the same signature and results equal bit for bit:
    its definition (in :data:`REFERENCE`), written as the gateware computes it and checked
    against an independent oracle, and its fast twin (in :data:`FAST`), whose docstring says
    why it is exact and which the tests check against the definition, operator by operator and
    record by record. :class:`System` runs :data:`FAST`. A new stage gets a member here, both
    implementations and both tests.

    Members
    -------
    gray : callable
        BGR image → gray image.
    threshold : callable
        (gray image, k, c, polarity) → binary image.
    sky_limit : callable
        (gray image, distance, step) → row.
    gate : callable
        (binary image, gate, max_side, min_count, score image or None) → (moments of the gated
        image, the selected blob's moments or None).
    segment : callable
        (gray ROI, binary ROI, k, c, max_passes) → :class:`~lanner.golden.segment.Segmentation`.
    contrast : callable
        (gray image, s, d, c_l, polarity) → (binary image, score image): the local-contrast
        marks (:mod:`~lanner.golden.contrast`), ORed into the global threshold's, and the
        scores whose peaks rank the blobs.
    """
    gray: Callable
    threshold: Callable
    sky_limit: Callable
    gate: Callable
    segment: Callable
    contrast: Callable


REFERENCE = Stages(gray, adaptive_threshold, sky_step_limit, gated_candidate, segment,
                   contrast_and_score)
FAST = Stages(fast_gray, fast_adaptive_threshold, fast_sky_step_limit, fast_gated_candidate,
              fast_segment, fast_contrast_and_score)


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
    REJECTED = 4         # the silhouette was too large (blob_max, growth): no measurement


class Config(NamedTuple):
    """Runtime parameters, sent by the host (defaults documented in ``docs/system.md``).

    Members
    -------
    k_g, c_g, polarity : global threshold window, offset and polarity; ``c_g`` 255 (the
        default) marks nothing, so that the local contrast's marks alone make b1.
    c_l, polarity_l : local-contrast threshold (half gray levels) and polarity, whose marks join
        the global threshold's (0: the stage off; a build without it takes only 0).
    k_r, c_r : ROI thresholds' window and offset (both polarities).
    weighted : 1: the measurement is the silhouette's contrast-weighted centroid, 0: its binary
        centroid (a build without the weights takes only 0).
    margin : ROI margin around the wingspan, px.
    growth : while a track exists, a silhouette as wide or tall as twice the predicted wingspan
        (at least this) plus this is no measurement, px (128 and more: only ``blob_max``).
    max_passes : recall pass cap.
    blob_max, blob_min : largest side of a candidate blob and of a silhouette, px; fewest pixels
        of a candidate blob.
    sky_margin : rows kept clear above the sky limit, px.
    sky_step : a row of the previous frame whose gray sum differs from the sum
        :data:`SKY_DISTANCE` rows above by more than ``sky_step`` gray levels a pixel is the sky
        limit when the host sends none; 0 disables it.
    confirm_n, confirm_m : a detection needs measurements in ``confirm_n`` of the last
        ``confirm_m`` frames.
    kalman : :class:`~lanner.golden.kalman.Params`.
    """
    k_g: int = 15
    c_g: int = 255
    polarity: Polarity = Polarity.BOTH
    c_l: int = 4
    polarity_l: Polarity = Polarity.BOTH
    k_r: int = 7
    c_r: int = 8
    weighted: int = 1
    margin: int = 20
    growth: int = 8
    max_passes: int = MAX_PASSES
    blob_max: int = 96
    blob_min: int = 3
    sky_margin: int = 8
    sky_step: int = 5
    confirm_n: int = 3
    confirm_m: int = 4
    kalman: Params = Params()


class Record(NamedTuple):
    """One frame's result."""
    frame: int
    status: int
    flags: int
    global_moments: Moments
    blob: Moments               # the selected blob (EMPTY when none)
    sky: int                    # rows 0 .. sky - 1 were inside the gates
    roi: Window
    passes: int
    silhouette: Moments
    measured: bool
    detected: bool
    x: int          # measurement, image px with F_POS fraction bits (0 when not detected)
    y: int
    wing: int
    prediction: tuple

    def as_json(self):
        """The results.jsonl fields of ``docs/system.md`` (Record), JSON-ready."""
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
            "measured": self.measured,
            "sky_rows": self.sky,
            "global": self.global_moments._asdict(),
            "blob": self.blob._asdict(),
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

    Members
    -------
    stages : Stages
        The pixel operators (class attribute, :data:`FAST`; a subclass with :data:`REFERENCE`
        runs the definitions, as the tests do).
    """

    stages = FAST

    def __init__(self, config=Config(), max_roi=MAX_ROI):
        self.config = config
        self.max_roi = _check.positive(max_roi, "max_roi")
        for name in ("blob_max", "blob_min", "confirm_m", "confirm_n"):
            _check.positive(getattr(config, name), name)
        for name in ("sky_margin", "sky_step"):
            _check.non_negative(getattr(config, name), name)
        if config.confirm_n > config.confirm_m:
            raise ValueError(f"confirm_n must be at most confirm_m ({config.confirm_m}), "
                             f"not {config.confirm_n}")
        self.kalman = Kalman(config.kalman)
        self.frame = 0
        self.window = Window(0, 0, 0, 0)   # no ROI before the first frame
        self.tracking = False
        self.span = 0                       # the predicted wingspan, px, while tracking
        self.sky_estimate = None            # from the previous frame
        self.confirmation = Confirmation(config.confirm_n, config.confirm_m)

    def step(self, image, horizon=None):
        """Process one frame; return its :class:`Record`.

        Parameters
        ----------
        image : numpy.ndarray
            2-D uint8 gray, or H×W×3 uint8 BGR.
        horizon : int, optional
            The horizon's image row from attitude data; without it the sky limit comes from the
            previous frame (``sky_step``).
        """
        stages = self.stages
        image = np.asarray(image)
        if image.ndim == 3:
            image = stages.gray(image)
        image = _check.gray_image(image)
        cfg = self.config
        height, width = image.shape
        if horizon is not None:
            limit = _check.integer(horizon, "horizon")
        elif self.sky_estimate is not None:
            limit = self.sky_estimate
        elif cfg.sky_step:
            # No estimate yet (the first frame): no sky rows, so that no ground clutter is
            # acquired before the limit is known.
            limit = cfg.sky_margin
        else:
            limit = height + cfg.sky_margin
        sky = min(max(limit - cfg.sky_margin, 0), height)
        window = self.window
        if window.y + window.h > sky:
            window = Window(window.x, window.y, window.w, max(min(window.h, sky - window.y), 0))
        gate = tuple(window) if self.tracking else (0, 0, width, sky)

        binary = stages.threshold(image, cfg.k_g, cfg.c_g, cfg.polarity)
        score = None
        if cfg.polarity_l:
            marks, score = stages.contrast(image, CONTRAST_CELL, CONTRAST_DISTANCE, cfg.c_l,
                                           cfg.polarity_l)
            binary |= marks
        if cfg.sky_step:
            self.sky_estimate = stages.sky_limit(image, SKY_DISTANCE, cfg.sky_step)
        moments, blob = stages.gate(binary, gate, cfg.blob_max, cfg.blob_min, score)
        gray_roi, stored = capture(image, window, self.max_roi)
        marker_roi, _ = capture(binary, window, self.max_roi)

        flags = Flags.NONE
        passes, silhouette = 0, EMPTY
        if stored.w and stored.h:
            seg = stages.segment(gray_roi, marker_roi, cfg.k_r, cfg.c_r, cfg.max_passes)
            passes, silhouette = seg.passes, seg.moments
            if not seg.converged:
                flags |= Flags.NOT_CONVERGED
        measured = silhouette.count > 0
        largest = cfg.blob_max
        if self.tracking:
            largest = min(largest, 2 * max(self.span, cfg.growth) + cfg.growth)
        if measured and max(silhouette.xmax - silhouette.xmin,
                            silhouette.ymax - silhouette.ymin) >= largest:
            measured = False
            flags |= Flags.REJECTED
        x = y = wing = 0
        if measured:
            n, sum_x, sum_y = silhouette.count, silhouette.sum_x, silhouette.sum_y
            if cfg.weighted:
                weights = weighted_moments(gray_roi, marker_roi, seg.silhouette)
                if weights.weight:
                    n, sum_x, sum_y = weights.weight, weights.sum_x, weights.sum_y
            x = (stored.x << F_POS) + _round_div(sum_x << F_POS, n)
            y = (stored.y << F_POS) + _round_div(sum_y << F_POS, n)
            wing = silhouette.width << F_POS
        prediction = self.kalman.step((x, y, wing) if measured else None)
        if prediction.saturated:
            flags |= Flags.SATURATED
        status = {TrackStatus.IDLE: Status.ACQUIRING, TrackStatus.TRACKING: Status.TRACKING,
                  TrackStatus.COASTING: Status.COASTING, TrackStatus.LOST: Status.LOST}[prediction.status]
        self.tracking = status in (Status.TRACKING, Status.COASTING)
        detected = self.confirmation.step(measured, self.tracking)

        # The next frame's ROI and gate, fixed now.
        half_px = 1 << (F_POS - 1)
        if self.tracking:
            self.span = max((prediction.wing + half_px) >> F_POS, 0)
            self.window = _square((prediction.x + half_px) >> F_POS, (prediction.y + half_px) >> F_POS,
                                  self.span, cfg.margin, self.max_roi)
        elif blob is not None:
            self.window = _square(_round_div(blob.sum_x, blob.count),
                                  _round_div(blob.sum_y, blob.count),
                                  blob.xmax - blob.xmin + 1, cfg.margin, self.max_roi)
        else:
            self.window = Window(0, 0, 0, 0)

        record = Record(self.frame, int(status), int(flags), moments, blob or EMPTY, sky, stored,
                        passes, silhouette, measured, detected, x if detected else 0,
                        y if detected else 0, wing if detected else 0, prediction)
        self.frame += 1
        return record


def run(frames, config=Config(), max_roi=MAX_ROI, horizons=None):
    """Records of a whole frame sequence (``horizons``: one horizon row or None per frame)."""
    system = System(config, max_roi)
    if horizons is None:
        return [system.step(frame) for frame in frames]
    return [system.step(frame, horizon) for frame, horizon in zip(frames, horizons, strict=True)]
