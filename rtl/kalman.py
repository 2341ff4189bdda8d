"""Fixed-point Kalman tracker block, the twin of :mod:`lanner.golden.kalman`.

One measurement (or a miss) in per frame, one prediction for the next frame out. The three axes
are processed one after the other by one datapath: a restoring divider for the reciprocal 1/S of
each axis update (32 cycles), and one step unit, ``dest = clamp(base ± round(a·b / 2**shift))``,
on a time-shared 33 × 33 signed multiplier (operands registered, product registered: three
cycles per step). Both the update and the prediction are lists of such steps; the prediction's
sums are products by constants (``a·2**(F_GAIN + j)`` rounded by F_GAIN is ``a·2**j``, or ``a``
rounded by ``-j`` bits), so one adder and one clamp serve every state change. The arithmetic,
rounding and saturation are exactly those of the golden model, step for step.
"""

from amaranth.hdl import *
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.wiring import In, Out

from ..golden.kalman import F_COV, F_GAIN, P_MAX, WORD, Status

P_BITS = 24                     # P_MAX = 2**P_BITS - 1

__all__ = ["KalmanFilter", "measurement_layout", "prediction_layout"]

measurement_layout = data.StructLayout({
    "x": signed(WORD), "y": signed(WORD), "wing": signed(WORD), "valid": 1,
})
prediction_layout = data.StructLayout({
    "x": signed(WORD), "y": signed(WORD), "wing": signed(WORD),
    "var_x": unsigned(24), "var_y": unsigned(24), "var_wing": unsigned(24),
    "status": unsigned(2), "misses": unsigned(8), "saturated": unsigned(3),
})

# The steps of an axis, run in order: (destination, base, operand a, operand b, shift, subtract).
# The destination is a state word (clamped as a word, or as a variance for P00 and P11), a gain,
# or the unclamped accumulator ``acc`` of a longer sum; a base of None is 0. The state is updated
# in place, so P11 goes before P01, whose old value it reads.
_ONE = 1 << F_GAIN                      # a·_ONE, rounded by F_GAIN, is a
_UPDATE = [
    ("k0", None, "p00", "inv", F_COV, False),
    ("k1", None, "p01", "inv", F_COV, False),
    ("p", "p", "k0", "e", F_GAIN, False),
    ("v", "v", "k1", "e", F_GAIN, False),
    ("p00", "p00", "k0", "p00", F_GAIN, True),
    ("p11", "p11", "k1", "p01", F_GAIN, True),
    ("p01", "p01", "k0", "p01", F_GAIN, True),
]
_PREDICT = [
    ("p", "p", "v", _ONE, F_GAIN, False),                 # p + v
    ("acc", "p00", "p01", 2 * _ONE, F_GAIN, False),       # P00 + 2·P01 + P11 + round(q/4)
    ("acc", "acc", "p11", _ONE, F_GAIN, False),
    ("p00", "acc", "q", _ONE >> 2, F_GAIN, False),
    ("acc", "p01", "p11", _ONE, F_GAIN, False),           # P01 + P11 + round(q/2)
    ("p01", "acc", "q", _ONE >> 1, F_GAIN, False),
    ("p11", "p11", "q", _ONE, F_GAIN, False),             # P11 + q
]
_STEPS = _UPDATE + _PREDICT


class _State(enum.Enum, shape=2):
    WAIT = 0
    DIVIDE = 1
    STEPS = 2
    OUTPUT = 3


def _outside(value, n):
    """Whether the signed ``value`` is above 2**n - 1, and whether below -2**n.

    Read from its top bits: a comparator against a constant would be a carry chain (LUTs).
    """
    value = Value.cast(value)
    assert value.shape().signed and len(value) > n + 1
    sign, upper = value[-1], value[n:-1]
    return ~sign & upper.any(), sign & ~upper.all()


def _word(value):
    """``value`` saturated to a signed word, and whether it was."""
    above, below = _outside(value, WORD - 1)
    return Mux(above, (1 << (WORD - 1)) - 1, Mux(below, -(1 << (WORD - 1)), value)), above | below


def _variance(value):
    """``value`` clamped to [0, P_MAX], and whether it overflowed: a variance an LSB below 0
    from rounding is floored silently."""
    assert P_MAX == (1 << P_BITS) - 1
    above, _ = _outside(value, P_BITS)
    return Mux(above, P_MAX, Mux(value[-1], 0, value)), above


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

        # Working values of an update, and the accumulator of the prediction's longer sums
        # (partial sums of words and variances: well within 35 bits).
        work = {name: Signal(signed(WORD), name=f"work_{name}") for name in ("k0", "k1", "e")}
        acc = Signal(signed(WORD + 3))
        update = Signal()                   # this step updates with a measurement

        # --- divider: inv = (2**32 - 1) // (P00 + r), one quotient bit per cycle ---------------
        divisor = Signal(26)
        remainder = Signal(27)
        quotient = Signal(WORD)
        bit = Signal(range(WORD + 1))

        # --- the step unit: operands, product, then dest = clamp(base ± rounded product) --------
        mul_a = Signal(signed(WORD + 1))
        mul_b = Signal(signed(WORD + 1))
        product = Signal(signed(2 * WORD + 2))
        step = Signal(range(len(_STEPS)))
        phase = Signal(2)       # 0 operands, 1 product, 2 use
        source = {**cur, **work, "inv": quotient, "q": q, "acc": acc}

        shift_cov = Signal()
        base = Signal.like(acc)
        subtract = Signal()
        variance = Signal()
        with m.Switch(step):
            for n, (dest, base_name, a, b, shift, minus) in enumerate(_STEPS):
                with m.Case(n):
                    m.d.comb += [base.eq(0 if base_name is None else source[base_name]),
                                 shift_cov.eq(shift == F_COV), subtract.eq(minus),
                                 variance.eq(dest in ("p00", "p11"))]
        # The rounded term, plus or minus, with one adder: (v + 2**(s-1)) >> s == ((v >> (s-1))
        # + 1) >> 1, and -((u + 1) >> 1) == (~u + 1) >> 1.
        halved = Mux(shift_cov, product >> (F_COV - 1), product >> (F_GAIN - 1))
        total = base + ((Mux(subtract, ~halved, halved) + 1) >> 1)
        as_variance, variance_over = _variance(total)
        as_word, word_over = _word(total)
        result = Mux(variance, as_variance, as_word)
        over = Mux(variance, variance_over, word_over)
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
                        m.d.sync += update.eq(tracking)
                        with m.If(tracking):
                            m.d.sync += state.eq(_State.DIVIDE)
                        with m.Else():
                            for n, (reg, value) in enumerate(zip(regs, (meas.x, meas.y, meas.wing))):
                                r_n = self.r_wing if n == 2 else self.r
                                m.d.sync += [reg["p"].eq(value), reg["v"].eq(0),
                                             reg["p00"].eq(Mux(r_n == 0, 1, r_n)), reg["p01"].eq(0),
                                             reg["p11"].eq(self.v_var)]
                            m.d.sync += [state.eq(_State.STEPS), step.eq(len(_UPDATE))]
                    with m.Elif(tracking):
                        missed = Mux(misses == 255, 255, misses + 1)
                        with m.If(missed > self.miss_limit):
                            m.d.sync += [status.eq(Status.LOST), tracking.eq(0), misses.eq(0),
                                         state.eq(_State.OUTPUT)]
                            for reg in regs:
                                m.d.sync += [reg[name].eq(0) for name in names]
                        with m.Else():
                            m.d.sync += [status.eq(Status.COASTING), misses.eq(missed),
                                         update.eq(0), state.eq(_State.STEPS),
                                         step.eq(len(_UPDATE))]
                    with m.Else():
                        m.d.sync += [status.eq(Status.IDLE), state.eq(_State.OUTPUT)]
                    m.d.sync += [divisor.eq(0), bit.eq(WORD), phase.eq(0)]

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
                        m.d.sync += [state.eq(_State.STEPS), step.eq(0), phase.eq(0)]
                    with m.Else():
                        m.d.sync += bit.eq(bit - 1)

            with m.Case(_State.STEPS):
                with m.Switch(step):
                    for n, (dest, _, a, b, _, _) in enumerate(_STEPS):
                        with m.Case(n):
                            with m.If(phase == 0):
                                m.d.sync += [mul_a.eq(source[a]),
                                             mul_b.eq(b if isinstance(b, int) else source[b]),
                                             phase.eq(1)]
                            with m.Elif(phase == 1):
                                # Only here: a simulator need not multiply every cycle.
                                m.d.sync += [product.eq(mul_a * mul_b), phase.eq(2)]
                            with m.Else():
                                m.d.sync += phase.eq(0)
                                if dest == "acc":
                                    m.d.sync += acc.eq(total)
                                else:
                                    flag(over)
                                    if dest in work:
                                        m.d.sync += work[dest].eq(result)
                                    else:
                                        for k, reg in enumerate(regs):
                                            with m.If(axis == k):
                                                m.d.sync += reg[dest].eq(result)
                                if n != len(_STEPS) - 1:
                                    m.d.sync += step.eq(n + 1)
                                else:
                                    # This axis is done: the next one, or the prediction is out.
                                    with m.If(axis == 2):
                                        m.d.sync += [state.eq(_State.OUTPUT), axis.eq(0)]
                                    with m.Elif(update):
                                        m.d.sync += [state.eq(_State.DIVIDE), bit.eq(WORD),
                                                     axis.eq(axis + 1)]
                                    with m.Else():
                                        m.d.sync += [step.eq(len(_UPDATE)), axis.eq(axis + 1)]

            with m.Case(_State.OUTPUT):
                m.d.comb += self.pred.valid.eq(1)
                with m.If(self.pred.ready):
                    m.d.sync += state.eq(_State.WAIT)
        return m
