# amaranth: UnusedElaboratable=no
"""The gateware's packet decoder and record encoder against the golden device, in Amaranth's
simulator: every damaged-stream rule, random gaps on every stream, several seeds."""

import random

import numpy as np
import pytest
from amaranth.hdl import Value

from lanner.golden.build import config_values
from lanner.golden.gray import gray
from lanner.golden.fields import CONFIG_FIELDS, WIRE, limits
from lanner.golden.protocol import (CONFIG, RESULT, PacketType, RecordType, config_packet, packet,
                                    split_records)
from lanner.rtl.protocol import (EventKind, PacketDecoder, RecordEncoder, RecordKind,
                                 config_layout, event_layout)
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import receive, run_simulation, send, waveform_on_failure
from lanner.sim.frames import seed_gaps, unpack
from lanner.sim.testbench.protocol import (as_records, check_decoded, decoder_build, encoded,
                                           golden_records, pixel_frames)
from packet_streams import CONFIGS, packet_stream

MAX_SIDE = 64
BUILD = decoder_build(MAX_SIDE)


def decode(data, seed, gaps=(0.3, 0.3), vcd=None):
    """Run bytes through the decoder: its events (each with the config it showed) and frames."""
    dut = PacketDecoder(BUILD)
    events, beats, sent = [], [], []

    async def source(ctx):
        await send(ctx, dut.i, 8, list(data), random.Random(seed), gaps[0])
        sent.append(True)

    def sink(port, extra, found, rng):
        # Takes beats until the input is all sent and the port has been idle for a while.
        async def run(ctx):
            idle = 0
            while not sent or idle < 200:
                ready = rng.random() >= gaps[1]
                ctx.set(port.ready, ready)
                _, _, valid, payload, side = await ctx.tick().sample(
                    port.valid, Value.cast(port.payload), extra)
                idle = 0 if (ready and valid) or not sent else idle + 1
                if ready and valid:
                    found.append((payload, side))
        return run

    run_simulation(dut, sink(dut.events, dut.config.as_value(), events, random.Random(seed + 1)),
                   sink(dut.pixels, dut.config.as_value(), beats, random.Random(seed + 2)),
                   background=[source], vcd=vcd)
    return ([(unpack(event_layout, e), c) for e, c in events],
            pixel_frames([unpack(pixel_layout(8), payload) for payload, _ in beats]))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_decoder_follows_the_golden_device(seed, tmp_path):
    data, sent = packet_stream(seed, count=20, max_width=MAX_SIDE)
    gray_sent = {seq: (gray(f) if f.ndim == 3 else f).tolist() for seq, f in sent.items()}
    expected = golden_records(data, BUILD)
    waveform_on_failure(
        lambda vcd: decode(data, seed, seed_gaps(seed, full_rate=True), vcd),
        tmp_path / "decoder.vcd",
        check=lambda got: check_decoded(expected, [e for e, _ in got[0]], got[1], gray_sent))


def test_decoder_shows_each_configuration_field():
    data = b"".join(config_packet(config, n) for n, config in enumerate(CONFIGS))
    events, _ = decode(data, seed=5)
    shown = [config for event, config in events if EventKind(event["kind"]) == EventKind.CONFIG]
    assert len(shown) == len(CONFIGS)
    for config, value in zip(CONFIGS, shown):
        # The host's packing, decoded by the gateware: every field of the table, by name.
        assert unpack(config_layout, value) == config_values(config)


def edge_configurations(build):
    """Configuration payloads with one field at an end of its range or one past it (where its
    wire type holds that), the others at the build's defaults."""
    base = config_values(build.config)
    payloads = []
    for field in CONFIG_FIELDS:
        _, wire_low, wire_high = WIRE[field.wire]
        low, high = limits(field, {**build.sizes(), **base})
        for value in sorted({low - 1, low, low + 1, high - 1, high, high + 1}):
            if wire_low <= value <= wire_high:
                values = {**base, field.name: value}
                payloads.append(CONFIG.pack(*(values[f.name] for f in CONFIG_FIELDS)))
    return payloads


def test_decoder_checks_every_field_as_the_golden_device_does():
    """The validators made from the table, in gateware and in golden, agree at every edge."""
    payloads = edge_configurations(BUILD)
    data = b"".join(packet(PacketType.CONFIG, p, seq) for seq, p in enumerate(payloads))
    events, _ = decode(data, seed=4)
    expected = golden_records(data, BUILD)
    assert as_records([e for e, _ in events]) == expected
    kinds = [kind for kind, *_ in expected]
    assert len(kinds) == len(payloads) > 80
    assert kinds.count(RecordType.ACK) > 40 and kinds.count(RecordType.ERROR) > 20


def encode(requests, seed, gap=0.3):
    """Run (kind, seq, code, detail, result bytes) requests through the encoder; its bytes."""
    dut = RecordEncoder(BUILD)
    out = []

    async def source(ctx):
        rng = random.Random(seed)
        for kind, seq, code, detail, result in requests:
            ctx.set(dut.result, int.from_bytes(result, "little"))
            await send(ctx, dut.i, dut.i.p.shape(),
                       [{"kind": kind, "seq": seq, "code": code, "detail": detail}], rng, gap)

    async def sink(ctx):
        out.extend(await receive(ctx, dut.o, 8, 10 ** 9, random.Random(seed + 1), gap,
                                 idle_limit=200))

    run_simulation(dut, sink, background=[source])
    return bytes(out)


@pytest.mark.parametrize("seed", [1, 2])
def test_encoder_writes_golden_records(seed):
    rng = np.random.default_rng(seed)
    requests, expected = [], b""
    for n in range(8):
        seq = int(rng.integers(0, 1 << 16))
        result = rng.integers(0, 256, RESULT.size, dtype=np.uint8).tobytes()
        code, detail = int(rng.integers(1, 9)), int(rng.integers(0, 1 << 32))
        kind = list(RecordKind)[n % len(RecordKind)]
        requests.append((kind, seq, code, detail, result))
        expected += encoded(kind, seq, code, detail, result, BUILD)
    got = encode(requests, seed)
    assert got == expected
    records, rest = split_records(got)            # every CRC right
    assert [kind for kind, _, _ in records] == [RecordType[k.name] for k, *_ in requests]
    assert not rest
