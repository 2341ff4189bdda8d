"""The mutants of the mutation check (``python tests/mutate.py``, ``docs/testbenches.md``).

Each mutant is one deliberate bug: in ``file``, the source text ``old`` (which must occur
exactly once, so that a refactoring that removes it fails loudly instead of the mutant passing
unapplied) becomes ``new``. ``tests`` are the default-run tests expected to catch it, as pytest
arguments (files, node ids, ``-k`` expressions): the check runs only them, with the default
run's options (so no slow test), since the whole default run per mutant would take hours on
two cores. A mutant in the gateware names
gateware tests only (Amaranth's simulator, the cocotb testbenches or the fast model).

:data:`EQUIVALENT` lists mutants that no test can catch because they do not change behaviour,
each with its proof; the check applies them too and reports that they survive.
"""

from typing import NamedTuple


class Mutant(NamedTuple):
    name: str
    file: str
    old: str
    new: str
    tests: tuple
    proof: str = ""


KALMAN_GOLDEN = ("tests/test_vectors_golden.py", "tests/test_kalman_golden.py")
SYSTEM_GOLDEN = ("tests/test_vectors_golden.py", "tests/test_system_golden.py",
                 "tests/test_top_golden.py")
NEAR_TIES = ("tests/test_threshold_amaranth.py", "-k", "near_ties")
FAST_GOLDEN = ("tests/test_fast_golden.py", "tests/test_vectors_golden.py")
BLOB_TIES = ("tests/test_blobs_amaranth.py", "-k", "tie_breaks")
CONTRAST_TIES = ("tests/test_contrast_amaranth.py", "-k", "near_ties")

MUTANTS = [
    # --- golden: Kalman rounding (issue #23: only the gateware twin caught these) -------------
    Mutant("kalman: velocity update truncates", "golden/kalman.py",
           "axis.v = keep(_word(axis.v + _round_shift(k1 * e, F_GAIN)))",
           "axis.v = keep(_word(axis.v + ((k1 * e) >> F_GAIN)))", KALMAN_GOLDEN),
    Mutant("kalman: covariance product K0·P01 truncates", "golden/kalman.py",
           "p01 = keep(_word(axis.p01 - _round_shift(k0 * axis.p01, F_GAIN)))",
           "p01 = keep(_word(axis.p01 - ((k0 * axis.p01) >> F_GAIN)))", KALMAN_GOLDEN),
    Mutant("kalman: gain K0 truncates", "golden/kalman.py",
           "k0 = keep(_word(_round_shift(axis.p00 * inv, F_COV)))",
           "k0 = keep(_word((axis.p00 * inv) >> F_COV))", KALMAN_GOLDEN),
    Mutant("kalman: reciprocal 2³²/S instead of (2³² − 1)/S", "golden/kalman.py",
           "inv = ((1 << WORD) - 1) // s", "inv = (1 << WORD) // s", KALMAN_GOLDEN),
    Mutant("kalman: q/4 truncates in the prediction", "golden/kalman.py",
           "axis.p11 + _round_shift(q, 2)", "axis.p11 + (q >> 2)", KALMAN_GOLDEN),
    Mutant("kalman: lost after miss_limit misses, not more", "golden/kalman.py",
           "255)\n            if self.misses > self.params.miss_limit:",
           "255)\n            if self.misses >= self.params.miss_limit:", KALMAN_GOLDEN),
    Mutant("kalman: a variance floored at 0 raises the flag", "golden/kalman.py",
           "    if value < 0:\n        return 0, False",
           "    if value < 0:\n        return 0, True",
           KALMAN_GOLDEN),
    # --- golden: operators ---------------------------------------------------------------------
    Mutant("threshold: dark compare one step off (p + c + 1)", "golden/threshold.py",
           "return 2 * k2 * (p + c) <= 2 * s + k2", "return 2 * k2 * (p + c + 1) <= 2 * s + k2",
           ("tests/test_golden.py",)),
    Mutant("threshold: mean rounded down, not half up", "golden/threshold.py",
           "return 2 * k2 * (p + c) <= 2 * s + k2", "return 2 * k2 * (p + c) <= 2 * s",
           ("tests/test_golden.py",)),
    Mutant("gray: R and B weights swapped", "golden/gray.py",
           "y = (WEIGHT_R * r + WEIGHT_G * g + WEIGHT_B * b",
           "y = (WEIGHT_R * b + WEIGHT_G * g + WEIGHT_B * r",
           ("tests/test_golden.py", "tests/test_system_golden.py")),
    Mutant("erosion: pixels outside count as 0", "golden/morph.py",
           "return _neighbourhood(image, True, np.logical_and)",
           "return _neighbourhood(image, False, np.logical_and)", ("tests/test_golden.py",)),
    Mutant("recall: 4-connected (no diagonal from the row above)", "golden/recall.py",
           "seed = mask[i] & (state[i] | above[:-2] | above[1:-1] | above[2:])",
           "seed = mask[i] & (state[i] | above[1:-1])", ("tests/test_golden.py",)),
    Mutant("centroid gate: one row too many", "golden/centroid.py",
           "return slice(max(gy, 0), max(gy + gh, 0)), slice(max(gx, 0), max(gx + gw, 0))",
           "return slice(max(gy, 0), max(gy + gh + 1, 0)), slice(max(gx, 0), max(gx + gw, 0))",
           ("tests/test_golden.py",)),
    Mutant("contrast: a bright score of exactly c_l·s² is no mark", "golden/contrast.py",
           "out |= np.logical_and.reduce([v <= twice - margin for v in pairs])",
           "out |= np.logical_and.reduce([v < twice - margin for v in pairs])",
           ("tests/test_contrast_golden.py",)),
    Mutant("contrast: 2C read as the centre plus its east neighbour", "golden/contrast.py",
           "twice, margin = 2 * cells[0, 0], _margin(c_l, s)",
           "twice, margin = cells[0, 0] + cells[0, d], _margin(c_l, s)",
           ("tests/test_contrast_golden.py",)),
    # --- golden: the fast twins the system runs (docs/system.md, Speed) -------------------------
    Mutant("fast contrast: a score of exactly c_l·s² is no mark", "golden/contrast.py",
           "np.greater_equal(value, margin, out=out[top:top + n])",
           "np.greater(value, margin, out=out[top:top + n])", FAST_GOLDEN),
    Mutant("fast contrast and threshold: a strip's halo one row short at the top",
           "golden/_strips.py", "max(top - halo, 0)", "max(top - halo + 1, 0)", FAST_GOLDEN),
    Mutant("fast threshold: a difference of exactly c is no mark", "golden/threshold.py",
           "(np.greater_equal, c) if c >= 1", "(np.greater, c) if c >= 1", FAST_GOLDEN),
    Mutant("fast gray: R and B weights swapped", "golden/gray.py",
           "cv2.cvtColor(_check_bgr(bgr), cv2.COLOR_BGR2GRAY)",
           "cv2.cvtColor(_check_bgr(bgr), cv2.COLOR_RGB2GRAY)", FAST_GOLDEN),
    Mutant("fast blob select: xmin tie-break reversed", "golden/blobs.py",
           "-c.xmax, -c.ymax, -c.xmin, -c.ymin,", "-c.xmax, -c.ymax, c.xmin, -c.ymin,",
           FAST_GOLDEN),
    Mutant("fast blob select: ymin tie-break reversed", "golden/blobs.py",
           "-c.xmax, -c.ymax, -c.xmin, -c.ymin,", "-c.xmax, -c.ymax, -c.xmin, c.ymin,",
           FAST_GOLDEN),
    # --- golden: blob selection's tie-break key, field by field --------------------------------
    Mutant("blob select: count tie-break reversed (smallest first)", "golden/blobs.py",
           "return (peak, m.count, -m.ymin, -m.xmin,", "return (peak, -m.count, -m.ymin, -m.xmin,",
           ("tests/test_blobs_golden.py",)),
    Mutant("blob select: ymin tie-break reversed", "golden/blobs.py",
           "return (peak, m.count, -m.ymin, -m.xmin,", "return (peak, m.count, m.ymin, -m.xmin,",
           ("tests/test_blobs_golden.py",)),
    Mutant("blob select: xmin tie-break reversed", "golden/blobs.py",
           "return (peak, m.count, -m.ymin, -m.xmin,", "return (peak, m.count, -m.ymin, m.xmin,",
           ("tests/test_blobs_golden.py",)),
    Mutant("blob select: ymax tie-break reversed", "golden/blobs.py",
           "-m.ymax, -m.xmax, -m.sum_y, -m.sum_x)", "m.ymax, -m.xmax, -m.sum_y, -m.sum_x)",
           ("tests/test_blobs_golden.py",)),
    Mutant("blob select: blob_min pixels are too few", "golden/blobs.py",
           "if (m := _moments(c)).count >= min_count", "if (m := _moments(c)).count > min_count", ("tests/test_blobs_golden.py",
                                                                  *SYSTEM_GOLDEN)),
    Mutant("blob select: the peak ignored (largest first)", "golden/blobs.py",
           "return (peak, m.count, -m.ymin,", "return (0, m.count, -m.ymin,",
           ("tests/test_blobs_golden.py", *SYSTEM_GOLDEN)),
    Mutant("fast blob select: the peak ignored", "golden/blobs.py",
           "c.count, c.peak))[-1]]", "c.count))[-1]]", FAST_GOLDEN),
    Mutant("blobs: a run's peak misses its last pixel", "golden/blobs.py",
           "int(score[y, start:stop].max())", "int(score[y, start:max(stop - 1, start + 1)].max())",
           ("tests/test_blobs_golden.py",)),
    Mutant("score: the shift one bit short", "golden/contrast.py",
           "SCORE_SHIFT = 3", "SCORE_SHIFT = 2", ("tests/test_contrast_golden.py",
                                                  "tests/test_vectors_golden.py")),
    Mutant("sky limit: a row needs more than width / density pixels", "golden/blobs.py",
           "axis=1) >= max(image.shape[1] // density, 1))",
           "axis=1) > max(image.shape[1] // density, 1))", ("tests/test_blobs_golden.py",)),
    # --- golden: the per-frame system's rules ----------------------------------------------------
    Mutant("config: confirm_n default 2 instead of 3", "golden/system.py",
           "confirm_n: int = 3", "confirm_n: int = 2", ("tests/test_defaults.py",)),
    Mutant("config: margin default 16 instead of 20", "golden/system.py",
           "margin: int = 20", "margin: int = 16", ("tests/test_defaults.py",)),
    Mutant("boards: the Cynthion starts with k_r 5", "bitstream/boards.py",
           "config=Config(k_g=7, k_r=7, polarity_l", "config=Config(k_g=7, k_r=5, polarity_l",
           ("tests/test_defaults.py",)),
    Mutant("system: colour frames converted with R and B swapped", "golden/system.py",
           "image = stages.gray(image)", "image = stages.gray(image[..., ::-1])", SYSTEM_GOLDEN),
    Mutant("system: centroid measurement truncated, not rounded", "golden/system.py",
           "x = (stored.x << F_POS) + _round_div(silhouette.sum_x << F_POS, n)",
           "x = (stored.x << F_POS) + (silhouette.sum_x << F_POS) // n", SYSTEM_GOLDEN),
    Mutant("system: ROI one pixel larger on each side", "golden/system.py",
           "half = min(wing_px // 2 + margin, (max_roi - 1) // 2)",
           "half = min(wing_px // 2 + margin + 1, (max_roi - 1) // 2)", SYSTEM_GOLDEN),
    Mutant("system: sky limit one row lower", "golden/system.py",
           "sky = min(max(limit - cfg.sky_margin, 0), height)",
           "sky = min(max(limit - cfg.sky_margin + 1, 0), height)", SYSTEM_GOLDEN),
    Mutant("system: a silhouette of side blob_max is no rejection", "golden/system.py",
           "silhouette.ymax - silhouette.ymin) >= cfg.blob_max:",
           "silhouette.ymax - silhouette.ymin) > cfg.blob_max:", SYSTEM_GOLDEN),
    Mutant("confirmation: needs more than confirm_n measurements", "golden/confirm.py",
           'bin(self.history).count("1") >= self.n)', 'bin(self.history).count("1") > self.n)',
           ("tests/test_confirm_golden.py", *SYSTEM_GOLDEN)),
    # --- golden: the device and its bytes --------------------------------------------------------
    Mutant("protocol: CRC-16 starts from 0", "golden/protocol.py",
           "def crc16(data, crc=0xFFFF):", "def crc16(data, crc=0x0000):",
           ("tests/test_top_golden.py",)),
    Mutant("protocol: record CRC skips the magic", "golden/protocol.py",
           'return body + struct.pack("<H", crc16(body))',
           'return body + struct.pack("<H", crc16(body[4:]))', ("tests/test_top_golden.py",)),
    Mutant("device: the ACK record dropped", "golden/top.py",
           "        out += record(RecordType.ACK, seq)", "        pass",
           ("tests/test_vectors_golden.py", "tests/test_top_golden.py")),
    Mutant("device: resync counts one byte too many", "golden/top.py",
           "self._error(out, Error.RESYNC, detail=self.skipped)",
           "self._error(out, Error.RESYNC, detail=self.skipped + 1)",
           ("tests/test_vectors_golden.py", "tests/test_top_golden.py")),
    Mutant("device: INFO reports the configuration in use, not the build's", "golden/top.py",
           "record(RecordType.INFO, seq, encode_info(self.build))",
           "record(RecordType.INFO, seq, encode_info(type(self.build)(**self.build.sizes(), "
           "config=self.config)))", ("tests/test_vectors_golden.py",)),
    Mutant("device: bad_version's detail the packet's version, not the device's",
           "golden/top.py", "self._error(out, Error.BAD_VERSION, detail=VERSION)",
           "self._error(out, Error.BAD_VERSION, detail=buf[3])", ("tests/test_vectors_golden.py",)),
    # --- golden: collision risk ----------------------------------------------------------------
    Mutant("risk: time to closest approach with its sign flipped", "golden/risk.py",
           "t = max(-float(p @ v) / speed2, 0.0)", "t = max(float(p @ v) / speed2, 0.0)",
           ("tests/test_sarse.py", "-k", "closest_approach")),
    # --- gateware --------------------------------------------------------------------------------
    Mutant("gateware blobs: xmin tie-break reversed", "rtl/blobs.py",
           "(a.xmin, b.xmin, False)", "(a.xmin, b.xmin, True)", BLOB_TIES),
    Mutant("gateware blobs: ymax tie-break reversed", "rtl/blobs.py",
           "(a.ymax, b.ymax, False)", "(a.ymax, b.ymax, True)", BLOB_TIES),
    Mutant("gateware blobs: the peak ignored", "rtl/blobs.py",
           "keys = [(*peaks, True)] if peaks else []", "keys = []",
           ("tests/test_blobs_amaranth.py", "-k", "scored")),
    Mutant("gateware blobs: a run's peak misses the pixel at a line's end", "rtl/blobs.py",
           "m.d.comb += event.peak.eq(Mux(pixel, peak_now, run_peak))",
           "m.d.comb += event.peak.eq(run_peak)",
           ("tests/test_blobs_amaranth.py", "-k", "scored")),
    Mutant("gateware contrast: a negative score not cut to 0", "rtl/contrast.py",
           "shifted = Mux(best[-1], 0, best[SCORE_SHIFT:])", "shifted = best[SCORE_SHIFT:]",
           ("tests/test_contrast_amaranth.py", "-k", "scored")),
    Mutant("gateware blobs: blob_min pixels are too few", "rtl/blobs.py",
           "candidate = ((completed.count >= limits.min_count)",
           "candidate = ((completed.count > limits.min_count)", ("tests/test_blobs_amaranth.py",)),
    Mutant("gateware blobs: a box one wider than max_side fits", "rtl/blobs.py",
           "& (completed.xmax - completed.xmin < limits.max_side)",
           "& (completed.xmax - completed.xmin <= limits.max_side)",
           ("tests/test_blobs_amaranth.py",)),
    Mutant("gateware blobs: gate one column too wide", "rtl/blobs.py",
           "& (x >= cur_gate.x) & (x < cur_gate.x + cur_gate.w))",
           "& (x >= cur_gate.x) & (x <= cur_gate.x + cur_gate.w))",
           ("tests/test_blobs_amaranth.py",)),
    Mutant("gateware sky limit: a row needs more than width / density pixels", "rtl/blobs.py",
           "dense = any_now & (scaled_now > width)", "dense = any_now & (scaled_now >= width)",
           ("tests/test_blobs_amaranth.py", "-k", "sky_limit")),
    Mutant("gateware threshold: dark compare one step off (p + c + 1)", "rtl/threshold.py",
           "terms.p.data[lane].dark.eq(p + self.c)", "terms.p.data[lane].dark.eq(p + self.c + 1)",
           NEAR_TIES),
    Mutant("gateware threshold: dark compare one step off (p + c - 1)", "rtl/threshold.py",
           "terms.p.data[lane].dark.eq(p + self.c)", "terms.p.data[lane].dark.eq(p + self.c - 1)",
           NEAR_TIES),
    Mutant("gateware threshold: bright compare one step off", "rtl/threshold.py",
           "terms.p.data[lane].bright.eq(255 - p + self.c)",
           "terms.p.data[lane].bright.eq(255 - p + self.c + 1)", NEAR_TIES),
    Mutant("gateware contrast: bright limit one step high", "rtl/contrast.py",
           "bright_limit = t.twice - margin", "bright_limit = t.twice - margin + 1",
           CONTRAST_TIES),
    Mutant("gateware contrast: dark compare strict", "rtl/contrast.py",
           "dark = Cat(*(t.pairs[k] >= dark_limit for k in range(4))).all()",
           "dark = Cat(*(t.pairs[k] > dark_limit for k in range(4))).all()", CONTRAST_TIES),
    Mutant("gateware contrast: a pair left out of the bright test", "rtl/contrast.py",
           "bright = Cat(*(t.pairs[k] <= bright_limit for k in range(4))).all()",
           "bright = Cat(*(t.pairs[k] <= bright_limit for k in range(3))).all()",
           ("tests/test_contrast_amaranth.py", "-k", "lanes1")),
    Mutant("gateware gray: R and B weights swapped", "rtl/gray.py",
           "total = WEIGHT_R * r + WEIGHT_G * g + WEIGHT_B * b",
           "total = WEIGHT_R * b + WEIGHT_G * g + WEIGHT_B * r",
           ("tests/test_protocol_amaranth.py", "-k", "decoder_follows")),
    Mutant("gateware kalman: every product truncated", "rtl/kalman.py",
           "total = base_value + ((Mux(subtract, ~halved, halved) + 1) >> 1)",
           "total = base_value + ((Mux(subtract, ~halved, halved) + 0) >> 1)",
           ("tests/test_kalman_amaranth.py::test_kalman_amaranth_frozen_vectors",)),
    Mutant("gateware recall: 4-connected (no up-left, up-right)", "rtl/recall.py",
           "(left & (x2 != 0)) | (up_left & (x2 != 0)) | up | up_right)",
           "(left & (x2 != 0)) | up)", ("tests/test_recall_amaranth.py",)),
    Mutant("gateware centroid: gate one column too wide", "rtl/centroid.py",
           "(x < cur_gate.x + cur_gate.w)", "(x <= cur_gate.x + cur_gate.w)",
           ("tests/test_centroid_amaranth.py",)),
    Mutant("gateware record encoder: CRC starts from 0", "rtl/protocol.py",
           "m.d.sync += [busy.eq(1), index.eq(0), crc.eq(0xFFFF)]",
           "m.d.sync += [busy.eq(1), index.eq(0), crc.eq(0)]",
           ("tests/test_protocol_amaranth.py", "-k", "encoder")),
    Mutant("gateware decoder: bad_version's detail one less", "rtl/protocol.py",
           "m.d.comb += error(Error.BAD_VERSION, detail=VERSION)",
           "m.d.comb += error(Error.BAD_VERSION, detail=VERSION - 1)",
           ("tests/test_protocol_amaranth.py", "-k", "decoder_follows")),
    Mutant("gateware top: confirmation needs more than confirm_n", "rtl/confirm.py",
           "new_confirmed = self.tracking & (confirmed | (ones >= self.n))",
           "new_confirmed = self.tracking & (confirmed | (ones > self.n))",
           ("tests/test_top_sim.py::test_frozen_device_vectors",)),
    Mutant("gateware confirmation: history one frame short", "rtl/confirm.py",
           "mask = (C(1, MAX_M + 1) << self.m) - 1",
           "mask = ((C(1, MAX_M + 1) << self.m) - 1) >> 1",
           ("tests/test_confirm_amaranth.py",)),
    # --- the test harness itself -----------------------------------------------------------------
    Mutant("Amaranth sink: stops at the expected count (surplus beats unseen)",
           "sim/amaranth_stream.py",
           "    if len(beats) == count:\n        ctx.set(stream.ready, 1)",
           "    if False:\n        ctx.set(stream.ready, 1)", ("tests/test_stream_amaranth.py",)),
]

TIE_PROOF = ("select's key reaches xmax (and sum_y, sum_x after it) only for two blobs with "
             "equal count, ymin, xmin and ymax. Two distinct blobs of one image with equal ymin "
             "and xmin are nested: each has a pixel in row ymin and one in column xmin, both "
             "connected inside the quadrant below and right of (xmin, ymin); the path of one "
             "between its two border pixels cuts off a corner that holds the other, so the inner "
             "one's rows and columns end strictly before the outer one's (ymax and xmax both "
             "smaller). Equal ymax never happens; test_blobs_golden.py checks the nesting on "
             "every 4×4 frame and on 3000 random 7×8 ones.")
COMPARE_PROOF = ("2k²·(p + c) is even and 2S + k² is odd (k odd), so they are never equal and "
                 "<= and < agree on every input.")

EQUIVALENT = [
    Mutant("blob select: xmax, sum_y, sum_x tie-breaks reversed", "golden/blobs.py",
           "-m.ymax, -m.xmax, -m.sum_y, -m.sum_x)", "-m.ymax, m.xmax, m.sum_y, m.sum_x)",
           ("tests/test_blobs_golden.py",), TIE_PROOF),
    Mutant("gateware blobs: xmax, sum_y, sum_x tie-breaks reversed", "rtl/blobs.py",
           "(a.xmax, b.xmax, False), (a.sum_y, b.sum_y, False),\n"
           "            (a.sum_x, b.sum_x, False)]",
           "(a.xmax, b.xmax, True), (a.sum_y, b.sum_y, True),\n"
           "            (a.sum_x, b.sum_x, True)]",
           BLOB_TIES, TIE_PROOF),
    Mutant("threshold: < instead of <= in the division-free compare", "golden/threshold.py",
           "return 2 * k2 * (p + c) <= 2 * s + k2", "return 2 * k2 * (p + c) < 2 * s + k2",
           ("tests/test_golden.py",), COMPARE_PROOF),
    Mutant("gateware threshold: < instead of <= in the dark compare", "rtl/threshold.py",
           "dark = (2 * k2) * t.dark <= t.dark_rhs", "dark = (2 * k2) * t.dark < t.dark_rhs",
           NEAR_TIES, COMPARE_PROOF),
]
