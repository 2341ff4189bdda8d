"""Fixed-point Kalman tracker block, the twin of :mod:`lanner.golden.kalman`.

One measurement (or a miss) in per frame, one prediction for the next frame out. The three axes
are processed one after the other by one datapath: a time-shared 33 × 33 signed multiplier
(operands registered, product registered: three cycles per product) and one restoring divider
for the reciprocal 1/S of each axis update (32 cycles). The arithmetic, rounding and saturation
are exactly those of the golden model, step for step.
"""

from amaranth.hdl import *
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.wiring import In, Out

from ..golden.kalman import F_COV, F_GAIN, P_MAX, WORD, Status

__all__ = ["KalmanFilter", "measurement_layout", "prediction_layout"]

measurement_layout = data.StructLayout({
    "x": signed(WORD), "y": signed(WORD), "wing": signed(WORD), "valid": 1,
})
prediction_layout = data.StructLayout({
    "x": signed(WORD), "y": signed(WORD), "wing": signed(WORD),
    "var_x": unsigned(24), "var_y": unsigned(24), "var_wing": unsigned(24),
    "status": unsigned(2), "misses": unsigned(8), "saturated": unsigned(3),
})

# Products of an axis update: (destination, operand a, operand b, shift), in order.
_PRODUCTS = [
    ("k0", "p00", "inv", F_COV), ("k1", "p01", "inv", F_COV),
    ("p", "k0", "e", F_GAIN), ("v", "k1", "e", F_GAIN),
    ("p00", "k0", "p00", F_GAIN), ("p01", "k0", "p01", F_GAIN), ("p11", "k1", "p01", F_GAIN),
]


class _State(enum.Enum, shape=3):
    WAIT = 0
    DIVIDE = 1
    MULTIPLY = 2
    PREDICT = 3
    OUTPUT = 4


def _clamp(value, low, high, flag_on_low=True):
    """``value`` clamped to [low, high], and whether it was clamped (as an overflow)."""
    clamped = Mux(value > high, high, Mux(value < low, low, value))
    flag = (value > high) | ((value < low) if flag_on_low else 0)
    return clamped, flag


def _word(value):
    return _clamp(value, -(1 << (WORD - 1)), (1 << (WORD - 1)) - 1)


def _variance(value):
    # A variance an LSB below 0 from rounding is floored silently; only overflow flags.
    return _clamp(value, 0, P_MAX, flag_on_low=False)


def _round_shift(value, shift):
    return (value + (1 << (shift - 1))) >> shift


class KalmanFilter(wiring.Component):
    """Constant-velocity tracker of image x, y and wingspan, bit-exact with
    :class:`lanner.golden.kalman.Kalman`.

    Members
    -------
    meas : ``In(stream.Signature(measurement_layout))``
        One per frame: x, y, wing (signed, 16 fraction bits) and ``valid`` (0: a miss).
    pred : ``Out(stream.Signature(prediction_layout))``
        One per measurement: the prediction for the next frame, variances P00 (8 fraction bits),
        :class:`~lanner.golden.kalman.Status`, misses in a row, and per-axis saturation flags.
    q, q_wing, r, r_wing, v_var : ``In(unsigned(24))``
        Noise parameters (8 fraction bits), as :class:`~lanner.golden.kalman.Params`.
    miss_limit : ``In(8)``
        Misses tolerated in a row before the track is lost.
    """

    def __init__(self):
        super().__init__({
            "meas": In(stream.Signature(measurement_layout)),
            "pred": Out(stream.Signature(prediction_layout)),
            "q": In(24), "q_wing": In(24), "r": In(24), "r_wing": In(24), "v_var": In(24),
            "miss_limit": In(8),
        })

    def elaborate(self, platform):
        m = Module()
        names = ("p", "v", "p00", "p01", "p11")
        regs = [{name: Signal(signed(WORD), name=f"{axis}_{name}") for name in names}
                for axis in ("x", "y", "wing")]
        z = Array(Signal(signed(WORD), name=f"z_{n}") for n in range(3))
        axis = Signal(range(3))
        state = Signal(_State)
        tracking = Signal()
        misses = Signal(8)
        status = Signal(2)
        saturated = Signal(3)

        # The current axis's registers, and its noise parameters (r of 0 counts as 1).
        cur = {name: Array(r[name] for r in regs)[axis] for name in names}
        q = Mux(axis == 2, self.q_wing, self.q)
        r_raw = Mux(axis == 2, self.r_wing, self.r)
        r = Mux(r_raw == 0, 1, r_raw)

        # Working values of an update.
        work = {name: Signal(signed(WORD), name=f"work_{name}") for name in ("k0", "k1", "e")}
        new = {name: Signal(signed(WORD), name=f"new_{name}") for name in names}

        # --- divider: inv = (2**32 - 1) // (P00 + r), one quotient bit per cycle ---------------
        divisor = Signal(26)
        remainder = Signal(27)
        quotient = Signal(WORD)
        bit = Signal(range(WORD + 1))

        # --- multiplier: operands, product, then the product's use ----------------------------
        mul_a = Signal(signed(WORD + 1))
        mul_b = Signal(signed(WORD + 1))
        product = Signal(signed(2 * WORD + 2))
        step = Signal(range(len(_PRODUCTS)))
        phase = Signal(2)       # 0 operands, 1 product, 2 use

        operand = {**cur, **work}

        # One adder and one clamp serve every product's use (phase 2), chosen by the step:
        # K = term; p, v += term; P01 -= term; P00, P11 -= term as variances.
        gains = Signal()                    # the steps of K, the products shifted by F_COV
        m.d.comb += gains.eq(step < 2)
        term = Mux(gains, _round_shift(product, F_COV), _round_shift(product, F_GAIN))
        base = Signal(signed(WORD))
        subtract = Signal()
        variance = Signal()
        with m.Switch(step):
            for n, (dest, _, _, _) in enumerate(_PRODUCTS):
                with m.Case(n):
                    m.d.comb += [base.eq(0 if dest in ("k0", "k1") else cur[dest]),
                                 subtract.eq(dest in ("p00", "p01", "p11")),
                                 variance.eq(dest in ("p00", "p11"))]
        total = Mux(subtract, base - term, base + term)
        high = Mux(variance, P_MAX, (1 << (WORD - 1)) - 1)
        low = Mux(variance, 0, -(1 << (WORD - 1)))
        result = Mux(total > high, high, Mux(total < low, low, total))
        over = (total > high) | ((total < low) & ~variance)
        settle = {**work, **new}
        m.d.comb += self.meas.ready.eq(state == _State.WAIT)
        m.d.comb += [self.pred.p.x.eq(regs[0]["p"]), self.pred.p.y.eq(regs[1]["p"]),
                     self.pred.p.wing.eq(regs[2]["p"]),
                     self.pred.p.var_x.eq(regs[0]["p00"]), self.pred.p.var_y.eq(regs[1]["p00"]),
                     self.pred.p.var_wing.eq(regs[2]["p00"]),
                     self.pred.p.status.eq(status), self.pred.p.misses.eq(misses),
                     self.pred.p.saturated.eq(saturated)]

        def flag(condition):
            with m.If(condition):
                m.d.sync += saturated.bit_select(axis, 1).eq(1)

        with m.Switch(state):
            with m.Case(_State.WAIT):
                with m.If(self.meas.valid):
                    meas = self.meas.p
                    m.d.sync += [z[0].eq(meas.x), z[1].eq(meas.y), z[2].eq(meas.wing),
                                 axis.eq(0), saturated.eq(0)]
                    with m.If(meas.valid):
                        m.d.sync += [status.eq(Status.TRACKING), misses.eq(0), tracking.eq(1)]
                        with m.If(tracking):
                            m.d.sync += state.eq(_State.DIVIDE)
                        with m.Else():
                            for n, (reg, value) in enumerate(zip(regs, (meas.x, meas.y, meas.wing))):
                                r_n = self.r_wing if n == 2 else self.r
                                m.d.sync += [reg["p"].eq(value), reg["v"].eq(0),
                                             reg["p00"].eq(Mux(r_n == 0, 1, r_n)), reg["p01"].eq(0),
                                             reg["p11"].eq(self.v_var)]
                            m.d.sync += state.eq(_State.PREDICT)
                    with m.Elif(tracking):
                        missed = Mux(misses == 255, 255, misses + 1)
                        with m.If(missed > self.miss_limit):
                            m.d.sync += [status.eq(Status.LOST), tracking.eq(0), misses.eq(0),
                                         state.eq(_State.OUTPUT)]
                            for reg in regs:
                                m.d.sync += [reg[name].eq(0) for name in names]
                        with m.Else():
                            m.d.sync += [status.eq(Status.COASTING), misses.eq(missed),
                                         state.eq(_State.PREDICT)]
                    with m.Else():
                        m.d.sync += [status.eq(Status.IDLE), state.eq(_State.OUTPUT)]
                    m.d.sync += [divisor.eq(0), bit.eq(WORD)]

            with m.Case(_State.DIVIDE):
                with m.If(bit == WORD):
                    # Start: S = P00 + r, and the innovation e = z - p.
                    e, e_flag = _word(z[axis] - cur["p"])
                    flag(e_flag)
                    m.d.sync += [divisor.eq(cur["p00"] + r), remainder.eq(0), quotient.eq(0),
                                 bit.eq(WORD - 1), work["e"].eq(e)]
                with m.Else():
                    trial = Cat(C(1, 1), remainder)   # the dividend's bits are all ones
                    fits = trial >= divisor
                    m.d.sync += [remainder.eq(Mux(fits, trial - divisor, trial)),
                                 quotient.eq(Cat(fits, quotient))]
                    with m.If(bit == 0):
                        m.d.sync += [state.eq(_State.MULTIPLY), step.eq(0), phase.eq(0)]
                    with m.Else():
                        m.d.sync += bit.eq(bit - 1)

            with m.Case(_State.MULTIPLY):
                with m.Switch(step):
                    for n, (dest, a, b, _) in enumerate(_PRODUCTS):
                        with m.Case(n):
                            src_a = operand[a]
                            src_b = quotient if b == "inv" else operand[b]   # 1/S, unsigned
                            with m.If(phase == 0):
                                m.d.sync += [mul_a.eq(src_a), mul_b.eq(src_b), phase.eq(1)]
                            with m.Elif(phase == 1):
                                # Only here: a simulator need not multiply every cycle.
                                m.d.sync += [product.eq(mul_a * mul_b), phase.eq(2)]
                            with m.Else():
                                m.d.sync += settle[dest].eq(result)
                                flag(over)
                                m.d.sync += phase.eq(0)
                                if n == len(_PRODUCTS) - 1:
                                    # All products of this axis done: commit its new state.
                                    for name in names:
                                        src = result if name == dest else new[name]
                                        for k, reg in enumerate(regs):
                                            with m.If(axis == k):
                                                m.d.sync += reg[name].eq(src)
                                    with m.If(axis == 2):
                                        m.d.sync += [state.eq(_State.PREDICT), axis.eq(0)]
                                    with m.Else():
                                        m.d.sync += [state.eq(_State.DIVIDE), bit.eq(WORD),
                                                     axis.eq(axis + 1)]
                                else:
                                    m.d.sync += step.eq(n + 1)

            with m.Case(_State.PREDICT):
                p, p_flag = _word(cur["p"] + cur["v"])
                p00, p00_flag = _variance(cur["p00"] + 2 * cur["p01"] + cur["p11"]
                                          + _round_shift(q, 2))
                p01, p01_flag = _word(cur["p01"] + cur["p11"] + _round_shift(q, 1))
                p11, p11_flag = _variance(cur["p11"] + q)
                flag(p_flag | p00_flag | p01_flag | p11_flag)
                for k, reg in enumerate(regs):
                    with m.If(axis == k):
                        m.d.sync += [reg["p"].eq(p), reg["p00"].eq(p00), reg["p01"].eq(p01),
                                     reg["p11"].eq(p11)]
                with m.If(axis == 2):
                    m.d.sync += state.eq(_State.OUTPUT)
                with m.Else():
                    m.d.sync += axis.eq(axis + 1)

            with m.Case(_State.OUTPUT):
                m.d.comb += self.pred.valid.eq(1)
                with m.If(self.pred.ready):
                    m.d.sync += state.eq(_State.WAIT)
        return m
