"""Make the frozen vectors of ``tests/test_vectors_golden.py``: ``python tests/data/make_vectors.py``.

The golden model is tested against its twins (the gateware) and against oracles per operator;
these vectors pin what neither can: the Kalman block's rounding, the system's control rules and
the device's bytes, for fixed inputs, as the documents define them. They are computed here by
an independent model written from the documents, and then frozen: the tests compare the golden
model (and the gateware) with the files, never with this script.

**This script must never import or call the golden model** (nothing from ``lanner``): a vector
derived from the model it checks cannot fail. What it computes:

* ``kalman_vectors.json``: the tracker of ``docs/kalman.md`` on four measurement sequences
  (scenario tracks with dropouts and a lost track, random jumps with random parameters, words
  driven into saturation). The equations are those of the float reference, evaluated exactly
  (``fractions.Fraction``) and rounded to each documented format as the page says: every product
  ``a·b / 2^s`` rounded half up, the reciprocal ``(2³² − 1) // S`` truncated, every result
  clamped to its word with the axis's flag, a variance below zero floored silently.
* ``system_vectors.npz``: three frame sequences (gray and colour frames, horizons, a lost and
  reacquired track, clutter) and their records under ``docs/system.md``'s rules, every operator
  from its oracle library: OpenCV's colour conversion, adaptive threshold, connected components,
  moments and closing; the recall wave as ``golden/recall.py``'s docstring and
  ``docs/kernels.md`` define it, pixel by pixel in raster order; the contrast-weighted centroid
  as ``golden/weighted.py``'s docstring and ``docs/system.md`` step 8 define it, in exact
  fractions.
* ``device_vectors.npz``: a host byte stream (a configuration, an INFO, gray and colour frames,
  a corrupted frame, stray bytes, a packet of another protocol version, a reset) for the default
  build and the device's answer, encoded from ``docs/protocol.md``'s tables (protocol version 5)
  with Python's ``struct`` and ``binascii.crc_hqx``.

Rerun it only when a document's semantics change on purpose, and say so in the commit.
"""

import binascii
import json
import math
import struct
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent

# --- Kalman tracker (docs/kalman.md) ----------------------------------------------------------

F_POS, F_COV, F_GAIN = 16, 8, 24
WORD = (-(1 << 31), (1 << 31) - 1)
P_MAX = (1 << 24) - 1
DEFAULT_KALMAN = {"q": 128, "q_wing": 13, "r": 64, "r_wing": 256, "v_var": 25600, "miss_limit": 5}


def rounded(product, shift):
    """``product / 2^shift`` rounded half up, exactly."""
    return math.floor(Fraction(product, 1 << shift) + Fraction(1, 2))


class Tracker:
    """Three constant-velocity axes (x, y, wingspan), raw fixed point."""

    def __init__(self, q, q_wing, r, r_wing, v_var, miss_limit):
        # r = 0 counts as 1 LSB.
        self.noise = [(q, max(r, 1)), (q, max(r, 1)), (q_wing, max(r_wing, 1))]
        self.v_var, self.miss_limit = v_var, miss_limit
        self.axes = None            # [p, v, P00, P01, P11] per axis while a track exists
        self.misses = 0

    def step(self, z):
        """One frame: ``z`` (x, y, wing) raw or None; the prediction as 9 ints."""
        flagged = [False] * 3

        def word(n, value):
            if not WORD[0] <= value <= WORD[1]:
                flagged[n] = True
            return min(max(value, WORD[0]), WORD[1])

        def variance(n, value):
            if value < 0:
                return 0                # one LSB below zero from rounding: floored, no flag
            if value > P_MAX:
                flagged[n] = True
            return min(value, P_MAX)

        if z is not None:
            status, self.misses = 1, 0
            if self.axes is None:
                self.axes = [[zn, 0, r, 0, self.v_var] for zn, (_, r) in zip(z, self.noise)]
            else:
                for n, (axis, zn) in enumerate(zip(self.axes, z)):
                    p, v, p00, p01, p11 = axis
                    inv = ((1 << 32) - 1) // (p00 + self.noise[n][1])
                    k0 = word(n, rounded(p00 * inv, 8))
                    k1 = word(n, rounded(p01 * inv, 8))
                    e = word(n, zn - p)
                    axis[:] = [word(n, p + rounded(k0 * e, 24)), word(n, v + rounded(k1 * e, 24)),
                               variance(n, p00 - rounded(k0 * p00, 24)),
                               word(n, p01 - rounded(k0 * p01, 24)),
                               variance(n, p11 - rounded(k1 * p01, 24))]
        elif self.axes is not None:
            self.misses = min(self.misses + 1, 255)
            status = 3 if self.misses > self.miss_limit else 2
            if status == 3:
                self.axes = None
        else:
            status = 0
        if self.axes is not None:
            for n, axis in enumerate(self.axes):
                p, v, p00, p01, p11 = axis
                q = self.noise[n][0]
                axis[:] = [word(n, p + v), v, variance(n, p00 + 2 * p01 + p11 + rounded(q, 2)),
                           word(n, p01 + p11 + rounded(q, 1)), variance(n, p11 + q)]
        if status == 3:
            self.misses = 0
        axes = self.axes or [[0] * 5] * 3
        return ([a[0] for a in axes] + [a[2] for a in axes]
                + [status, self.misses, sum(f << n for n, f in enumerate(flagged))])


def kalman_sequences(rng):
    """(name, params, steps) of the four Kalman sequences."""
    def raw(value):
        return math.floor(value * (1 << F_POS) + 0.5)

    t = np.arange(70)
    approach = [None if n in (20, 21, 22, 40) else
                (raw(300 + 3 * n + rng.normal(0, 0.4)), raw(200 - 0.5 * n + rng.normal(0, 0.4)),
                 raw(2 + 0.4 * n + rng.normal(0, 0.4))) for n in t]
    lost = ([None] + [(raw(50.25 * n), raw(1000 - 7.5 * n), raw(6 + rng.normal(0, 0.5)))
                      for n in range(12)]
            + [None] * 6 + [(raw(80.5), raw(40.75), raw(3.0))] * 3 + [None] * 3)
    random_params = {"q": int(rng.integers(0, 1 << 12)), "q_wing": int(rng.integers(0, 1 << 10)),
                     "r": 0, "r_wing": int(rng.integers(0, 1 << 12)),
                     "v_var": int(rng.integers(0, 1 << 20)), "miss_limit": 2}
    jumps = [None if rng.random() < 0.2 else
             tuple(int(v) for v in rng.integers(-(1 << 28), 1 << 28, 3)) for _ in range(80)]
    top = (1 << 31) - 1
    extreme_params = {"q": P_MAX, "q_wing": P_MAX, "r": P_MAX, "r_wing": 1, "v_var": P_MAX,
                      "miss_limit": 3}
    extremes = [None if n % 11 == 10 else
                ((1 if (n // 3) % 2 else -1) * top, (-1 if (n // 3) % 2 else 1) * top,
                 int(rng.integers(-top, top))) for n in range(40)]
    return [("approach with dropouts", DEFAULT_KALMAN, approach),
            ("lost and restarted", dict(DEFAULT_KALMAN, miss_limit=4), lost),
            ("random jumps, r = 0", random_params, jumps),
            ("saturation", extreme_params, extremes)]


# --- Per-frame system (docs/system.md) --------------------------------------------------------

DEFAULT_CONFIG = {"k_g": 15, "c_g": 255, "polarity": 3, "c_l": 4, "polarity_l": 3, "k_r": 7,
                  "c_r": 8, "weighted": 1, "margin": 20, "growth": 8,
                  "max_passes": 32, "blob_max": 96, "blob_min": 3, "sky_margin": 8,
                  "sky_step": 5, "confirm_n": 3, "confirm_m": 4, "kalman": DEFAULT_KALMAN}
EMPTY = (0,) * 7


def threshold(gray, k, c, polarity):
    """OpenCV's mean adaptive threshold: dark (1), bright (2, on 255 - p) or both (3)."""
    def dark(image):
        return cv2.adaptiveThreshold(image, 255, cv2.ADAPTIVE_THRESH_MEAN_C,
                                     cv2.THRESH_BINARY_INV, k, c) > 0
    out = np.zeros(gray.shape, bool)
    if polarity & 1:
        out |= dark(gray)
    if polarity & 2:
        out |= dark(255 - gray)
    return out


def local_contrast(gray, c_l, polarity, s=3, d=3):
    """docs/kernels.md's local contrast: the s×s cell sums around each pixel of the image with
    its border replicated, the centre's C and the four opposite pairs' sums V at distance d;
    bright where every V <= 2C - c_l·s², dark where every V >= 2C + c_l·s² (OpenCV's
    unnormalised box filter on the padded image for the cell sums). Also each pixel's score:
    the larger of the polarity's 2C - max V and min V - 2C, and 0, divided by 8, floored and
    cut at 255."""
    r = d + s // 2
    padded = cv2.copyMakeBorder(gray, r, r, r, r, cv2.BORDER_REPLICATE).astype(np.float64)
    sums = cv2.filter2D(padded, -1, np.ones((s, s)), borderType=cv2.BORDER_CONSTANT)
    rows, cols = gray.shape

    def cell(oy, ox):
        return sums[r + oy:r + oy + rows, r + ox:r + ox + cols]

    twice = 2 * cell(0, 0)
    pairs = [cell(dy * d, dx * d) + cell(-dy * d, -dx * d)
             for dy, dx in ((0, 1), (1, 1), (1, 0), (1, -1))]
    out = np.zeros(gray.shape, bool)
    best = np.zeros(gray.shape)
    if polarity & 2:
        out |= np.all([v <= twice - c_l * s * s for v in pairs], axis=0)
        best = np.maximum(best, twice - np.max(pairs, axis=0))
    if polarity & 1:
        out |= np.all([v >= twice + c_l * s * s for v in pairs], axis=0)
        best = np.maximum(best, np.min(pairs, axis=0) - twice)
    return out, np.minimum(np.floor(best / 8), 255)


def moments(binary):
    """(count, Σx, Σy, xmin, xmax, ymin, ymax) from OpenCV's moments and bounding box."""
    image = binary.astype(np.uint8)
    m = cv2.moments(image, binaryImage=True)
    if not m["m00"]:
        return EMPTY
    x, y, w, h = cv2.boundingRect(image)
    return (int(m["m00"]), int(m["m10"]), int(m["m01"]), x, x + w - 1, y, y + h - 1)


def inside(shape, x, y, w, h):
    rows, cols = np.indices(shape)
    return (cols >= x) & (cols < x + w) & (rows >= y) & (rows < y + h)


def select(binary, blob_max, blob_min, score=None):
    """The candidate: the highest peak score (with ``score``), then largest, then higher, then
    more-left, then the rest of the moments."""
    n, labels = cv2.connectedComponents(binary.astype(np.uint8), connectivity=8)
    candidates = [(score[labels == i].max() if score is not None else 0, moments(labels == i))
                  for i in range(1, n)]
    fitting = [(p, m) for p, m in candidates
               if m[0] >= blob_min and m[4] - m[3] < blob_max and m[6] - m[5] < blob_max]
    best = max(fitting, key=lambda c: (c[0], c[1][0], -c[1][5], -c[1][3], -c[1][6], -c[1][4],
                                       -c[1][2], -c[1][1]), default=None)
    return best and best[1]


def recall(marker, mask, max_passes):
    """The propagation wave, in place, pixel by pixel: (image, passes, converged)."""
    state = marker & mask
    rows, cols = state.shape
    for passes in range(1, max_passes + 1):
        forward = passes % 2 == 1
        order = [(i, j) for i in range(rows) for j in range(cols)]
        step = 1 if forward else -1
        changed = False
        for i, j in (order if forward else order[::-1]):
            if state[i, j] or not mask[i, j]:
                continue
            # Already visited neighbours: left, upper-left, up, upper-right (mirrored backward).
            for di, dj in ((0, -1), (-1, -1), (-1, 0), (-1, 1)):
                a, b = i + step * di, j + step * dj
                if 0 <= a < rows and 0 <= b < cols and state[a, b]:
                    state[i, j] = changed = True
                    break
        if not changed and passes > 1:
            return state, passes, True
    return state, max_passes, False


def round_div(numerator, denominator):
    return math.floor(Fraction(numerator, denominator) + Fraction(1, 2))


def weighted_sums(gray, marker, silhouette):
    """(Σw, Σw·x, Σw·y) of the silhouette in ROI coordinates: the background is the mean gray
    of the unmarked pixels rounded half up (0 when all are marked), each pixel weighs its gray's
    distance above it (bright) or below it (dark), cut at 0, and the polarity of the larger Σw
    counts alone, bright on a tie."""
    clear = gray[~marker].astype(int)
    level = round_div(int(clear.sum()), clear.size) if clear.size else 0
    ys, xs = np.nonzero(silhouette)
    values = gray[ys, xs].astype(int) - level
    sums = [(int(w.sum()), int((w * xs).sum()), int((w * ys).sum()))
            for w in (np.clip(values, 0, None), np.clip(-values, 0, None))]
    return max(sums, key=lambda s: s[0])       # max keeps the first (bright) on a tie


def window_around(cx, cy, wing, margin, max_roi):
    half = min(wing // 2 + margin, (max_roi - 1) // 2)
    return (cx - half, cy - half, 2 * half + 1, 2 * half + 1)


def clamp(window, shape, max_roi):
    """The stored ROI: the size cut to ``max_roi``, then intersected with the image."""
    x, y, w, h = window
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + min(w, max_roi), shape[1]), min(y + min(h, max_roi), shape[0])
    return (x0, y0, x1 - x0, y1 - y0) if x1 > x0 and y1 > y0 else (0, 0, 0, 0)


class System:
    def __init__(self, config, max_roi=128):
        self.cfg, self.max_roi = config, max_roi
        self.tracker = Tracker(**config["kalman"])
        self.frame, self.window, self.tracking = 0, (0, 0, 0, 0), False
        self.span = 0       # the predicted wingspan the ROI was centred with, px
        self.sky_estimate, self.history, self.confirmed = None, 0, False

    def step(self, image, horizon=None):
        cfg = self.cfg
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        height, width = gray.shape
        if horizon is not None:
            limit = horizon
        elif self.sky_estimate is not None:
            limit = self.sky_estimate
        else:       # no estimate yet: no sky rows with the estimate on, all rows without it
            limit = cfg["sky_margin"] if cfg["sky_step"] else height + cfg["sky_margin"]
        sky = min(max(limit - cfg["sky_margin"], 0), height)
        x, y, w, h = self.window
        if y + h > sky:
            h = max(min(h, sky - y), 0)
        gate = (x, y, w, h) if self.tracking else (0, 0, width, sky)
        b1 = threshold(gray, cfg["k_g"], cfg["c_g"], cfg["polarity"])
        score = None
        if cfg["polarity_l"]:
            marks, score = local_contrast(gray, cfg["c_l"], cfg["polarity_l"])
            b1 |= marks
        if cfg["sky_step"]:
            # The first row whose mean steps by more than sky_step against the row 8 above.
            sums = gray.astype(np.int64).sum(axis=1)
            rows = [r for r in range(8, height)
                    if abs(int(sums[r]) - int(sums[r - 8])) > cfg["sky_step"] * width]
            self.sky_estimate = rows[0] if rows else height
        in_gate = b1 & inside(b1.shape, *gate)
        global_moments = moments(in_gate)
        blob = select(in_gate, cfg["blob_max"], cfg["blob_min"], score)
        roi = clamp((x, y, w, h), gray.shape, self.max_roi)

        flags, passes, silhouette, weights = 0, 0, EMPTY, (0, 0, 0)
        if roi[2] and roi[3]:
            rx, ry, rw, rh = roi
            mask = threshold(gray[ry:ry + rh, rx:rx + rw], cfg["k_r"], cfg["c_r"], 3)
            mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE,
                                    np.ones((3, 3), np.uint8)) > 0
            marker = b1[ry:ry + rh, rx:rx + rw]
            image_roi, passes, converged = recall(marker.copy(), mask, cfg["max_passes"])
            silhouette = moments(image_roi)
            weights = weighted_sums(gray[ry:ry + rh, rx:rx + rw], marker, image_roi)
            flags |= 0 if converged else 1
        measured = silhouette[0] > 0
        # While a track exists, no wider than 2 max(span, growth) + growth either.
        largest = cfg["blob_max"]
        if self.tracking:
            largest = min(largest, 2 * max(self.span, cfg["growth"]) + cfg["growth"])
        if measured and max(silhouette[4] - silhouette[3],
                            silhouette[6] - silhouette[5]) >= largest:
            measured, flags = False, flags | 4
        z = None
        if measured:
            # The weighted centroid when chosen and Σw > 0, else the binary one.
            n, sum_x, sum_y = weights if cfg["weighted"] and weights[0] else silhouette[:3]
            z = ((roi[0] << F_POS) + round_div(sum_x << F_POS, n),
                 (roi[1] << F_POS) + round_div(sum_y << F_POS, n),
                 (silhouette[4] - silhouette[3] + 1) << F_POS)
        prediction = self.tracker.step(z)
        if prediction[8]:
            flags |= 2
        status = prediction[6]
        self.tracking = status in (1, 2)
        m, needed = cfg["confirm_m"], cfg["confirm_n"]
        self.history = (self.history << 1 | measured) & ((1 << m) - 1)
        self.confirmed = self.tracking and (self.confirmed or bin(self.history).count("1") >= needed)
        detected = measured and self.confirmed

        half = 1 << (F_POS - 1)
        if self.tracking:
            self.span = max((prediction[2] + half) >> F_POS, 0)
            self.window = window_around((prediction[0] + half) >> F_POS, (prediction[1] + half) >> F_POS,
                                        self.span, cfg["margin"], self.max_roi)
        elif blob is not None:
            self.window = window_around(round_div(blob[1], blob[0]), round_div(blob[2], blob[0]),
                                        blob[4] - blob[3] + 1, cfg["margin"], self.max_roi)
        else:
            self.window = (0, 0, 0, 0)
        record = [self.frame, status, flags, *global_moments, *(blob or EMPTY), sky, *roi, passes,
                  *silhouette, int(measured), int(detected), *(z if detected else (0, 0, 0)),
                  *prediction]
        self.frame += 1
        return record


def sky_frame(rng, shape, level=160):
    """A sky brightening downwards, with sparse speckle (it keeps the files small)."""
    image = level + np.arange(shape[0])[:, None] // 16 + np.zeros(shape, int)
    speckle = rng.random(shape) < 0.05
    image[speckle] += rng.integers(-3, 4, int(speckle.sum()))
    return image.astype(np.uint8)


def cross(image, x, y, value=90, half=4):
    """A cross, ``2·half + 1`` wide, with a tail pixel below its left end: not symmetric, so
    that its centroid has a fraction (and rounding it differs from truncating it)."""
    image[y, x - half:x + half + 1] = value
    image[y - 1:y + 2, x] = value
    image[y + 1, x - half] = value


def tint(gray, rng):
    """A colour frame whose channels differ (B brighter, R darker, each with its own ramp)."""
    b = np.clip(gray.astype(int) + 25 + np.arange(gray.shape[1]) // 8, 0, 255)
    r = np.clip(gray.astype(int) - 20 - np.arange(gray.shape[1]) // 16, 0, 255)
    return np.stack([b, gray, r], axis=-1).astype(np.uint8)


def system_sequences(rng):
    """(name, config, frames, horizons) of the three system sequences."""
    # 1. Default configuration: acquisition, confirmation, tracking, a short gap, colour frames,
    #    a block the tracked cross touches (its silhouette wider than the growth rule allows).
    frames, horizons = [], []
    for t in range(14):
        image = sky_frame(rng, (72, 320))
        if t not in (8, 9):
            cross(image, 30 + 5 * t, 30 + t // 2)
        if t == 6:
            image[27:39, 65:95] = 90
        frames.append(tint(image, rng) if t in (3, 11) else image)
        horizons.append(None)
    first = ("default configuration", DEFAULT_CONFIG, frames, horizons)

    # 2. A tighter configuration, with the global threshold's marks beside the contrast's: gate
    #    against a distractor, a horizon, ground found without it, a block the ROI grows into, a
    #    track lost and acquired again at the image's edge.
    config = dict(DEFAULT_CONFIG, c_g=20, margin=6, confirm_n=2, confirm_m=3, blob_max=12, max_passes=2,
                  kalman=dict(DEFAULT_KALMAN, miss_limit=2))
    frames, horizons = [], []
    for t in range(16):
        image = sky_frame(rng, (80, 128), 170)
        if t < 6:
            cross(image, 20 + 4 * t, 20, 70, half=2)
        if 3 <= t < 6:
            image[40:44, 60:64] = 60                      # a distractor outside the gate
        if t == 5:
            image[16:26, 38:52] = 80                      # a block beside the target
        if t >= 10:
            cross(image, 125 - (t - 10), 12 + t, 60, half=2)    # at the right edge
        if t >= 12:
            image[60:] = np.where(np.arange(128) % 3, 60, 200).astype(np.uint8)   # ground
        frames.append(tint(image, rng) if t % 4 == 1 else image)
        horizons.append(70 if t in (6, 7) else None)
    second = ("tight configuration", config, frames, horizons)

    # 3. The peak decides: a large soft blob (many marks, a low local-contrast score) beside a
    #    small sharp one (few marks, a high score); by size the soft one would be acquired. The
    #    host sends the horizon (the soft blob's rows would step the row sums).
    frames = []
    for t in range(8):
        image = sky_frame(rng, (64, 96))
        image[10:24, 50 + t:64 + t] = 130
        image[40:43, 20 + t:23 + t] = 100
        frames.append(image)
    return [first, second, ("the peak decides", DEFAULT_CONFIG, frames, [60] * len(frames))]


# --- Device on its byte streams (docs/protocol.md) --------------------------------------------

HEADER = struct.Struct("<4sBBHHHhIH")
CONFIG = struct.Struct("<BhBBBBhBBBBBHBBBBIIIIIB")
MOMENTS = "IQQHHHH"
RESULT = struct.Struct("<IBB" + MOMENTS + MOMENTS + "H" + "HHHH" + "B" + MOMENTS + "BB" + "iii"
                       + "iiiIIIBBB")
NO_HORIZON = -32768
VERSION = 5
#: The default build (docs/protocol.md): frames to 2304 x 2304, ROI 128, window 15, the local
#: contrast, the weighted centroid; INFO's sizes.
BUILD = struct.pack("<HHHBBB", 2304, 2304, 128, 15, 3, 1)


def crc16(data):
    """CRC-16/CCITT-FALSE."""
    return binascii.crc_hqx(bytes(data), 0xFFFF)


def packet(kind, payload, seq, width=0, height=0, horizon=NO_HORIZON, pixel_format=0,
           version=VERSION):
    head = HEADER.pack(b"LNR" + bytes([version]), kind, pixel_format, seq, width, height, horizon,
                       len(payload), 0)[:-2]
    return (head + struct.pack("<H", crc16(head)) + payload + b"END\x00"
            + struct.pack("<H", crc16(payload)))


def frame_packet(image, seq, horizon=None):
    return packet(2, image.tobytes(), seq, image.shape[1], image.shape[0],
                  NO_HORIZON if horizon is None else horizon, 1 if image.ndim == 3 else 0)


def config_payload(config):
    k = config["kalman"]
    return CONFIG.pack(*(config[name] for name in (
        "k_g", "c_g", "polarity", "c_l", "polarity_l", "k_r", "c_r", "weighted", "margin",
        "growth", "max_passes", "blob_max", "blob_min", "sky_margin", "sky_step", "confirm_n",
        "confirm_m")),
        *(k[name] for name in ("q", "q_wing", "r", "r_wing", "v_var", "miss_limit")))


def record(magic, seq, payload=b""):
    body = struct.pack("<4sHH", magic, seq, len(payload)) + payload
    return body + struct.pack("<H", crc16(body))


def device_vectors(sequence):
    """The host stream and the device's answer, built packet by packet."""
    _, config, frames, horizons = sequence
    # The binary centroid here, the weighted one in the system vectors: both ways on the wire.
    config = dict(config, k_g=11, c_g=16, c_r=6, c_l=12, polarity_l=1, weighted=0)
    stream, answer = bytearray(), bytearray()
    system = System(config)

    def send_frame(n, seq):
        nonlocal stream
        stream += frame_packet(frames[n], seq, horizons[n])
        answer.extend(record(b"LNRR", seq, RESULT.pack(*system.step(frames[n], horizons[n]))))

    stream += packet(1, config_payload(config), 0)
    answer += record(b"LNRA", 0)
    for seq, n in enumerate(range(4), start=1):
        send_frame(n, seq)
    # INFO changes nothing and answers with the build's default configuration, not the one in
    # use: the version, the build's sizes, Config()'s defaults (windows within 15).
    stream += packet(4, b"", 5)
    answer += record(b"LNRI", 5, bytes([VERSION]) + BUILD + config_payload(DEFAULT_CONFIG))
    for seq, n in enumerate(range(4, 8), start=6):
        send_frame(n, seq)
    bad = bytearray(frame_packet(frames[8], 10))
    bad[HEADER.size + 40] ^= 0x01                       # one pixel: the payload CRC fails
    stream += bad
    answer += record(b"LNRX", 10, struct.pack("<BI", 7, 0))    # bad trailer: no trace
    # The hunt restarts at the trailer, so its 6 bytes and 5 stray ones are skipped, reported
    # once (resync, detail: bytes skipped) when the next magic is found.
    stream += b"\x00\x01\x02\x03\x04"
    answer += record(b"LNRX", 0xFFFF, struct.pack("<BI", 1, 6 + 5))
    send_frame(9, 11)
    # A reset of version 1: bad_version (detail: the device's version) for its magic, then the
    # rest of the packet (16 header, 6 trailer bytes) skipped as garbage, one resync.
    stream += packet(3, b"", 12, version=1)
    answer += record(b"LNRX", 0xFFFF, struct.pack("<BI", 9, VERSION))
    answer += record(b"LNRX", 0xFFFF, struct.pack("<BI", 1, 16 + 6))
    send_frame(10, 13)
    stream += packet(3, b"", 14)                        # reset: frame counter 0, no track
    answer += record(b"LNRA", 14)
    system = System(config)
    for seq, n in enumerate(range(11, 14), start=15):
        send_frame(n, seq)
    return bytes(stream), bytes(answer)


def main():
    rng = np.random.default_rng(20230)
    kalman = []
    for name, params, steps in kalman_sequences(rng):
        tracker = Tracker(**params)
        kalman.append({"name": name, "params": params,
                       "steps": [None if s is None else list(s) for s in steps],
                       "predictions": [tracker.step(s) for s in steps]})
    (HERE / "kalman_vectors.json").write_text(json.dumps(kalman, indent=0) + "\n")

    arrays, meta = {}, []
    sequences = system_sequences(rng)
    for n, (name, config, frames, horizons) in enumerate(sequences):
        system = System(config)
        records = [system.step(f, h) for f, h in zip(frames, horizons)]
        for m, frame in enumerate(frames):
            arrays[f"s{n}_f{m}"] = frame
        arrays[f"s{n}_records"] = np.array(records, np.int64)
        meta.append({"name": name, "config": config, "frames": len(frames), "horizons": horizons})
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez_compressed(HERE / "system_vectors.npz", **arrays)

    stream, answer = device_vectors(sequences[0])
    np.savez_compressed(HERE / "device_vectors.npz", stream=np.frombuffer(stream, np.uint8),
                        answer=np.frombuffer(answer, np.uint8))


if __name__ == "__main__":
    main()
