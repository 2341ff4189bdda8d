"""The frame protocol on byte streams, the twin of :mod:`lanner.golden.protocol`.

:class:`PacketDecoder` turns host bytes into events, frame pixels and configurations, following
the golden device's rules (:mod:`lanner.golden.top`, ``docs/protocol.md``) byte for byte: the
hunt for the magic, the header CRC, the header checks, the skipped payload of a rejected header,
the trailer. :class:`RecordEncoder` turns record requests into record bytes with their CRC.
Both are little-endian throughout, like the wire format.
"""

import binascii

from amaranth.hdl import *
from amaranth.lib import data, enum, memory, stream, wiring
from amaranth.lib.wiring import In, Out

from ..golden import fields
from ..golden.build import Build
from ..golden.protocol import (CONFIG, END, ERROR_PAYLOAD, HEADER, INFO, MAGIC, NO_SEQ,
                               RECORD_HEADER, RESULT, TRAILER, VERSION, Error, PacketType,
                               PixelFormat, RecordType, encode_info)
from .compare import at_least, at_most, greater_than, less_than
from .gray import gray
from .stream import pixel_layout

__all__ = ["PacketDecoder", "RecordEncoder", "EventKind", "event_layout", "header_layout",
           "config_layout", "record_layout", "RecordKind", "crc16_byte", "MAX_PAYLOAD"]

# Header bytes 4..19 (the magic is matched, not stored), in wire order.
header_layout = data.StructLayout({
    "kind": 8, "format": 8, "seq": 16, "width": 16, "height": 16, "horizon": signed(16),
    "length": 32, "crc": 16,
})



def field_shape(field):
    """The Amaranth shape of a :class:`~lanner.golden.fields.Field`'s wire type."""
    return signed(field.bits) if field.signed else unsigned(field.bits)


# The configuration payload, field for field as protocol.CONFIG packs it.
config_layout = data.StructLayout({field.name: field_shape(field)
                                   for field in fields.CONFIG_FIELDS})
assert header_layout.size == 8 * (HEADER.size - len(MAGIC)) and config_layout.size == 8 * CONFIG.size


class EventKind(enum.Enum, shape=3):
    """What the decoder tells the device, in stream order."""
    ERROR = 0       # an error record: ``code``, ``seq``, ``detail``
    FRAME = 1       # a usable frame header (see ``frame``); its pixels follow on ``pixels``
    COMMIT = 2      # the frame's trailer is good: its results stand
    DROP = 3        # the frame's trailer is bad: it leaves no trace (a BAD_TRAILER record)
    CONFIG = 4      # a good configuration (see ``config``): apply it and restart; ACK
    RESET = 5       # restart; ACK
    INFO = 6        # an INFO record


event_layout = data.StructLayout({"kind": EventKind, "code": 8, "seq": 16, "detail": 32})

MAX_PAYLOAD = RESULT.size
# The record request: its payload bytes are those of `result` for a RESULT, `code` and
# `detail` (protocol.ERROR_PAYLOAD) for an ERROR, the build's for an INFO, none for an ACK.
record_layout = data.StructLayout({"kind": 2, "seq": 16, "code": 8, "detail": 32})


class RecordKind(enum.IntEnum, shape=2):
    RESULT = 0
    ACK = 1
    ERROR = 2
    INFO = 3


def _crc16_terms():
    """Which bits of (crc, byte) each bit of the next CRC XORs: the byte step is linear."""
    # Symbolic run of the bitwise algorithm; a bit is the set of inputs it XORs
    # (0-15: crc, 16-23: byte).
    value = [{n} for n in range(16)]
    for n in range(8):
        value[8 + n] = value[8 + n] ^ {16 + n}
    for _ in range(8):
        top = value[15]
        value = [set()] + value[:15]
        for n in range(16):
            if 0x1021 >> n & 1:
                value[n] = value[n] ^ top
    return [sorted(bit) for bit in value]


_CRC16_TERMS = _crc16_terms()


def crc16_byte(crc, byte):
    """CRC-16/CCITT-FALSE of ``crc`` extended by one byte (MSB first, polynomial 0x1021).

    One XOR per output bit over the bits it depends on, so the expression stays flat.
    """
    bits = Cat(crc, byte)
    return Cat(*(Cat(*(bits[n] for n in terms)).xor() for terms in _CRC16_TERMS))


_CRC_MAGIC = binascii.crc_hqx(MAGIC, 0xFFFF)
_RING = 32              # replay ring: the longest rewind is a header's last 19 bytes


def _le(value):
    """An int's little-endian bytes as a constant of their width."""
    return C(int.from_bytes(value, "little"), 8 * len(value))


class _State(enum.Enum, shape=3):
    HUNT = 0
    HEADER = 1
    CHECK = 2
    SKIP = 3
    PAYLOAD = 4
    TRAILER = 5
    VERDICT = 6
    OTHER_VERSION = 7


class PacketDecoder(wiring.Component):
    """Host bytes to events, pixels and configurations.

    Bytes the decoder must look at again (a header whose CRC failed, a trailer that was not
    one) replay from a small ring of the bytes it took, so the input is read exactly once. It
    stops taking bytes while an event waits, so events and the records they cause keep stream
    order.

    Parameters
    ----------
    build : Build
        Its largest frame (a larger header is OVERSIZE) and window (a configuration beyond it
        is BAD_CONFIG).

    Members
    -------
    i : ``In(stream.Signature(8))``
        Host bytes.
    events : ``Out(stream.Signature(event_layout))``
        One per error, usable frame header, frame verdict, configuration or reset.
    pixels : ``Out(stream.Signature(pixel_layout(8)))``
        Gray pixels of the frame announced by the last FRAME event, with frame markers (BGR24
        converted as :func:`lanner.golden.gray.gray` does).
    frame : ``Out(header_layout)``
        The last header: valid with a FRAME event and until its verdict.
    config : ``Out(config_layout)``
        The last configuration payload: valid with a CONFIG event.
    """

    def __init__(self, build):
        if not isinstance(build, Build):
            raise ValueError(f"build must be a Build, not {build!r}")
        self._build = build
        super().__init__({
            "i": In(stream.Signature(8)),
            "events": Out(stream.Signature(event_layout)),
            "pixels": Out(stream.Signature(pixel_layout(8))),
            "frame": Out(header_layout),
            "config": Out(config_layout),
        })

    def _config_ok(self, c):
        """Every field of ``c`` within its range of :data:`~lanner.golden.fields.CONFIG_FIELDS`
        (the checks the wire type makes already left out)."""
        bounds = {**self._build.sizes(),
                  **{field.name: c[field.name] for field in fields.CONFIG_FIELDS}}
        terms = []
        for field in fields.CONFIG_FIELDS:
            value = c[field.name]
            _, wire_low, wire_high = fields.WIRE[field.wire]
            low, high = fields.limits(field, bounds)
            if field.odd:
                terms.append(value[0])
            if isinstance(low, int):
                if low > wire_low:
                    terms.append(at_least(value, low))
            else:
                terms.append(value >= low)
            if isinstance(high, int):
                if high < wire_high:
                    terms.append(at_most(value, high))
            else:
                terms.append(value <= high)
        return Cat(*terms).all()

    def elaborate(self, platform):
        m = Module()
        m.submodules.ring = ring = memory.Memory(shape=8, depth=_RING, init=[])
        ring_r = ring.read_port(domain="comb")
        ring_w = ring.write_port()

        # The byte source: replayed bytes first, then the input.
        rd = Signal(range(_RING))
        wr = Signal(range(_RING))
        replay = Signal()
        want = Signal()
        take = Signal()
        byte = Signal(8)
        m.d.comb += [
            replay.eq(rd != wr),
            ring_r.addr.eq(rd),
            byte.eq(Mux(replay, ring_r.data, self.i.payload)),
            take.eq(want & (replay | self.i.valid)),
            self.i.ready.eq(want & ~replay),
            ring_w.addr.eq(wr),
            ring_w.data.eq(self.i.payload),
            ring_w.en.eq(take & ~replay),
        ]
        with m.If(take):
            m.d.sync += rd.eq(rd + 1)
            with m.If(~replay):
                m.d.sync += wr.eq(wr + 1)

        head = Signal(header_layout)
        staged = Signal(config_layout)
        m.d.comb += [self.frame.eq(head), self.config.eq(staged)]
        trailer = Signal(8 * TRAILER.size)
        matched = Signal(range(len(MAGIC) + 1))
        count = Signal(range(max(HEADER.size, TRAILER.size, CONFIG.size) + 1))
        skipped = Signal(32)            # bytes dropped while hunting, not yet reported
        # Payload bytes still to come, or bytes of a rejected packet still to drop.
        remaining = Signal(33)
        # The header's CRC, then the payload's: one CRC step serves both.
        crc = Signal(16)
        next_crc = crc16_byte(crc, byte)

        is_frame = head.kind == PacketType.FRAME
        is_config = head.kind == PacketType.CONFIG
        is_reset = head.kind == PacketType.RESET
        is_info = head.kind == PacketType.INFO
        bgr = head.format == PixelFormat.BGR24
        area = Signal(32)
        m.d.comb += area.eq(head.width * head.height)
        expected = Mux(is_frame, Mux(bgr, area + (area << 1), area),
                       Mux(is_config, CONFIG.size, 0))
        # The header's verdict, registered: the area product and the compares are a long path,
        # so CHECK waits a cycle for it (``settling``) after the last header byte (timing).
        problem = Signal(8)
        settling = Signal()
        good = Signal()                 # the trailer's verdict, registered
        config_ok = Signal()
        with m.If(~(is_frame | is_config | is_reset | is_info)):
            m.d.sync += problem.eq(Error.BAD_TYPE)
        with m.Elif(is_frame & greater_than(head.format, max(PixelFormat))):
            m.d.sync += problem.eq(Error.BAD_FORMAT)
        with m.Elif(is_frame & ((head.width == 0)
                                | greater_than(head.width, self._build.max_width)
                                | (head.height == 0)
                                | greater_than(head.height, self._build.max_height))):
            m.d.sync += problem.eq(Error.OVERSIZE)
        with m.Elif(head.length != expected):
            m.d.sync += problem.eq(Error.BAD_LENGTH)
        with m.Else():
            m.d.sync += problem.eq(0)

        # Frame pixels: column and row of the next one, B and G of a BGR pixel so far.
        col = Signal(16)
        row = Signal(16)
        channel = Signal(2)
        blue = Signal(8)
        green = Signal(8)
        last_col = col == head.width - 1
        pixels = self.pixels
        m.d.comb += [
            pixels.p.data[0].eq(Mux(bgr, gray(blue, green, byte), byte)),
            pixels.p.sof.eq((col == 0) & (row == 0)),
            pixels.p.eol.eq(last_col),
            pixels.p.eof.eq(last_col & (row == head.height - 1)),
        ]

        event = self.events.p

        def error(code, seq=NO_SEQ, detail=0):
            return [event.kind.eq(EventKind.ERROR), event.code.eq(code), event.seq.eq(seq),
                    event.detail.eq(detail)]

        def hunt():
            return [matched.eq(0)]

        with m.FSM():
            with m.State(_State.HUNT):
                m.d.comb += want.eq(1)
                with m.If(take):
                    with m.If(matched == len(MAGIC) - 1):
                        # Any byte after the prefix ends a magic: its version.
                        with m.If(byte == VERSION):
                            m.d.sync += [count.eq(len(MAGIC)), crc.eq(_CRC_MAGIC)]
                            m.next = _State.HEADER
                        with m.Else():
                            m.next = _State.OTHER_VERSION
                    with m.Elif(byte == Array(MAGIC)[matched]):
                        m.d.sync += matched.eq(matched + 1)
                    with m.Else():
                        # The magic has no repeated byte: a mismatch can only restart at its first.
                        restart = byte == MAGIC[0]
                        m.d.sync += [skipped.eq(skipped + matched + ~restart),
                                     matched.eq(restart)]

            with m.State(_State.OTHER_VERSION):
                # Its header may be laid out otherwise: say so and hunt on after its magic.
                m.d.comb += self.events.valid.eq(1)
                with m.If(skipped != 0):
                    m.d.comb += error(Error.RESYNC, detail=skipped)
                    with m.If(self.events.ready):
                        m.d.sync += skipped.eq(0)
                with m.Else():
                    m.d.comb += error(Error.BAD_VERSION, detail=VERSION)
                    with m.If(self.events.ready):
                        m.d.sync += hunt()
                        m.next = _State.HUNT

            with m.State(_State.HEADER):
                m.d.comb += want.eq(1)
                with m.If(take):
                    m.d.sync += [
                        head.as_value().word_select((count - len(MAGIC))[:4], 8).eq(byte),
                        count.eq(count + 1),
                    ]
                    with m.If(less_than(count, HEADER.size - 2)):
                        m.d.sync += crc.eq(next_crc)
                    with m.If(count == HEADER.size - 1):
                        m.d.sync += settling.eq(1)
                        m.next = _State.CHECK

            with m.State(_State.CHECK):
                m.d.comb += self.events.valid.eq(~settling)
                with m.If(settling):
                    m.d.sync += settling.eq(0)
                with m.Elif(skipped != 0):
                    m.d.comb += error(Error.RESYNC, detail=skipped)
                    with m.If(self.events.ready):
                        m.d.sync += skipped.eq(0)
                with m.Elif(crc != head.crc):
                    m.d.comb += error(Error.HEADER_CRC)
                    with m.If(self.events.ready):
                        # Hunt again from the byte after the magic's first (which the golden
                        # device drops without counting it as skipped).
                        m.d.sync += rd.eq(rd - (HEADER.size - 1))
                        m.d.sync += hunt()
                        m.next = _State.HUNT
                with m.Elif(problem != 0):
                    m.d.comb += error(problem, head.seq,
                                      Mux(problem == Error.OVERSIZE,
                                          Cat(head.height, head.width), 0))
                    with m.If(self.events.ready):
                        m.d.sync += remaining.eq(head.length + TRAILER.size)
                        m.next = _State.SKIP
                with m.Else():
                    m.d.comb += [event.kind.eq(EventKind.FRAME), event.seq.eq(head.seq),
                                 self.events.valid.eq(is_frame)]
                    with m.If(self.events.ready | ~is_frame):
                        m.d.sync += [remaining.eq(head.length), crc.eq(0xFFFF), count.eq(0),
                                     col.eq(0), row.eq(0), channel.eq(0)]
                        with m.If(is_reset | is_info):
                            m.next = _State.TRAILER
                        with m.Else():
                            m.next = _State.PAYLOAD

            with m.State(_State.SKIP):
                m.d.comb += want.eq(1)
                with m.If(take):
                    m.d.sync += remaining.eq(remaining - 1)
                    with m.If(remaining == 1):
                        m.d.sync += hunt()
                        m.next = _State.HUNT

            with m.State(_State.PAYLOAD):
                pixel_out = is_frame & (~bgr | (channel == 2))
                m.d.comb += [
                    want.eq(~pixel_out | pixels.ready),
                    pixels.valid.eq(pixel_out & (replay | self.i.valid)),
                ]
                with m.If(take):
                    m.d.sync += [remaining.eq(remaining - 1), crc.eq(next_crc)]
                    with m.If(is_config):
                        m.d.sync += [staged.as_value().word_select(count, 8).eq(byte),
                                     count.eq(count + 1)]
                    with m.Elif(bgr & (channel != 2)):
                        m.d.sync += channel.eq(channel + 1)
                        with m.If(channel == 0):
                            m.d.sync += blue.eq(byte)
                        with m.Else():
                            m.d.sync += green.eq(byte)
                    with m.Else():
                        m.d.sync += [channel.eq(0), col.eq(Mux(last_col, 0, col + 1)),
                                     row.eq(row + last_col)]
                    with m.If(remaining == 1):
                        m.d.sync += count.eq(0)
                        m.next = _State.TRAILER

            with m.State(_State.TRAILER):
                m.d.comb += want.eq(1)
                with m.If(take):
                    m.d.sync += [trailer.word_select(count, 8).eq(byte), count.eq(count + 1)]
                    with m.If(count == TRAILER.size - 1):
                        m.d.sync += settling.eq(1)
                        m.next = _State.VERDICT

            with m.State(_State.VERDICT):
                # The trailer's and the configuration's checks are registered first, as the
                # header's are (timing): the controller branches on the event's kind.
                with m.If(settling):
                    m.d.sync += [settling.eq(0), good.eq(trailer == Cat(_le(END), crc)),
                                 config_ok.eq(self._config_ok(staged))]
                m.d.comb += [self.events.valid.eq(~settling), event.seq.eq(head.seq)]
                with m.If(is_frame):
                    m.d.comb += event.kind.eq(Mux(good, EventKind.COMMIT, EventKind.DROP))
                with m.Elif(~good):
                    m.d.comb += error(Error.BAD_TRAILER, head.seq)
                with m.Elif(is_reset):
                    m.d.comb += event.kind.eq(EventKind.RESET)
                with m.Elif(is_info):
                    m.d.comb += event.kind.eq(EventKind.INFO)
                with m.Elif(config_ok):
                    m.d.comb += event.kind.eq(EventKind.CONFIG)
                with m.Else():
                    m.d.comb += error(Error.BAD_CONFIG, head.seq)
                with m.If(self.events.valid & self.events.ready):
                    with m.If(~good):
                        # Hunt again from the trailer's first byte.
                        m.d.sync += rd.eq(rd - TRAILER.size)
                    m.d.sync += hunt()
                    m.next = _State.HUNT
        return m


class RecordEncoder(wiring.Component):
    """Record requests to record bytes: magic, seq, length, payload, CRC-16 of all before.

    A request stays valid, and its ``result`` stable, until the record's last byte has gone:
    the request is taken with that byte.

    Parameters
    ----------
    build : Build
        Whose INFO record the encoder sends (:func:`lanner.golden.protocol.encode_info`).

    Members
    -------
    i : ``In(stream.Signature(record_layout))``
    result : ``In(8 * RESULT.size)``
        The RESULT payload bytes (``lanner.golden.protocol.encode_record``), first byte in the
        least significant bits.
    o : ``Out(stream.Signature(8))``
        Record bytes.
    """

    def __init__(self, build):
        if not isinstance(build, Build):
            raise ValueError(f"build must be a Build, not {build!r}")
        self._info = encode_info(build)
        super().__init__({
            "i": In(stream.Signature(record_layout)),
            "result": In(8 * RESULT.size),
            "o": Out(stream.Signature(8)),
        })

    def elaborate(self, platform):
        m = Module()
        request = self.i.p
        # The request and ``result`` hold still until the last byte, so the bytes are selected
        # in place by their index: no copy of the 150-byte record, only a byte multiplexer.
        kinds = {RecordKind.RESULT: (RecordType.RESULT, RESULT.size),
                 RecordKind.ACK: (RecordType.ACK, 0),
                 RecordKind.ERROR: (RecordType.ERROR, ERROR_PAYLOAD.size),
                 RecordKind.INFO: (RecordType.INFO, INFO.size)}
        magic = Signal(32)
        length = Signal(16)
        with m.Switch(request.kind):
            for kind, (record_type, size) in kinds.items():
                with m.Case(kind):
                    m.d.comb += [magic.eq(_le(record_type.value)), length.eq(size)]
        header = Cat(magic, request.seq, length)
        total = RECORD_HEADER.size + length                                 # body bytes
        index = Signal(range(RECORD_HEADER.size + max(RESULT.size, INFO.size) + 2))
        offset = (index - RECORD_HEADER.size)[:len(index)]
        payload = Mux(request.kind == RecordKind.RESULT, self.result.word_select(offset, 8),
                      Mux(request.kind == RecordKind.INFO, _le(self._info).word_select(offset, 8),
                          Cat(request.code, request.detail).word_select(offset, 8)))
        busy = Signal()
        crc = Signal(16)
        body = Mux(less_than(index, RECORD_HEADER.size), header.word_select(index, 8), payload)
        last = index == total + 1
        in_body = (index != total) & ~last     # the index counts up to total + 1: no comparator
        value = Mux(in_body, body, Mux(index == total, crc[:8], crc[8:]))
        with m.If(~busy & self.i.valid):
            m.d.sync += [busy.eq(1), index.eq(0), crc.eq(0xFFFF)]
        m.d.comb += [
            self.o.valid.eq(busy),
            self.o.payload.eq(value),
            self.i.ready.eq(busy & self.o.ready & last),
        ]
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += index.eq(index + 1)
            with m.If(in_body):
                m.d.sync += crc.eq(crc16_byte(crc, value))
            with m.If(last):
                m.d.sync += busy.eq(0)
        return m
