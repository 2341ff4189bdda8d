"""cocotb testbench of the packet decoder and the record encoder against the golden device.

Configuration: ``seeds``; for the decoder's ``byte_streams`` ``max_side`` (its build's largest
width and height), ``input`` (a file of host bytes), ``frames`` (a JSON file: each sent frame's
gray pixels by sequence number) and ``flip`` (a record to put wrong, for the must-fail test); for
the encoder's ``records`` ``requests`` (kind, seq, code, detail and result bytes in hex) and
``max_side`` (of :func:`decoder_build`, whose INFO record it sends).

The helpers that turn the decoder's events into the records they stand for are shared with the
Amaranth-simulator test (``tests/test_protocol_amaranth.py``).
"""

import json
from pathlib import Path

import cocotb
from cocotb.triggers import ClockCycles

from lanner.golden.build import Build
from lanner.golden.protocol import (ERROR_PAYLOAD, Error, RecordType, encode_info, record,
                                    split_records)
from lanner.golden.top import Device
from lanner.rtl.protocol import EventKind, RecordKind, event_layout, record_layout
from lanner.rtl.stream import pixel_layout

from .kernel import PortsTB

__all__ = ["decoder_build", "golden_records", "as_records", "pixel_frames", "check_decoded",
           "encoded"]


def decoder_build(max_side):
    """The build of the decoder testbenches: frames up to ``max_side`` square, windows to 15."""
    return Build(max_width=max_side, max_height=max_side, max_roi=8)


def golden_records(data, build):
    """(kind, seq, error code, detail) of every record the golden device of ``build`` gives for
    ``data``."""
    records, rest = split_records(Device(build).feed(data))
    assert not rest
    return [(kind, seq, *(ERROR_PAYLOAD.unpack(payload) if kind == RecordType.ERROR else (0, 0)))
            for kind, seq, payload in records]


def as_records(events):
    """The records the decoder's events (dicts of ``event_layout``) stand for; FRAME events
    stand for none."""
    kinds = {EventKind.COMMIT: RecordType.RESULT, EventKind.CONFIG: RecordType.ACK,
             EventKind.RESET: RecordType.ACK, EventKind.INFO: RecordType.INFO}
    found = []
    for event in events:
        kind = EventKind(event["kind"])
        if kind == EventKind.ERROR:
            found.append((RecordType.ERROR, event["seq"], event["code"], event["detail"]))
        elif kind == EventKind.DROP:
            found.append((RecordType.ERROR, event["seq"], Error.BAD_TRAILER, 0))
        elif kind != EventKind.FRAME:
            found.append((kinds[kind], event["seq"], 0, 0))
    return found


def pixel_frames(beats):
    """The pixel values of each frame (``sof`` to ``eof``) in the decoder's pixel beats."""
    frames, current = [], []
    for beat in beats:
        if beat["sof"]:
            current = []
        current.append(beat["data"][0])
        if beat["eof"]:
            frames.append(current)
    return frames


def check_decoded(expected, events, frames, sent):
    """The records the events stand for are ``expected``, and every committed frame's pixels are
    its gray pixels ``sent[seq]`` (rows) in raster order; an AssertionError naming the first
    difference."""
    got = as_records(events)
    for n, (want, have) in enumerate(zip(expected, got)):
        assert want == have, f"record {n}: expected {want}, got {have}"
    assert len(got) == len(expected), f"{len(got)} records, expected {len(expected)}"
    starts = [e["seq"] for e in events if EventKind(e["kind"]) == EventKind.FRAME]
    committed = {e["seq"] for e in events if EventKind(e["kind"]) == EventKind.COMMIT}
    assert committed and len(frames) >= len(committed), "no committed frame came out whole"
    for seq, pixels in zip(starts, frames):
        if seq not in committed:
            continue
        want = [value for row in sent[seq] for value in row]
        assert len(pixels) == len(want), f"frame of packet {seq}: {len(pixels)} pixels, " \
                                         f"expected {len(want)}"
        for n, (a, b) in enumerate(zip(want, pixels)):
            row, column = divmod(n, len(sent[seq][0]))
            assert a == b, f"frame of packet {seq}, row {row}, column {column}: expected {a}, " \
                           f"got {b}"


def encoded(kind, seq, code, detail, result, build):
    """The golden bytes of one record request to the encoder of ``build``."""
    if kind == RecordKind.RESULT:
        return record(RecordType.RESULT, seq, result)
    if kind == RecordKind.ACK:
        return record(RecordType.ACK, seq)
    if kind == RecordKind.INFO:
        return record(RecordType.INFO, seq, encode_info(build))
    return record(RecordType.ERROR, seq, ERROR_PAYLOAD.pack(code, detail))


async def _until_quiet(tb, cycles):
    """Wait until no sink has seen a transfer for ``cycles`` cycles."""
    counts = None
    while True:
        now = [len(sink.monitor.beats) for sink in tb.sinks.values()]
        if now == counts:
            return
        counts = now
        await ClockCycles(tb.dut.clk, cycles)


@cocotb.test()
async def byte_streams(dut):
    """Damaged and good packets under random gaps on the bytes, the events and the pixels: the
    golden device's records and every committed frame's pixels."""
    tb = PortsTB(dut, sources={"i": 8},
                 sinks={"events": event_layout, "pixels": pixel_layout(8)})
    data = Path(tb.cfg["input"]).read_bytes()
    sent = {int(seq): pixels for seq, pixels in json.loads(Path(tb.cfg["frames"]).read_text()).items()}
    expected = golden_records(data, decoder_build(tb.cfg["max_side"]))
    if "flip" in tb.cfg:
        kind, seq, code, detail = expected[tb.cfg["flip"]]
        expected[tb.cfg["flip"]] = (kind, seq ^ 1, code, detail)
    async for _ in tb.each_seed():
        tb.sources["i"].send(list(data))
        await tb.sources["i"].wait_idle(20 * len(data) + 1000)
        await _until_quiet(tb, 500)
        events = list(tb.sinks["events"].monitor.beats)
        beats = list(tb.sinks["pixels"].monitor.beats)
        for sink in tb.sinks.values():
            sink.monitor.beats.clear()
        check_decoded(expected, events, pixel_frames(beats), sent)
        await tb.settle()


@cocotb.test()
async def records(dut):
    """Result, ACK and error requests, random gaps on both sides: the golden records' bytes."""
    tb = PortsTB(dut, sources={"i": record_layout}, sinks={"o": 8})
    requests = [(RecordKind(kind), seq, code, detail, bytes.fromhex(result))
                for kind, seq, code, detail, result in tb.cfg["requests"]]
    expected = b"".join(encoded(*request, decoder_build(tb.cfg["max_side"]))
                        for request in requests)
    async for _ in tb.each_seed():
        for kind, seq, code, detail, result in requests:
            # The encoder reads `result` in place until the record's last byte is out, which is
            # when it takes the request.
            dut.result.value = int.from_bytes(result, "little")
            tb.sources["i"].send([{"kind": kind, "seq": seq, "code": code, "detail": detail}])
            await tb.sources["i"].wait_idle(10_000)
        got = bytes(await tb.sinks["o"].recv(len(expected), idle_limit=1000))
        for n, (want, have) in enumerate(zip(expected, got)):
            assert want == have, f"byte {n}: expected {want:#04x}, got {have:#04x}"
        assert len(got) == len(expected), f"{len(got)} bytes, expected {len(expected)}"
        await tb.settle()
