"""The device on its byte streams, the twin of :mod:`lanner.golden.top`.

Host bytes → :class:`~lanner.rtl.protocol.PacketDecoder` → the per-frame pipeline of
``docs/system.md`` (global threshold, then the local contrast on builds with it; gated centroid,
blob candidate, chosen by the local contrast's peak score on those builds, and sky limit; one ROI capture of gray and marks; ROI segmentation with recall,
through the same threshold and centroid once the frame is through them, and on builds with the
weights the silhouette's contrast-weighted sums) → :class:`~lanner.rtl.protocol.RecordEncoder` → record bytes,
equal byte for byte to :class:`lanner.golden.top.Device`'s.

The per-frame controller, :class:`~lanner.rtl.system.System` (the twin of
``golden.system.System``), takes the decoder's events and the kernels' per-frame results, runs
the measurement, the Kalman step, the confirmation and the choice of the next ROI, and gives the
kernels their configuration, ROI window and gate. The next frame's pixels wait until the record
is out (its ROI, gate and sky rows depend on it); the host's bytes wait in the USB buffer
meanwhile (``docs/top.md``, ``docs/hardware.md``).
"""

from amaranth.hdl import *
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from ..golden.build import Build
from ..golden.system import CONTRAST_CELL, CONTRAST_DISTANCE, SKY_DISTANCE
from .blobs import Blobs, SkyStepLimit
from .centroid import Centroid
from .contrast import LocalContrast
from .protocol import PacketDecoder, RecordEncoder
from .roi import RoiCapture
from .segment import RoiSegment
from .stream import Broadcast, FrameMerge, Register, map_beats, pixel_layout
from .system import System
from .threshold import Polarity, SharedThreshold
from .weighted import WeightedCentroid

__all__ = ["Top"]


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

        m.submodules.decoder = decoder = PacketDecoder(build)
        m.submodules.encoder = encoder = RecordEncoder(build)
        wiring.connect(m, wiring.flipped(self.i), decoder.i)
        wiring.connect(m, encoder.o, wiring.flipped(self.o))

        # --- the per-frame pipeline ---------------------------------------------------------------
        # One threshold for the frame and, once the frame is through, the gray ROI. The frame's
        # marks come out with their gray pixels, so one capture holds the ROI of both.
        # Every stream in here is well-formed by construction: the decoder makes each frame's
        # markers from its checked header, every stage after it its own from those. So the
        # kernels leave out their malformed-frame checks (docs/malformed.md).
        checks = dict(well_formed=True)
        m.submodules.threshold = threshold = SharedThreshold(max_width=width_max,
                                                             k=build.max_window, **checks)
        # Each pixel's mark (bit 0) and gray value (1-8), with the local contrast its score (9-16).
        score_bits = 8 if build.contrast else 0
        m.submodules.binary = binary = Broadcast(pixel_layout(9 + score_bits), 4)
        m.submodules.centroid = centroid = Centroid(max_width=width_max, max_height=height_max,
                                                    **checks)
        m.submodules.blobs = blobs = Blobs(max_width=width_max, max_height=height_max,
                                           score_bits=score_bits, **checks)
        m.submodules.sky = sky_limit = SkyStepLimit(max_width=width_max, max_height=height_max,
                                                    distance=SKY_DISTANCE, **checks)
        m.submodules.roi_capture = roi_capture = RoiCapture(bits=9, max_roi=roi,
                                                            max_width=width_max,
                                                            max_height=height_max,
                                                            **checks)
        # The ROI to the threshold, the recall's marker and, with the weights, their background.
        m.submodules.roi_split = roi_split = Broadcast(pixel_layout(9), 3 if build.weights else 2)
        m.submodules.segment = segment = RoiSegment(max_roi=roi, standalone=False, **checks)
        # The centroid takes the frame's marks, then the silhouette (never at once: the
        # silhouette needs the whole frame through first).
        m.submodules.centroid_in = centroid_in = FrameMerge(pixel_layout(1))
        # The decoder's pixel (a gray conversion after its replay ring) is registered before
        # the threshold (timing).
        m.submodules.pixels_reg = pixels_reg = Register(pixel_layout(8))
        wiring.connect(m, decoder.pixels, pixels_reg.i)
        wiring.connect(m, pixels_reg.o, threshold.i[0])
        if build.contrast:
            # The local contrast's marks join the threshold's in series: its input carries the
            # threshold's mark beside the gray pixel (docs/system.md step 2).
            m.submodules.contrast = contrast = LocalContrast(
                max_width=width_max, s=CONTRAST_CELL, d=CONTRAST_DISTANCE, marked=True,
                scored=True, **checks)
            wiring.connect(m, threshold.o0, contrast.i)
            wiring.connect(m, contrast.o, binary.i)
        else:
            wiring.connect(m, threshold.o0, binary.i)
        _bits(m, binary.o[0], centroid_in.i[0], 0, 1)
        _bits(m, binary.o[1], sky_limit.i, 1, 9)          # the gray levels: the sky limit's
        map_beats(m, binary.o[2], blobs.i)        # the mark and, with scores, the score
        m.d.comb += blobs.i.p.data[0].eq(Cat(binary.o[2].p.data[0][0],
                                             binary.o[2].p.data[0][9:]))
        if build.weights:
            # The silhouette to the centroid and to the weighted centroid's sums.
            m.submodules.weighted = weighted = WeightedCentroid(max_roi=roi, **checks)
            m.submodules.silhouette_split = silhouette_split = Broadcast(pixel_layout(1))
            wiring.connect(m, segment.silhouette, silhouette_split.i)
            wiring.connect(m, silhouette_split.o[0], centroid_in.i[1])
            wiring.connect(m, silhouette_split.o[1], weighted.silhouette)
            wiring.connect(m, roi_split.o[2], weighted.roi)
        else:
            wiring.connect(m, segment.silhouette, centroid_in.i[1])
        # The centroid's input is registered (timing: the Cynthion's critical path ran from the
        # threshold's handshake through the merge into the centroid's gate and sums); the
        # merge's source rides along in bit 1, so that each beat is gated as its source says.
        m.submodules.centroid_reg = centroid_reg = Register(pixel_layout(2))
        map_beats(m, centroid_in.o, centroid_reg.i)
        m.d.comb += centroid_reg.i.p.data[0].eq(Cat(centroid_in.o.p.data[0], centroid_in.source))
        _bits(m, centroid_reg.o, centroid.i, 0, 1)
        _bits(m, binary.o[3], roi_capture.i, 0, 9)
        wiring.connect(m, roi_capture.o, roi_split.i)
        _bits(m, roi_split.o[0], threshold.i[1], 1, 9)     # the gray ROI
        _bits(m, roi_split.o[1], segment.marker, 0, 1)     # the binary ROI, the recall's marker
        wiring.connect(m, threshold.o1, segment.mask)

        # --- the per-frame controller (docs/top.md, "The controller") -----------------------------
        m.submodules.system = system = System(build)
        wiring.connect(m, decoder.events, system.events)
        wiring.connect(m, system.records, encoder.i)
        m.d.comb += [system.header.eq(decoder.frame), system.new_config.eq(decoder.config),
                     encoder.result.eq(system.result)]
        for port, kernel_out in ((system.moments, centroid.o), (system.blob, blobs.o),
                                 (system.sky_limit, sky_limit.o),
                                 (system.captured, roi_capture.captured),
                                 (system.recall, segment.status)):
            wiring.connect(m, kernel_out, port)
        if build.weights:
            wiring.connect(m, weighted.o, system.weights)
        cfg = system.config
        m.d.comb += [
            threshold.window[0].eq(cfg.k_g), threshold.c[0].eq(cfg.c_g),
            threshold.polarity[0].eq(cfg.polarity),
            threshold.window[1].eq(cfg.k_r), threshold.c[1].eq(cfg.c_r),
            threshold.polarity[1].eq(Polarity.BOTH),
            segment.max_passes.eq(cfg.max_passes),
            blobs.max_side.eq(cfg.blob_max), blobs.min_count.eq(cfg.blob_min),
            sky_limit.step.eq(cfg.sky_step),
            roi_capture.window.eq(system.roi),
            blobs.gate.eq(system.gate), blobs.gate_en.eq(1), centroid.gate.eq(system.gate),
            centroid.gate_en.eq(~centroid_reg.o.p.data[0][1]),  # the silhouette: ungated
        ]
        if build.contrast:
            m.d.comb += [contrast.c_l.eq(cfg.c_l), contrast.polarity.eq(cfg.polarity_l)]
        return m


def _bits(m, source, sink, start, stop):
    """Connect ``source`` to ``sink`` beat for beat, the sink's pixel being bits
    ``start:stop`` of the source's."""
    map_beats(m, source, sink)
    m.d.comb += sink.p.data[0].eq(source.p.data[0][start:stop])

