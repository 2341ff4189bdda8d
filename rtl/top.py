"""The device on its byte streams, the twin of :mod:`lanner.golden.top`.

Host bytes → :class:`~lanner.rtl.protocol.PacketDecoder` → the per-frame pipeline of
``docs/system.md`` (global threshold; gated centroid, blob candidate and sky limit; one ROI capture of gray and
marks; ROI segmentation with recall, through the same threshold and centroid once the frame is
through them; Kalman filter) → :class:`~lanner.rtl.protocol.RecordEncoder` → record bytes,
equal byte for byte to :class:`lanner.golden.top.Device`'s.

A controller runs each frame's scalar work (``golden.system.System.step``): before the frame it
fixes the sky limit, the ROI and the gate; after it, once the trailer is known good, it turns
the silhouette into a measurement (one shared divider), steps the filter, updates the
confirmation and chooses the next ROI. It changes no state before the trailer's verdict, so a
dropped frame leaves no trace. The next frame's pixels wait until the record is out (its ROI,
gate and sky rows depend on it); the host's bytes wait in the USB buffer meanwhile
(``docs/top.md``, ``docs/hardware.md``).
"""

from amaranth.hdl import *
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for

from ..golden import fields
from ..golden.build import Build, config_values
from ..golden.kalman import F_POS, Status as TrackStatus
from ..golden.protocol import RESULT, Error, NO_HORIZON
from ..golden.system import CONTRAST_CELL, CONTRAST_DISTANCE, Flags, Status
from .blobs import Blobs, SkyLimit
from .compare import greater_than, less_than
from .contrast import LocalContrast
from .centroid import Centroid, moments_layout
from .kalman import KalmanFilter
from .protocol import EventKind, PacketDecoder, RecordEncoder, RecordKind, config_layout
from .roi import RoiCapture, window_layout
from .segment import RoiSegment
from .stream import Broadcast, FrameMerge, Register, map_beats, pixel_layout
from .threshold import Polarity, SharedThreshold
from .window import check_positive

__all__ = ["Top", "Divider"]


class Divider(wiring.Component):
    """Unsigned restoring division, one quotient bit per cycle.

    Members
    -------
    start : ``In(1)``
        Pulse: divide ``numerator`` by ``denominator`` (sampled now).
    numerator : ``In(numerator_bits)``
    denominator : ``In(denominator_bits)``
    busy : ``Out(1)``
    quotient : ``Out(numerator_bits)``
        Valid once ``busy`` falls.
    """

    def __init__(self, numerator_bits, denominator_bits):
        self._n = check_positive(numerator_bits, "numerator_bits")
        self._d = check_positive(denominator_bits, "denominator_bits")
        super().__init__({
            "start": In(1), "numerator": In(self._n), "denominator": In(self._d),
            "busy": Out(1), "quotient": Out(self._n),
        })

    def elaborate(self, platform):
        m = Module()
        remainder = Signal(self._d + 1)
        divisor = Signal(self._d)
        left = Signal(range(self._n + 1))
        shifted = Cat(self.quotient[-1], remainder)
        fits = shifted >= divisor
        m.d.comb += self.busy.eq(left != 0)
        with m.If(self.start):
            m.d.sync += [remainder.eq(0), divisor.eq(self.denominator),
                         self.quotient.eq(self.numerator), left.eq(self._n)]
        with m.Elif(self.busy):
            m.d.sync += [remainder.eq(Mux(fits, shifted - divisor, shifted)),
                         self.quotient.eq(Cat(fits, self.quotient[:-1])), left.eq(left - 1)]
        return m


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


class Top(wiring.Component):
    """The whole device without its USB PHY: host bytes in, record bytes out.

    Parameters
    ----------
    build : Build
        The largest frame, ROI and threshold window, and the configuration the top starts with.

    Members
    -------
    i : ``In(stream.Signature(8))``
        Host bytes (``docs/protocol.md``).
    o : ``Out(stream.Signature(8))``
        Record bytes.
    """

    def __init__(self, build):
        if not isinstance(build, Build):
            raise ValueError(f"build must be a Build, not {build!r}")
        self._build = build
        super().__init__({
            "i": In(stream.Signature(8)),
            "o": Out(stream.Signature(8)),
        })

    def elaborate(self, platform):
        m = Module()
        build = self._build
        width_max, height_max, roi = build.max_width, build.max_height, build.max_roi
        windows = window_layout(width_max, height_max)
        frame_moments = moments_layout(width_max, height_max)
        roi_moments = moments_layout(roi, roi)

        m.submodules.decoder = decoder = PacketDecoder(build)
        m.submodules.encoder = encoder = RecordEncoder(build)
        wiring.connect(m, wiring.flipped(self.i), decoder.i)
        wiring.connect(m, encoder.o, wiring.flipped(self.o))

        # --- the per-frame pipeline --------------------------------------------------------------
        # One threshold for the frame and, once the frame is through, the gray ROI. The frame's
        # marks come out with their gray pixels, so one capture holds the ROI of both.
        # Every stream in here is well-formed by construction: the decoder makes each frame's
        # markers from its checked header, every stage after it its own from those. So the
        # kernels leave out their malformed-frame checks (docs/malformed.md).
        checks = dict(well_formed=True)
        m.submodules.threshold = threshold = SharedThreshold(max_width=width_max,
                                                             k=build.max_window, **checks)
        m.submodules.binary = binary = Broadcast(pixel_layout(9), 4)
        m.submodules.centroid = centroid = Centroid(max_width=width_max, max_height=height_max,
                                                    **checks)
        m.submodules.blobs = blobs = Blobs(max_width=width_max, max_height=height_max, **checks)
        m.submodules.sky = sky_limit = SkyLimit(max_width=width_max, max_height=height_max,
                                                **checks)
        m.submodules.roi_capture = roi_capture = RoiCapture(bits=9, max_roi=roi,
                                                            max_width=width_max,
                                                            max_height=height_max,
                                                            **checks)
        m.submodules.roi_split = roi_split = Broadcast(pixel_layout(9))
        m.submodules.segment = segment = RoiSegment(max_roi=roi, standalone=False, **checks)
        # The centroid takes the frame's marks, then the silhouette (never at once: the
        # silhouette needs the whole frame through first).
        m.submodules.centroid_in = centroid_in = FrameMerge(pixel_layout(1))
        restart = Signal()
        m.submodules.kalman = kalman = ResetInserter(restart)(KalmanFilter())
        # The decoder's pixel (a gray conversion after its replay ring) is registered before
        # the threshold (timing).
        m.submodules.pixels_reg = pixels_reg = Register(pixel_layout(8))
        wiring.connect(m, decoder.pixels, pixels_reg.i)
        wiring.connect(m, pixels_reg.o, threshold.i[0])
        if build.contrast:
            # The local contrast's marks join the threshold's in series: its input carries the
            # threshold's mark beside the gray pixel (docs/system.md step 2).
            m.submodules.contrast = contrast = LocalContrast(
                max_width=width_max, s=CONTRAST_CELL, d=CONTRAST_DISTANCE, marked=True, **checks)
            wiring.connect(m, threshold.o0, contrast.i)
            wiring.connect(m, contrast.o, binary.i)
        else:
            wiring.connect(m, threshold.o0, binary.i)
        for n, kernel_in in enumerate((centroid_in.i[0], blobs.i, sky_limit.i)):
            _bits(m, binary.o[n], kernel_in, 0, 1)
        wiring.connect(m, segment.silhouette, centroid_in.i[1])
        wiring.connect(m, centroid_in.o, centroid.i)
        wiring.connect(m, binary.o[3], roi_capture.i)
        wiring.connect(m, roi_capture.o, roi_split.i)
        _bits(m, roi_split.o[0], threshold.i[1], 1, 9)     # the gray ROI
        _bits(m, roi_split.o[1], segment.marker, 0, 1)     # the binary ROI, the recall's marker
        wiring.connect(m, threshold.o1, segment.mask)

        # --- configuration and the state a good frame commits ------------------------------------
        cfg = Signal(config_layout, init=config_values(build.config))
        frame = Signal(32)
        window = Signal(windows)                # the ROI fixed for the next frame
        tracking = Signal()
        confirmed = Signal()
        history = Signal(8)
        sky_known = Signal()
        sky_estimate = Signal(bits_for(height_max))
        m.d.comb += [
            threshold.window[0].eq(cfg.k_g), threshold.c[0].eq(cfg.c_g),
            threshold.polarity[0].eq(cfg.polarity),
            threshold.window[1].eq(cfg.k_r), threshold.c[1].eq(cfg.c_r),
            threshold.polarity[1].eq(Polarity.BOTH),
            segment.max_passes.eq(cfg.max_passes),
            blobs.max_side.eq(cfg.blob_max), blobs.min_count.eq(cfg.blob_min),
            sky_limit.density.eq(cfg.sky_density),
            kalman.q.eq(cfg.q), kalman.q_wing.eq(cfg.q_wing), kalman.r.eq(cfg.r),
            kalman.r_wing.eq(cfg.r_wing), kalman.v_var.eq(cfg.v_var),
            kalman.miss_limit.eq(cfg.miss_limit),
        ]
        if build.contrast:
            m.d.comb += [contrast.c_l.eq(cfg.c_l), contrast.polarity.eq(cfg.polarity_l)]

        # --- before a frame: sky rows, the ROI cut at them, the gate ------------------------------
        head = decoder.frame
        limit = Signal(signed(19))
        m.d.comb += limit.eq(Mux(head.horizon != NO_HORIZON, head.horizon,
                                 Mux(sky_known, sky_estimate, head.height + cfg.sky_margin)))
        below = limit - cfg.sky_margin
        sky_now = Signal(16)
        m.d.comb += sky_now.eq(Mux(below[-1], 0, Mux(below > head.height, head.height, below)))
        cut = Signal(windows)
        room = sky_now - window.y
        m.d.comb += cut.eq(window)
        with m.If(window.y + window.h > sky_now):
            m.d.comb += cut.h.eq(Mux(room[-1], 0, Mux(room < window.h, room, window.h)))
        sky = Signal(16)                        # this frame's
        roi_window = Signal(windows)
        gate = Signal(windows)
        m.d.comb += roi_capture.window.eq(roi_window)
        m.d.comb += [blobs.gate.eq(gate), blobs.gate_en.eq(1), centroid.gate.eq(gate),
                     centroid.gate_en.eq(centroid_in.source == 0)]    # the silhouette: ungated

        # --- a frame's results -------------------------------------------------------------------
        global_moments = Signal(frame_moments)
        blob = Signal(frame_moments)
        limit_seen = Signal.like(sky_limit.o.p)
        stored = Signal(windows)
        passes = Signal(8)
        not_converged = Signal()
        silhouette = Signal(roi_moments)
        # The centroid's first record of a frame is the frame's, the second the silhouette's:
        # the silhouette's pixels come from the ROI's pass through the shared threshold, which
        # starts only after the frame's last beat has left it, and the next frame's pixels wait
        # for this frame's record. Letting them in earlier would need the records tagged with
        # `centroid_in.source` instead.
        results = {"global": (centroid.o, global_moments), "blob": (blobs.o, blob),
                   "sky": (sky_limit.o, limit_seen), "captured": (roi_capture.captured, stored),
                   "silhouette": (centroid.o, silhouette)}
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
        m.d.comb += segment.status.ready.eq(~got[-1])
        with m.If(segment.status.valid & ~got[-1]):
            m.d.sync += [got[-1].eq(1), passes.eq(segment.status.p.passes),
                         not_converged.eq(segment.status.p.not_converged)]
        captured = roi_capture.captured
        with m.If(captured.valid & ~got[index["captured"]]
                  & ((captured.p.w == 0) | (captured.p.h == 0))):
            # An empty ROI is not segmented.
            m.d.sync += [got[index["silhouette"]].eq(1), got[-1].eq(1), silhouette.eq(0),
                         passes.eq(0), not_converged.eq(0)]

        # --- after a good frame: measurement, filter, confirmation, next ROI ----------------------
        numerator_bits = max(len(silhouette.sum_x) + F_POS + 2, len(blob.sum_x) + 2)
        m.submodules.divider = divider = Divider(numerator_bits, len(blob.count) + 1)
        n_pixels = silhouette.count
        side = Mux(silhouette.xmax - silhouette.xmin > silhouette.ymax - silhouette.ymin,
                   silhouette.xmax - silhouette.xmin, silhouette.ymax - silhouette.ymin)
        rejected = (n_pixels != 0) & (side >= cfg.blob_max)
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
        mask = (C(1, 9) << cfg.confirm_m) - 1
        new_history = ((history << 1) | measured) & mask
        ones = sum(new_history[n] for n in range(8))
        new_confirmed = still & (confirmed | (ones >= cfg.confirm_n))
        detected = measured & new_confirmed
        flags = _flags({Flags.NOT_CONVERGED: not_converged,
                        Flags.SATURATED: prediction.saturated != 0, Flags.REJECTED: rejected})
        next_window = Signal(windows)
        centre_x = Signal(signed(20))
        centre_y = Signal(signed(20))
        span = Signal(signed(20))

        def rounded(value):
            """``(value + 2**(F_POS - 1)) >> F_POS``, as an increment of the upper half: no carry
            through the lower (area)."""
            return value[F_POS:].as_signed() + value[F_POS - 1]

        # The silhouette's Σ·2^(F_POS+1) + n: n fits below the shifted sum, so no adder.
        assert len(silhouette.count) <= F_POS + 1

        def silhouette_numerator(total):
            return Cat(silhouette.count, C(0, F_POS + 1 - len(silhouette.count)), total)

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
        record = _result({
            "frame": frame, "status": status, "flags": latched.flags,
            "global_moments": global_moments, "blob": blob, "sky": sky, "roi": stored,
            "passes": passes, "silhouette": silhouette, "measured": latched.measured,
            "detected": latched.detected, "x": Mux(latched.detected, x, 0),
            "y": Mux(latched.detected, y, 0), "wing": latched.wing, "prediction": prediction})
        m.d.comb += encoder.result.eq(record)

        event = decoder.events
        request = encoder.i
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
                            m.d.sync += cfg.eq(decoder.config)
                        m.next = _State.RESTART
                with m.Elif(event.valid & (kind == EventKind.FRAME)):
                    m.d.comb += event.ready.eq(1)
                    m.d.sync += [sky.eq(sky_now), roi_window.eq(cut), got.eq(0),
                                 gate.eq(Mux(tracking, cut.as_value(),
                                             Cat(C(0, len(gate.x)), C(0, len(gate.y)),
                                                 head.width[:len(gate.w)],
                                                 sky_now[:len(gate.h)])))]
                    m.next = _State.FRAME

            with m.State(_State.RESTART):
                m.d.comb += restart.eq(1)
                m.d.sync += [frame.eq(0), window.eq(0), tracking.eq(0), confirmed.eq(0),
                             history.eq(0), sky_known.eq(0)]
                m.next = _State.IDLE

            with m.State(_State.FRAME):
                verdict = event.valid & ((event.p.kind == EventKind.COMMIT)
                                         | (event.p.kind == EventKind.DROP))
                with m.If(got.all() & verdict):
                    with m.If(event.p.kind == EventKind.DROP):
                        m.next = _State.DROP
                    with m.Elif(measured):
                        m.d.comb += [divider.start.eq(1),
                                     divider.numerator.eq(silhouette_numerator(silhouette.sum_x)),
                                     divider.denominator.eq(n_pixels << 1)]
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
                    m.d.comb += [divider.start.eq(1),
                                 divider.numerator.eq(silhouette_numerator(silhouette.sum_y)),
                                 divider.denominator.eq(n_pixels << 1)]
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
                    m.d.sync += [frame.eq(frame + 1), tracking.eq(still),
                                 confirmed.eq(new_confirmed), history.eq(new_history),
                                 window.eq(Mux(still | (blob.count != 0), next_window.as_value(),
                                               0))]
                    with m.If(cfg.sky_density != 0):
                        m.d.sync += [sky_known.eq(1), sky_estimate.eq(limit_seen)]
                    m.next = _State.IDLE
        return m


def _bits(m, source, sink, start, stop):
    """Connect ``source`` to ``sink`` beat for beat, the sink's pixel being bits
    ``start:stop`` of the source's."""
    map_beats(m, source, sink)
    m.d.comb += sink.p.data[0].eq(source.p.data[0][start:stop])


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
