"""3×3 binary morphology kernels, the twins of :mod:`lanner.golden.morph`."""

from amaranth.hdl import *
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from .stream import check_lanes, map_beats, pixel_layout
from .window import WindowGenerator, check_max_width

__all__ = ["Morph", "OPERATIONS"]

OPERATIONS = ("dilate", "erode", "close")


class _Window3(wiring.Component):
    """One 3×3 dilation or erosion stage on a binary stream."""

    def __init__(self, *, operation, max_width, lanes, well_formed):
        self._well_formed = well_formed
        self._operation = operation
        self._max_width = max_width
        self._lanes = lanes
        super().__init__({
            "i": In(stream.Signature(pixel_layout(1, lanes))),
            "o": Out(stream.Signature(pixel_layout(1, lanes))),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.window = window = WindowGenerator(unsigned(1), k=3, max_width=self._max_width,
                                                       lanes=self._lanes,
                                                       well_formed=self._well_formed)
        wiring.connect(m, wiring.flipped(self.i), window.i)
        map_beats(m, window.o, wiring.flipped(self.o))
        m.d.comb += self.error.eq(window.error)
        for lane in range(self._lanes):
            bits = window.o.p.data[lane].as_value()
            # Replicating the border is exact here: in a 3×3 window every replicated pixel is a
            # copy of one already inside it, so it changes neither the OR nor the AND.
            m.d.comb += self.o.p.data[lane].eq(bits.any() if self._operation == "dilate" else bits.all())
        return m


class Morph(wiring.Component):
    """3×3 square dilation, erosion or closing of a binary stream, pixels outside ignored.

    Bit-exact with :func:`lanner.golden.dilate`, :func:`~lanner.golden.erode` and
    :func:`~lanner.golden.close`. Closing is a dilation stage followed by an erosion stage.

    Parameters
    ----------
    operation : str
        ``"dilate"``, ``"erode"`` or ``"close"``.
    max_width : int
        Widest frame accepted, in pixels (a multiple of ``lanes``).
    lanes : int
        Pixels per beat: 1, 2 or 4.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(pixel_layout(1, lanes)))``
        Binary pixels.
    o : ``Out(stream.Signature(pixel_layout(1, lanes)))``
        The result, same geometry and markers.
    error : ``Out(1)``
        Strobe: one cycle for each malformed input frame (``docs/malformed.md``).
    """

    def __init__(self, *, operation, max_width, lanes=1, well_formed=False):
        self._well_formed = well_formed
        if operation not in OPERATIONS:
            raise ValueError(f"Operation must be one of {', '.join(OPERATIONS)}, not {operation!r}")
        self._operation = operation
        self._lanes = check_lanes(lanes)
        self._max_width = check_max_width(max_width, lanes)
        super().__init__({
            "i": In(stream.Signature(pixel_layout(1, lanes))),
            "o": Out(stream.Signature(pixel_layout(1, lanes))),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        stages = ["dilate", "erode"] if self._operation == "close" else [self._operation]
        previous = wiring.flipped(self.i)
        errors = []
        for n, operation in enumerate(stages):
            stage = _Window3(operation=operation, max_width=self._max_width, lanes=self._lanes,
                             well_formed=self._well_formed)
            m.submodules[f"{operation}"] = stage
            wiring.connect(m, previous, stage.i)
            previous = stage.o
            errors.append(stage.error)
        wiring.connect(m, previous, wiring.flipped(self.o))
        m.d.comb += self.error.eq(Cat(*errors).any())
        return m
