"""Stream payloads: pixel lanes plus frame markers, like AXI4-Stream Video.

Every kernel port is an :class:`amaranth.lib.stream.Signature` whose payload is a
:func:`frame_layout`: the data of one beat plus three markers,

* ``sof`` — the beat holds the first pixel of a frame (AXI4-Stream Video's ``tuser``);
* ``eol`` — the beat holds the last pixel of a line (``tlast``);
* ``eof`` — the beat holds the last pixel of the frame (it also has ``eol`` set).

Frame geometry comes from the markers alone: the width from the first ``eol``, the height from
``eof``. ``eof`` lets a kernel with a vertical window finish a frame without waiting for the next
one. See ``docs/streams.md``.
"""

from amaranth.hdl import *
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

__all__ = ["frame_layout", "pixel_layout", "check_lanes", "map_beats", "Broadcast", "Register",
           "FrameMerge"]

LANES = (1, 2, 4)


def check_lanes(lanes):
    """Return ``lanes`` if it is a supported lane count, or raise ``ValueError``."""
    if lanes not in LANES or isinstance(lanes, bool):
        raise ValueError(f"Lane count must be one of {', '.join(map(str, LANES))}, not {lanes!r}")
    return lanes


def frame_layout(data_shape):
    """Layout of a beat carrying ``data_shape`` and the frame markers ``sof``, ``eol``, ``eof``."""
    return data.StructLayout({"data": data_shape, "sof": 1, "eol": 1, "eof": 1})


def pixel_layout(bits=8, lanes=1):
    """Layout of a pixel beat: ``lanes`` pixels of ``bits`` bits (lane 0 leftmost) and markers.

    Parameters
    ----------
    bits : int
        Bits per pixel: 8 for gray, 1 for binary images.
    lanes : int
        Pixels per beat: 1, 2 or 4. Frame widths are a multiple of it.
    """
    if not isinstance(bits, int) or bits <= 0:
        raise ValueError(f"Pixel width must be a positive integer, not {bits!r}")
    return frame_layout(data.ArrayLayout(unsigned(bits), check_lanes(lanes)))


def map_beats(m, source, sink):
    """Connect ``source`` to ``sink`` beat for beat, markers included, leaving the data to the
    caller: the handshake and frame markers of a combinational stage that transforms pixels."""
    m.d.comb += [
        sink.valid.eq(source.valid),
        source.ready.eq(sink.ready),
        sink.p.sof.eq(source.p.sof),
        sink.p.eol.eq(source.p.eol),
        sink.p.eof.eq(source.p.eof),
    ]


class Broadcast(wiring.Component):
    """One stream to several consumers, each taking every beat at its own pace.

    The input beat is released when every output has taken it; an output that has taken it
    shows ``valid`` low until the next beat (``valid`` never depends on ``ready``).

    Parameters
    ----------
    shape : ShapeLike
        Payload.
    count : int
        Number of outputs, at least 2.

    Members
    -------
    i : ``In(stream.Signature(shape))``
    o : ``Out(stream.Signature(shape)).array(count)``
    """

    def __init__(self, shape, count=2):
        if not isinstance(count, int) or count < 2:
            raise ValueError(f"Output count must be an integer of at least 2, not {count!r}")
        self._count = count
        super().__init__({
            "i": In(stream.Signature(shape)),
            "o": Out(stream.Signature(shape)).array(count),
        })

    def elaborate(self, platform):
        m = Module()
        taken = Signal(self._count)
        done = Cat(*(taken[n] | self.o[n].ready for n in range(self._count)))
        m.d.comb += self.i.ready.eq(done.all())
        for n, port in enumerate(self.o):
            m.d.comb += [port.payload.eq(self.i.payload), port.valid.eq(self.i.valid & ~taken[n])]
        with m.If(self.i.valid):
            m.d.sync += taken.eq(Mux(done.all(), 0, done))
        return m


class Register(wiring.Component):
    """A pipeline register on a stream: ``o`` is driven from flip-flops and ``i.ready`` too, so
    no combinational path crosses it either way; one beat per cycle, one cycle of latency.

    Parameters
    ----------
    shape : ShapeLike
        Payload.

    Members
    -------
    i : ``In(stream.Signature(shape))``
    o : ``Out(stream.Signature(shape))``
    """

    def __init__(self, shape):
        self._width = Shape.cast(shape).width
        super().__init__({"i": In(stream.Signature(shape)), "o": Out(stream.Signature(shape))})

    def elaborate(self, platform):
        m = Module()
        # A skid buffer in flip-flops: the output register, and a second register for the beat
        # that arrives while the output stalls; ``i.ready`` is "the second one is empty".
        out = Signal(self._width)
        out_valid = Signal()
        skid = Signal(self._width)
        skid_full = Signal()
        m.d.comb += [
            self.i.ready.eq(~skid_full),
            self.o.valid.eq(out_valid),
            Value.cast(self.o.payload).eq(out),
        ]
        with m.If(~out_valid | self.o.ready):
            with m.If(skid_full):
                m.d.sync += [out.eq(skid), out_valid.eq(1), skid_full.eq(0)]
            with m.Else():
                m.d.sync += [out.eq(Value.cast(self.i.payload)), out_valid.eq(self.i.valid)]
        with m.Elif(self.i.valid & ~skid_full):
            m.d.sync += [skid.eq(Value.cast(self.i.payload)), skid_full.eq(1)]
        return m


class FrameMerge(wiring.Component):
    """Frames of several streams into one, each frame whole: once a frame's first beat has
    gone, the other streams wait for its last (``eof``). The lowest-numbered waiting stream goes
    first.

    Parameters
    ----------
    shape : ShapeLike
        Payload, with frame markers (:func:`frame_layout`).
    count : int
        Number of inputs, at least 2.

    Members
    -------
    i : ``In(stream.Signature(shape)).array(count)``
    o : ``Out(stream.Signature(shape))``
    source : ``Out(range(count))``
        The input the beat on ``o`` comes from.
    """

    def __init__(self, shape, count=2):
        if not isinstance(count, int) or count < 2:
            raise ValueError(f"Input count must be an integer of at least 2, not {count!r}")
        self._count = count
        super().__init__({
            "i": In(stream.Signature(shape)).array(count),
            "o": Out(stream.Signature(shape)),
            "source": Out(range(count)),
        })

    def elaborate(self, platform):
        m = Module()
        locked = Signal()           # inside a frame of `owner`
        owner = Signal.like(self.source)
        first_waiting = owner       # any value: nothing waits
        for n in reversed(range(self._count)):
            first_waiting = Mux(self.i[n].valid, n, first_waiting)
        m.d.comb += self.source.eq(Mux(locked, owner, first_waiting))
        chosen = Array(self.i)[self.source]
        m.d.comb += [self.o.valid.eq(chosen.valid), self.o.payload.eq(chosen.payload)]
        for n, port in enumerate(self.i):
            m.d.comb += port.ready.eq((self.source == n) & self.o.ready)
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += [owner.eq(self.source), locked.eq(~self.o.p.eof)]
        return m
