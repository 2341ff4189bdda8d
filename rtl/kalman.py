"""Fixed-point Kalman tracker block, the twin of :mod:`lanner.golden.kalman`.

One measurement (or a miss) in per frame, one prediction for the next frame out. The three axes
are processed one after the other by one datapath: a restoring divider for the reciprocal 1/S of
each axis update (32 cycles), and one step unit, ``dest = clamp(base ± round(a·b / 2**shift))``,
on a time-shared 33 × 33 signed multiplier (controls decoded, the two operands read and
registered one after the other, product registered: five cycles per step). A new track's
state, the update and the prediction are lists of such steps; the prediction's sums are
products by constants (``a·2**(F_GAIN + j)`` rounded by F_GAIN is ``a·2**j``, or ``a`` rounded
by ``-j`` bits), so one adder and one clamp make every state change and the state can live in a
small LUT RAM with one write port and one read port rather than in flip-flops with a
multiplexer per source. The arithmetic, rounding and saturation are exactly those of the
golden model, step for step.
"""

from amaranth.hdl import *
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.memory import Memory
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

# The steps, run in order for each axis: (destination, base, operand a, operand b, shift,
# subtract). Destinations are words of the register file (clamped as a word, or as a variance
# for P00 and P11) or the unclamped accumulator ``acc`` of a longer sum (partial sums of words and
# variances: well within 35 bits). A base or operand of None is 0; an int operand is a constant.
# The state is updated in place, so P11 goes before P01, whose old value it reads.
_ONE = 1 << F_GAIN                      # a·_ONE, rounded by F_GAIN, is a
_INIT = [                               # a new track: p = z, v = 0, P = [[r, 0], [0, v_var]]
    ("p", "z", None, 0, F_GAIN, False),
    ("v", None, None, 0, F_GAIN, False),
    ("p00", None, "r", _ONE, F_GAIN, False),
    ("p01", None, None, 0, F_GAIN, False),
    ("p11", None, "v_var", _ONE, F_GAIN, False),
]
_UPDATE = [                             # after the divider's inv = 1/S
    ("e", "z", "p", _ONE, F_GAIN, True),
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
# The update runs into the prediction; a new track's steps jump to it.
_STEPS = _UPDATE + _PREDICT + _INIT
_PREDICT_START = len(_UPDATE)
_PREDICT_END = len(_UPDATE) + len(_PREDICT) - 1
_INIT_START = _PREDICT_END + 1

# Register file addresses: an axis's state word at axis·8 + slot, the update's working words
# (shared by the axes) at 3·8 + slot.
_STATE = {"p": 0, "v": 1, "p00": 2, "p01": 3, "p11": 4}
_WORK = {"e": 0, "k0": 1, "k1": 2}


class _Mode(enum.Enum, shape=2):
    PREDICT = 0     # coasting: predict only
    UPDATE = 1
    INIT = 2        # a new track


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
        axis = Signal(range(3))
        state = Signal(_State)
        mode = Signal(_Mode)
        tracking = Signal()
        misses = Signal(8)
        status = Signal(2)
        saturated = Signal(3)
        z = Array(Signal(signed(WORD), name=f"z_{n}") for n in range(3))
        acc = Signal(signed(WORD + 3))
        # The prediction's words, kept beside the register file as they are written.
        out_p = [Signal(signed(WORD), name=f"out_p_{n}") for n in range(3)]
        out_var = [Signal(24, name=f"out_var_{n}") for n in range(3)]

        # The current axis's noise parameters (r of 0 counts as 1).
        q = Mux(axis == 2, self.q_wing, self.q)
        r_raw = Mux(axis == 2, self.r_wing, self.r)
        r = Mux(r_raw == 0, 1, r_raw)

        # --- register file: one read port, so a step reads its operands and its base in turn -----
        m.submodules.file = file = Memory(shape=signed(WORD), depth=32, init=[])
        write = file.write_port()
        read = file.read_port(domain="comb")

        def address(name):
            if name in _WORK:
                return C(3 << 3 | _WORK[name], 5)
            return Cat(C(_STATE[name], 3), axis)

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
        phase = Signal(range(5))    # 0 decode, 1 operand a, 2 operand b, 3 product, 4 use

        # Each step's controls (addresses, which source each input takes, the constant), decoded
        # into registers during the step's first cycle: the decode stays out of the paths
        # through the register file and the adder (timing).
        a_addr, b_addr, base_addr, dest_addr = (Signal(5, name=n) for n in
                                                ("a_addr", "b_addr", "base_addr", "dest_addr"))
        a_sources = {None: 0, "q": q, "r": r, "v_var": self.v_var}
        base_sources = {None: 0, "z": z[axis], "acc": acc}
        a_from = Signal(range(len(a_sources) + 1))
        b_from = Signal(range(3))
        base_from = Signal(range(len(base_sources) + 1))
        b_const = Signal(signed(WORD + 1))
        shift_cov, subtract, variance, to_acc, to_p, to_p00 = (Signal(name=n) for n in (
            "shift_cov", "subtract", "variance", "to_acc", "to_p", "to_p00"))
        with m.Switch(step):
            for n, (dest, base, a, b, shift, minus) in enumerate(_STEPS):
                with m.Case(n):
                    if a in a_sources:
                        m.d.comb += a_from.eq(list(a_sources).index(a))
                    else:
                        m.d.comb += [a_from.eq(len(a_sources)), a_addr.eq(address(a))]
                    if isinstance(b, int):
                        m.d.comb += [b_from.eq(1), b_const.eq(b)]
                    elif b == "inv":
                        m.d.comb += b_from.eq(0)
                    else:
                        m.d.comb += [b_from.eq(2), b_addr.eq(address(b))]
                    if base in base_sources:
                        m.d.comb += base_from.eq(list(base_sources).index(base))
                    else:
                        m.d.comb += [base_from.eq(len(base_sources)), base_addr.eq(address(base))]
                    if dest != "acc":
                        m.d.comb += dest_addr.eq(address(dest))
                    m.d.comb += [shift_cov.eq(shift == F_COV), subtract.eq(minus),
                                 variance.eq(dest in ("p00", "p11")), to_acc.eq(dest == "acc"),
                                 to_p.eq(dest == "p"), to_p00.eq(dest == "p00")]
        # The decode, registered: a step's first cycle (phase 0) loads its controls.
        decoded = {"a_addr": a_addr, "b_addr": b_addr, "base_addr": base_addr,
                   "dest_addr": dest_addr, "a_from": a_from, "b_from": b_from,
                   "base_from": base_from, "b_const": b_const, "shift_cov": shift_cov,
                   "subtract": subtract, "variance": variance, "to_acc": to_acc, "to_p": to_p,
                   "to_p00": to_p00}
        controls = {}
        for name, control in decoded.items():
            registered = Signal.like(control, name=name)
            m.d.sync += registered.eq(control)
            controls[name] = registered
        (a_addr, b_addr, base_addr, dest_addr, a_from, b_from, base_from, b_const, shift_cov,
         subtract, variance, to_acc, to_p, to_p00) = controls.values()
        m.d.comb += [
            read.addr.eq(Mux(state == _State.DIVIDE, address("p00"),
                             Mux(phase == 1, a_addr, Mux(phase == 2, b_addr, base_addr)))),
        ]
        a_value = Array([*a_sources.values(), read.data])[a_from]
        b_value = Array([quotient, b_const, read.data])[b_from]
        base_value = Array([*base_sources.values(), read.data])[base_from]

        # The rounded term, plus or minus, with one adder: (v + 2**(s-1)) >> s == ((v >> (s-1))
        # + 1) >> 1, and -((u + 1) >> 1) == (~u + 1) >> 1.
        halved = Mux(shift_cov, product >> (F_COV - 1), product >> (F_GAIN - 1))
        total = base_value + ((Mux(subtract, ~halved, halved) + 1) >> 1)
        as_variance, variance_over = _variance(total)
        as_word, word_over = _word(total)
        result = Mux(variance, as_variance, as_word)
        use = (state == _State.STEPS) & (phase == 4)
        m.d.comb += [write.addr.eq(dest_addr), write.data.eq(result), write.en.eq(use & ~to_acc)]

        m.d.comb += [
            self.meas.ready.eq(state == _State.WAIT),
            self.pred.p.x.eq(out_p[0]), self.pred.p.y.eq(out_p[1]), self.pred.p.wing.eq(out_p[2]),
            self.pred.p.var_x.eq(out_var[0]), self.pred.p.var_y.eq(out_var[1]),
            self.pred.p.var_wing.eq(out_var[2]),
            self.pred.p.status.eq(status), self.pred.p.misses.eq(misses),
            self.pred.p.saturated.eq(saturated),
        ]

        with m.Switch(state):
            with m.Case(_State.WAIT):
                with m.If(self.meas.valid):
                    meas = self.meas.p
                    m.d.sync += [z[0].eq(meas.x), z[1].eq(meas.y), z[2].eq(meas.wing),
                                 axis.eq(0), saturated.eq(0), bit.eq(WORD), phase.eq(0)]
                    with m.If(meas.valid):
                        m.d.sync += [status.eq(Status.TRACKING), misses.eq(0), tracking.eq(1)]
                        with m.If(tracking):
                            m.d.sync += [mode.eq(_Mode.UPDATE), state.eq(_State.DIVIDE)]
                        with m.Else():
                            m.d.sync += [mode.eq(_Mode.INIT), state.eq(_State.STEPS),
                                         step.eq(_INIT_START)]
                    with m.Elif(tracking):
                        missed = Mux(misses == 255, 255, misses + 1)
                        with m.If(missed > self.miss_limit):
                            # The track is dropped: the prediction reads 0 (the register file
                            # is written anew before it is read again).
                            m.d.sync += [status.eq(Status.LOST), tracking.eq(0), misses.eq(0),
                                         state.eq(_State.OUTPUT)]
                            m.d.sync += [word.eq(0) for word in out_p + out_var]
                        with m.Else():
                            m.d.sync += [status.eq(Status.COASTING), misses.eq(missed),
                                         mode.eq(_Mode.PREDICT), state.eq(_State.STEPS),
                                         step.eq(_PREDICT_START)]
                    with m.Else():
                        m.d.sync += [status.eq(Status.IDLE), state.eq(_State.OUTPUT)]

            with m.Case(_State.DIVIDE):
                with m.If(bit == WORD):
                    # Start: S = P00 + r.
                    m.d.sync += [divisor.eq(read.data + r), remainder.eq(0), quotient.eq(0),
                                 bit.eq(WORD - 1)]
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
                with m.If(phase == 0):
                    m.d.sync += phase.eq(1)
                with m.Elif(phase == 1):
                    m.d.sync += [mul_a.eq(a_value), phase.eq(2)]
                with m.Elif(phase == 2):
                    m.d.sync += [mul_b.eq(b_value), phase.eq(3)]
                with m.Elif(phase == 3):
                    # Only here: a simulator need not multiply every cycle.
                    m.d.sync += [product.eq(mul_a * mul_b), phase.eq(4)]
                with m.Else():
                    m.d.sync += phase.eq(0)
                    with m.If(to_acc):
                        m.d.sync += acc.eq(total)
                    with m.Else():
                        with m.If(Mux(variance, variance_over, word_over)):
                            m.d.sync += saturated.bit_select(axis, 1).eq(1)
                    for n in range(3):
                        with m.If(axis == n):
                            with m.If(to_p):
                                m.d.sync += out_p[n].eq(result)
                            with m.If(to_p00):
                                m.d.sync += out_var[n].eq(result)
                    with m.If(step == _PREDICT_END):
                        # This axis is done: the next one, or the prediction is out.
                        m.d.sync += [axis.eq(axis + 1), bit.eq(WORD)]
                        with m.If(axis == 2):
                            m.d.sync += [state.eq(_State.OUTPUT), axis.eq(0)]
                        with m.Elif(mode == _Mode.UPDATE):
                            m.d.sync += state.eq(_State.DIVIDE)
                        with m.Elif(mode == _Mode.INIT):
                            m.d.sync += step.eq(_INIT_START)
                        with m.Else():
                            m.d.sync += step.eq(_PREDICT_START)
                    with m.Elif(step == len(_STEPS) - 1):
                        m.d.sync += step.eq(_PREDICT_START)
                    with m.Else():
                        m.d.sync += step.eq(step + 1)

            with m.Case(_State.OUTPUT):
                m.d.comb += self.pred.valid.eq(1)
                with m.If(self.pred.ready):
                    m.d.sync += state.eq(_State.WAIT)
        return m
