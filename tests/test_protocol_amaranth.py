# amaranth: UnusedElaboratable=no
"""The gateware's packet decoder and record encoder against the golden device, in Amaranth's
simulator: every damaged-stream rule, random gaps on every stream, several seeds."""

import random
import struct

import numpy as np
import pytest
from amaranth.hdl import Value
from amaranth.sim import Simulator

from lanner.golden.gray import gray
from lanner.golden.protocol import RECORD_HEADER, RESULT, config_packet, crc16
from lanner.rtl.protocol import (EventKind, PacketDecoder, RecordEncoder, RecordKind,
                                 config_layout, event_layout)
from lanner.rtl.stream import pixel_layout
from lanner.sim.amaranth_stream import receive, send
from lanner.sim.frames import unpack
from lanner.sim.testbench.protocol import check_decoded, encoded, golden_records, pixel_frames
from packet_streams import CONFIGS, packet_stream

MAX_SIDE = 64


def decode(data, seed, gaps=(0.3, 0.3), vcd=None):
    """Run bytes through the decoder: its events (each with the config it showed) and frames."""
    dut = PacketDecoder(max_width=MAX_SIDE, max_height=MAX_SIDE, max_window=15)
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

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(source, background=True)
    sim.add_testbench(sink(dut.events, dut.config.as_value(), events, random.Random(seed + 1)))
    sim.add_testbench(sink(dut.pixels, dut.config.as_value(), beats, random.Random(seed + 2)))
    if vcd is None:
        sim.run()
    else:
        with sim.write_vcd(str(vcd)):
            sim.run()
    return ([(unpack(event_layout, e), c) for e, c in events],
            pixel_frames([unpack(pixel_layout(8), payload) for payload, _ in beats]))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_decoder_follows_the_golden_device(seed, tmp_path):
    data, sent = packet_stream(seed, count=20, max_width=MAX_SIDE)
    events, frames = decode(data, seed, gaps=[(0.3, 0.3), (0.6, 0.1), (0.1, 0.6), (0.0, 0.0)][seed % 4])
    gray_sent = {seq: (gray(f) if f.ndim == 3 else f).tolist() for seq, f in sent.items()}
    try:
        check_decoded(golden_records(data, MAX_SIDE), [e for e, _ in events], frames, gray_sent)
    except AssertionError as mismatch:
        decode(data, seed, vcd=tmp_path / "decoder.vcd")
        raise AssertionError(f"{mismatch} (waveform: {tmp_path / 'decoder.vcd'})") from None


def test_decoder_shows_each_configuration_field():
    data = b"".join(config_packet(config, n) for n, config in enumerate(CONFIGS))
    events, _ = decode(data, seed=5)
    shown = [config for event, config in events if EventKind(event["kind"]) == EventKind.CONFIG]
    assert len(shown) == len(CONFIGS)
    for config, value in zip(CONFIGS, shown):
        fields = unpack(config_layout, value)
        k = config.kalman
        assert fields == {
            "k_g": config.k_g, "c_g": config.c_g, "polarity": config.polarity, "k_r": config.k_r,
            "c_r": config.c_r, "margin": config.margin, "max_passes": config.max_passes,
            "blob_max": config.blob_max, "blob_min": config.blob_min,
            "sky_margin": config.sky_margin, "sky_density": config.sky_density,
            "confirm_n": config.confirm_n, "confirm_m": config.confirm_m, "q": k.q,
            "q_wing": k.q_wing, "r": k.r, "r_wing": k.r_wing, "v_var": k.v_var,
            "miss_limit": k.miss_limit}


def encode(requests, seed, gap=0.3):
    """Run (kind, seq, code, detail, result bytes) requests through the encoder; its bytes."""
    dut = RecordEncoder()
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

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(source, background=True)
    sim.add_testbench(sink)
    sim.run()
    return bytes(out)


@pytest.mark.parametrize("seed", [1, 2])
def test_encoder_writes_golden_records(seed):
    rng = np.random.default_rng(seed)
    requests, expected = [], b""
    for n in range(6):
        seq = int(rng.integers(0, 1 << 16))
        result = rng.integers(0, 256, RESULT.size, dtype=np.uint8).tobytes()
        code, detail = int(rng.integers(1, 9)), int(rng.integers(0, 1 << 32))
        kind = [RecordKind.RESULT, RecordKind.ACK, RecordKind.ERROR][n % 3]
        requests.append((kind, seq, code, detail, result))
        expected += encoded(kind, seq, code, detail, result)
    got = encode(requests, seed)
    assert got == expected
    assert struct.unpack("<H", got[-2:])[0] == crc16(got[:-2][-(RECORD_HEADER.size + 5):])
