"""The per-frame controller, the twin of :class:`lanner.golden.system.System`: each frame's
scalar work around the pixel kernels (``docs/system.md``, ``docs/top.md``).

Before a frame it fixes the sky rows, the ROI and the gate; after it, once the trailer is known
good, it turns the silhouette into a measurement (one shared :class:`~lanner.rtl.divider.Divider`),
steps the :class:`~lanner.rtl.kalman.KalmanFilter`, updates the
:class:`~lanner.rtl.confirm.Confirmation` and chooses the next ROI. It changes no state before
the trailer's verdict, so a dropped frame leaves no trace. It also answers the decoder's other
events (errors, INFO, configuration, reset) with their record requests, since they share its
one request port to the encoder and a configuration restarts it.

Its boundary (``docs/top.md``, "The controller"): the decoder's events, frame header and
configuration, and the kernels' per-frame results, in; the configuration in use, this frame's
ROI window and gate, the record requests and the RESULT record's bytes, out. No pixel passes
through it.
"""

from amaranth.hdl import *
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for

from ..golden import fields
from ..golden.build import Build, config_values
from ..golden.kalman import F_POS, Status as TrackStatus
from ..golden.protocol import RESULT, Error, NO_HORIZON
from ..golden.system import Flags, Status
from .centroid import moments_layout
from .compare import greater_than, less_than
from .confirm import Confirmation
from .divider import Divider
from .kalman import KalmanFilter
from .protocol import EventKind, RecordKind, config_layout, event_layout, header_layout, \
    record_layout
from .recall import status_layout
from .roi import window_layout
from .weighted import weighted_layout

__all__ = ["System"]


class _State(enum.Enum, shape=4):
    IDLE = 0
    FRAME = 1           # pixels stream; collect the kernels' results and the verdict
    DROP = 2
    MEASURE_X = 3
    MEASURE_Y = 4
    FILTER = 5
    PREDICTION = 6
    NEXT_ROI = 7
    BLOB_Y = 8
    BLOB_WAIT = 9
    RECORD = 10
    RESTART = 11
    ASSEMBLE = 12


class System(wiring.Component):
    """The per-frame controller of the top.

    Parameters
    ----------
    build : Build
        The largest frame and ROI, and the configuration it starts with.

    Members
    -------
    events : ``In(stream.Signature(event_layout))``
        The decoder's events (:class:`~lanner.rtl.protocol.EventKind`), one taken when its
        record request has been accepted (a FRAME's at once, its COMMIT or DROP with the record).
    header : ``In(header_layout)``
        The header of the frame whose FRAME event is offered (width, height, horizon).
    new_config : ``In(config_layout)``
        The configuration a CONFIG event carries.
    records : ``Out(stream.Signature(record_layout))``
        Record requests to the encoder, one per event that asks for a record.
    result : ``Out(8 * RESULT.size)``
        The RESULT record's payload, steady while its request is offered: registers only, read
        in place by the encoder.
    config : ``Out(config_layout)``
        The configuration in use (``build.config`` at first): the kernels' parameters.
    roi : ``Out(window_layout(max_width, max_height))``
        This frame's ROI window (already cut at the sky rows), for the capture.
    gate : ``Out(window_layout(max_width, max_height))``
        This frame's gate, for the centroid and the blob stage.
    moments : ``In(stream.Signature(moments_layout(max_width, max_height)))``
        The centroid's records: first the gated frame's, then the silhouette's (none for an
        empty ROI).
    blob : ``In(stream.Signature(moments_layout(max_width, max_height)))``
        The blob stage's candidate.
    sky_limit : ``In(stream.Signature(unsigned(bits_for(max_height))))``
        The sky limit of the frame's binary image (the next frame's, without a horizon).
    captured : ``In(stream.Signature(window_layout(max_width, max_height)))``
        The ROI as stored (clamped to the frame and the maximum ROI).
    recall : ``In(stream.Signature(status_layout))``
        The ROI segmentation's passes and convergence (none for an empty ROI).
    weights : ``In(stream.Signature(weighted_layout(max_roi)))``
        The silhouette's contrast-weighted moments (none for an empty ROI; only on a build with
        ``weights``).
    """

    def __init__(self, build):
        if not isinstance(build, Build):
            raise ValueError(f"build must be a Build, not {build!r}")
        self._build = build
        windows = window_layout(build.max_width, build.max_height)
        frame_moments = moments_layout(build.max_width, build.max_height)
        super().__init__({
            "events": In(stream.Signature(event_layout)),
            "header": In(header_layout),
            "new_config": In(config_layout),
            "records": Out(stream.Signature(record_layout)),
            "result": Out(8 * RESULT.size),
            "config": Out(config_layout, init=config_values(build.config)),
            "roi": Out(windows),
            "gate": Out(windows),
            "moments": In(stream.Signature(frame_moments)),
            "blob": In(stream.Signature(frame_moments)),
            "sky_limit": In(stream.Signature(unsigned(bits_for(build.max_height)))),
            "captured": In(stream.Signature(windows)),
            "recall": In(stream.Signature(status_layout)),
            **({"weights": In(stream.Signature(weighted_layout(build.max_roi)))}
               if build.weights else {}),
        })

    def elaborate(self, platform):
        m = Module()
        build = self._build
        width_max, height_max, roi = build.max_width, build.max_height, build.max_roi
        windows = window_layout(width_max, height_max)
        frame_moments = moments_layout(width_max, height_max)
        roi_moments = moments_layout(roi, roi)

        restart = Signal()
        m.submodules.kalman = kalman = ResetInserter(restart)(KalmanFilter())
        m.submodules.confirm = confirm = ResetInserter(restart)(Confirmation())

        # --- configuration and the state a good frame commits -------------------------------------
        cfg = self.config
        frame = Signal(32)
        window = Signal(windows)                # the ROI fixed for the next frame
        tracking = Signal()
        sky_known = Signal()
        sky_estimate = Signal(bits_for(height_max))
        m.d.comb += [
            kalman.q.eq(cfg.q), kalman.q_wing.eq(cfg.q_wing), kalman.r.eq(cfg.r),
            kalman.r_wing.eq(cfg.r_wing), kalman.v_var.eq(cfg.v_var),
            kalman.miss_limit.eq(cfg.miss_limit),
            confirm.n.eq(cfg.confirm_n), confirm.m.eq(cfg.confirm_m),
        ]

        # --- before a frame: sky rows, the ROI cut at them, the gate ------------------------------
        head = self.header
        limit = Signal(signed(19))
        # Without a horizon or an estimate yet (the first frame): no sky rows when the estimate
        # is on (docs/system.md step 3).
        m.d.comb += limit.eq(Mux(head.horizon != NO_HORIZON, head.horizon,
                                 Mux(sky_known, sky_estimate,
                                     Mux(cfg.sky_step != 0, cfg.sky_margin,
                                         head.height + cfg.sky_margin))))
        below = limit - cfg.sky_margin
        sky_now = Signal(16)
        m.d.comb += sky_now.eq(Mux(below[-1], 0, Mux(below > head.height, head.height, below)))
        cut = Signal(windows)
        room = sky_now - window.y
        m.d.comb += cut.eq(window)
        with m.If(window.y + window.h > sky_now):
            m.d.comb += cut.h.eq(Mux(room[-1], 0, Mux(room < window.h, room, window.h)))
        sky = Signal(16)                        # this frame's
        gate = self.gate

        # --- a frame's results --------------------------------------------------------------------
        global_moments = Signal(frame_moments)
        blob = Signal(frame_moments)
        limit_seen = Signal.like(self.sky_limit.p)
        stored = Signal(windows)
        passes = Signal(8)
        not_converged = Signal()
        silhouette = Signal(roi_moments)
        weights = Signal(weighted_layout(roi))
        # The centroid's first record of a frame is the frame's, the second the silhouette's:
        # the silhouette's pixels come from the ROI's pass through the shared threshold, which
        # starts only after the frame's last beat has left it, and the next frame's pixels wait
        # for this frame's record. Letting them in earlier would need the records tagged with
        # their source instead (docs/top.md).
        results = {"global": (self.moments, global_moments), "blob": (self.blob, blob),
                   "sky": (self.sky_limit, limit_seen), "captured": (self.captured, stored),
                   "silhouette": (self.moments, silhouette)}
        if build.weights:
            results["weights"] = (self.weights, weights)
        got = Signal(len(results) + 1)          # the last bit: the recall status
        index = {name: n for n, name in enumerate(results)}
        for n, (name, (port, target)) in enumerate(results.items()):
            wanted = ~got[n]
            if name == "silhouette":
                wanted &= got[index["global"]]
            with m.If(wanted):
                m.d.comb += port.ready.eq(1)
                with m.If(port.valid):
                    # Field by field: the silhouette's moments are narrower than the frame's.
                    m.d.sync += got[n].eq(1)
                    if isinstance(target, data.View):
                        m.d.sync += [target[field].eq(port.p[field]) for field, _ in target.shape()]
                    else:
                        m.d.sync += target.eq(port.p)
        m.d.comb += self.recall.ready.eq(~got[-1])
        with m.If(self.recall.valid & ~got[-1]):
            m.d.sync += [got[-1].eq(1), passes.eq(self.recall.p.passes),
                         not_converged.eq(self.recall.p.not_converged)]
        captured = self.captured
        with m.If(captured.valid & ~got[index["captured"]]
                  & ((captured.p.w == 0) | (captured.p.h == 0))):
            # An empty ROI is not segmented.
            m.d.sync += [got[index["silhouette"]].eq(1), got[-1].eq(1), silhouette.eq(0),
                         passes.eq(0), not_converged.eq(0)]
            if build.weights:
                m.d.sync += got[index["weights"]].eq(1)

        # --- after a good frame: measurement, filter, confirmation, next ROI ----------------------
        numerator_bits = max(len(silhouette.sum_x) + F_POS + 2, len(blob.sum_x) + 2,
                             len(weights.sum_x) + F_POS + 2 if build.weights else 0)
        m.submodules.divider = divider = Divider(
            numerator_bits, max(len(blob.count), len(weights.weight) if build.weights else 0) + 1)
        n_pixels = silhouette.count
        # The next ROI's centre and side: the prediction's while a track exists (the span then is
        # the predicted wingspan), else the blob candidate's.
        centre_x = Signal(signed(20))
        centre_y = Signal(signed(20))
        span = Signal(signed(20))
        side = Mux(silhouette.xmax - silhouette.xmin > silhouette.ymax - silhouette.ymin,
                   silhouette.xmax - silhouette.xmin, silhouette.ymax - silhouette.ymin)
        # While a track exists, the largest silhouette is also 2·max(span, growth) + growth, span
        # being the predicted wingspan the ROI was centred with (docs/system.md step 8): fixed
        # with the frame's ROI, before this frame's prediction moves the span.
        grown = (Mux(span > cfg.growth, span, cfg.growth) << 1) + cfg.growth
        largest = Signal.like(cfg.blob_max)
        rejected = (n_pixels != 0) & (side >= largest)
        measured = (n_pixels != 0) & ~rejected
        x = Signal(signed(32))
        y = Signal(signed(32))
        wing = Signal(signed(32))
        m.d.comb += wing.eq((silhouette.xmax - silhouette.xmin + 1) << F_POS)
        prediction = Signal.like(kalman.pred.p)
        # The record's status is the filter's: the two Status enums share one encoding.
        assert [(s.name, int(s)) for s in Status][1:] == [(s.name, int(s)) for s in TrackStatus][1:]
        status = prediction.status
        still = (status == TrackStatus.TRACKING) | (status == TrackStatus.COASTING)
        m.d.comb += [confirm.measured.eq(measured), confirm.tracking.eq(still)]
        detected = confirm.detected
        flags = _flags({Flags.NOT_CONVERGED: not_converged,
                        Flags.SATURATED: prediction.saturated != 0, Flags.REJECTED: rejected})
        next_window = Signal(windows)

        def rounded(value):
            """``(value + 2**(F_POS - 1)) >> F_POS``, as an increment of the upper half: no carry
            through the lower (area)."""
            return value[F_POS:].as_signed() + value[F_POS - 1]

        # The silhouette's Σ·2^(F_POS+1) + n: n fits below the shifted sum, so no adder.
        assert len(silhouette.count) <= F_POS + 1

        # The measurement divides Σ·2^(F_POS+1) + n by 2·n (rounded half up), with the weighted
        # Σw·x and Σw in place of Σx and n when the configuration asks and the weights sum above 0.
        use_weights = (cfg.weighted & (weights.weight != 0)) if build.weights else C(0)

        def measure(axis):
            total = getattr(silhouette, f"sum_{axis}")
            binary = Cat(silhouette.count, C(0, F_POS + 1 - len(silhouette.count)), total)
            if build.weights:
                weighted = (getattr(weights, f"sum_{axis}") << (F_POS + 1)) + weights.weight
                m.d.comb += [divider.numerator.eq(Mux(use_weights, weighted, binary)),
                             divider.denominator.eq(Mux(use_weights, weights.weight,
                                                        n_pixels) << 1)]
            else:
                m.d.comb += [divider.numerator.eq(binary), divider.denominator.eq(n_pixels << 1)]
            m.d.comb += divider.start.eq(1)

        # x and y are placed in turn by one adder: the ROI's origin plus the quotient.
        origin = Signal.like(stored.x)
        placed = (origin << F_POS) + divider.quotient
        half_max = (roi - 1) // 2
        wanted_half = Signal(signed(21))
        m.d.comb += wanted_half.eq((span >> 1) + cfg.margin)
        half = Mux(greater_than(wanted_half, half_max), half_max, wanted_half)

        def saturate(value, low, high):
            return Mux(less_than(value, low), low, Mux(greater_than(value, high), high, value))

        # Coordinates beyond these give the same (empty) capture and gate as the exact ones.
        m.d.comb += [
            next_window.x.eq(saturate(centre_x - half, -roi, width_max)),
            next_window.y.eq(saturate(centre_y - half, -roi, height_max)),
            next_window.w.eq(2 * half + 1), next_window.h.eq(2 * half + 1),
        ]

        # The record is read in place by the encoder: every field a register that holds still
        # until the record is out, the few worked out from others latched when it is assembled
        # (timing: no logic in front of the encoder's byte multiplexer).
        latched = Signal(data.StructLayout({"flags": 3, "measured": 1, "detected": 1,
                                            "wing": signed(32)}))
        m.d.comb += self.result.eq(_result({
            "frame": frame, "status": status, "flags": latched.flags,
            "global_moments": global_moments, "blob": blob, "sky": sky, "roi": stored,
            "passes": passes, "silhouette": silhouette, "measured": latched.measured,
            "detected": latched.detected, "x": Mux(latched.detected, x, 0),
            "y": Mux(latched.detected, y, 0), "wing": latched.wing, "prediction": prediction}))

        event = self.events
        request = self.records
        with m.FSM():
            with m.State(_State.IDLE):
                kind = event.p.kind
                m.d.comb += [request.p.seq.eq(event.p.seq), request.p.code.eq(event.p.code),
                             request.p.detail.eq(event.p.detail)]
                with m.If(event.valid & (kind == EventKind.ERROR)):
                    m.d.comb += [request.valid.eq(1), request.p.kind.eq(RecordKind.ERROR),
                                 event.ready.eq(request.ready)]
                with m.Elif(event.valid & (kind == EventKind.INFO)):
                    m.d.comb += [request.valid.eq(1), request.p.kind.eq(RecordKind.INFO),
                                 event.ready.eq(request.ready)]
                with m.Elif(event.valid & ((kind == EventKind.CONFIG)
                                           | (kind == EventKind.RESET))):
                    m.d.comb += [request.valid.eq(1), request.p.kind.eq(RecordKind.ACK),
                                 event.ready.eq(request.ready)]
                    with m.If(request.ready):
                        with m.If(kind == EventKind.CONFIG):
                            m.d.sync += cfg.eq(self.new_config)
                        m.next = _State.RESTART
                with m.Elif(event.valid & (kind == EventKind.FRAME)):
                    m.d.comb += event.ready.eq(1)
                    m.d.sync += [sky.eq(sky_now), self.roi.eq(cut), got.eq(0),
                                 largest.eq(Mux(tracking & (grown < cfg.blob_max), grown,
                                                cfg.blob_max)),
                                 gate.eq(Mux(tracking, cut.as_value(),
                                             Cat(C(0, len(gate.x)), C(0, len(gate.y)),
                                                 head.width[:len(gate.w)],
                                                 sky_now[:len(gate.h)])))]
                    m.next = _State.FRAME

            with m.State(_State.RESTART):
                m.d.comb += restart.eq(1)
                m.d.sync += [frame.eq(0), window.eq(0), tracking.eq(0), sky_known.eq(0)]
                m.next = _State.IDLE

            with m.State(_State.FRAME):
                verdict = event.valid & ((event.p.kind == EventKind.COMMIT)
                                         | (event.p.kind == EventKind.DROP))
                with m.If(got.all() & verdict):
                    with m.If(event.p.kind == EventKind.DROP):
                        m.next = _State.DROP
                    with m.Elif(measured):
                        measure("x")
                        m.next = _State.MEASURE_X
                    with m.Else():
                        m.next = _State.FILTER

            with m.State(_State.DROP):
                m.d.comb += [request.valid.eq(1), request.p.kind.eq(RecordKind.ERROR),
                             request.p.seq.eq(event.p.seq), request.p.code.eq(Error.BAD_TRAILER),
                             event.ready.eq(request.ready)]
                with m.If(request.ready):
                    m.next = _State.IDLE

            with m.State(_State.MEASURE_X):
                m.d.comb += origin.eq(stored.x)
                with m.If(~divider.busy):
                    m.d.sync += x.eq(placed)
                    measure("y")
                    m.next = _State.MEASURE_Y
            with m.State(_State.MEASURE_Y):
                m.d.comb += origin.eq(stored.y)
                with m.If(~divider.busy):
                    m.d.sync += y.eq(placed)
                    m.next = _State.FILTER

            with m.State(_State.FILTER):
                m.d.comb += [kalman.meas.valid.eq(1), kalman.meas.p.x.eq(x),
                             kalman.meas.p.y.eq(y), kalman.meas.p.wing.eq(wing),
                             kalman.meas.p.valid.eq(measured)]
                with m.If(kalman.meas.ready):
                    m.next = _State.PREDICTION
            with m.State(_State.PREDICTION):
                m.d.comb += kalman.pred.ready.eq(1)
                with m.If(kalman.pred.valid):
                    m.d.sync += prediction.eq(kalman.pred.p)
                    m.next = _State.NEXT_ROI
            # The next ROI: on the prediction while a track exists, else on the blob.
            with m.State(_State.NEXT_ROI):
                with m.If(still):
                    m.d.sync += [
                        centre_x.eq(rounded(prediction.x)),
                        centre_y.eq(rounded(prediction.y)),
                        span.eq(Mux(rounded(prediction.wing)[-1], 0, rounded(prediction.wing))),
                    ]
                    m.next = _State.ASSEMBLE
                with m.Elif(blob.count != 0):
                    m.d.comb += [divider.start.eq(1),
                                 divider.numerator.eq((blob.sum_x << 1) + blob.count),
                                 divider.denominator.eq(blob.count << 1)]
                    m.d.sync += span.eq(blob.xmax - blob.xmin + 1)
                    m.next = _State.BLOB_Y
                with m.Else():
                    m.next = _State.ASSEMBLE        # no ROI
            with m.State(_State.BLOB_Y):
                with m.If(~divider.busy):
                    m.d.sync += centre_x.eq(divider.quotient)
                    m.d.comb += [divider.start.eq(1),
                                 divider.numerator.eq((blob.sum_y << 1) + blob.count),
                                 divider.denominator.eq(blob.count << 1)]
                    m.next = _State.BLOB_WAIT
            with m.State(_State.BLOB_WAIT):
                with m.If(~divider.busy):
                    m.d.sync += centre_y.eq(divider.quotient)
                    m.next = _State.ASSEMBLE

            with m.State(_State.ASSEMBLE):
                m.d.sync += [latched.flags.eq(flags), latched.measured.eq(measured),
                             latched.detected.eq(detected),
                             latched.wing.eq(Mux(detected, wing, 0))]
                m.next = _State.RECORD

            with m.State(_State.RECORD):
                m.d.comb += [request.valid.eq(1), request.p.kind.eq(RecordKind.RESULT),
                             request.p.seq.eq(event.p.seq), event.ready.eq(request.ready)]
                with m.If(request.ready):
                    # The frame is out: its state changes stand.
                    m.d.comb += confirm.step.eq(1)
                    m.d.sync += [frame.eq(frame + 1), tracking.eq(still),
                                 window.eq(Mux(still | (blob.count != 0), next_window.as_value(),
                                               0))]
                    with m.If(cfg.sky_step != 0):
                        m.d.sync += [sky_known.eq(1), sky_estimate.eq(limit_seen)]
                    m.next = _State.IDLE
        return m


def _flags(bits):
    """The record's flags byte: each :class:`~lanner.golden.system.Flags` member's bit from its
    signal."""
    width = max(flag.bit_length() for flag in bits)
    placed = [C(0, 1)] * width
    for flag, value in bits.items():
        placed[flag.bit_length() - 1] = Value.cast(value)
    return Cat(*placed)


def _result(sources):
    """The RESULT payload, field by field of :data:`~lanner.golden.fields.RESULT_FIELDS`: each
    value (``sources[group]``, or its member) extended to its wire type, in order.

    Plain expressions, no signals: evaluated only where they are latched.
    """
    out = []
    for field in fields.RESULT_FIELDS:
        group, _, member = field.name.partition(".")
        value = Value.cast(getattr(sources[group], member) if member else sources[group])
        if len(value) >= field.bits:
            out.append(value[:field.bits])
        else:
            fill = value[-1] if field.signed else C(0, 1)
            out.append(Cat(value, fill.replicate(field.bits - len(value))))
    assert sum(len(f) for f in out) == 8 * RESULT.size
    return Cat(*out)
