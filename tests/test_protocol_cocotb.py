"""The packet decoder and the record encoder in Verilator through cocotb, against the golden
device: every kind of damaged stream, random gaps on every port, three seeds."""

import json

import numpy as np
import pytest

from lanner.golden.gray import gray
from lanner.golden.protocol import RESULT
from lanner.rtl.protocol import PacketDecoder, RecordEncoder, RecordKind
from lanner.sim import runner
from lanner.sim.testbench import protocol as testbench
from mismatch import cocotb_fails_at
from packet_streams import packet_stream

MODULE = "lanner.sim.testbench.protocol"
MAX_SIDE = 64


@pytest.fixture(scope="module")
def decoder_build(build_root):
    return runner.build(PacketDecoder(testbench.decoder_build(MAX_SIDE)),
                        "decoder", build_root / "decoder")


def _decoder_run(build, run_dir, seed, wrong_pixel=None, **extra):
    """``wrong_pixel``: (packet, row, column) of a sent pixel to expect off by one."""
    data, sent = packet_stream(seed, count=40, max_width=MAX_SIDE)
    frames = {seq: (gray(f) if f.ndim == 3 else f).tolist() for seq, f in sent.items()}
    if wrong_pixel:
        seq, row, column = wrong_pixel
        frames[seq][row][column] ^= 1
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "input.bin").write_bytes(data)
    (run_dir / "frames.json").write_text(json.dumps(frames))
    runner.run(build, MODULE, "byte_streams",
               {"seeds": [1, 2, 3], "max_side": MAX_SIDE,
                "input": str(run_dir / "input.bin"), "frames": str(run_dir / "frames.json"),
                **extra}, run_dir)


@pytest.mark.parametrize("stream", [1, 2])
def test_decoder_cocotb(decoder_build, build_root, stream):
    _decoder_run(decoder_build, build_root / "decoder" / f"stream{stream}", stream)


@pytest.mark.parametrize("wrong, message", [
    (dict(flip=5), "record 5: expected"),
    (dict(wrong_pixel=(12, 4, 2)), "frame of packet 12, row 4, column 2: expected"),
])
def test_decoder_cocotb_wrong_expectation_fails(decoder_build, build_root, wrong, message):
    run_dir = build_root / "decoder" / f"wrong_{next(iter(wrong))}"
    with cocotb_fails_at(message, run_dir):
        _decoder_run(decoder_build, run_dir, 1, **wrong)


def test_encoder_cocotb(build_root):
    build = runner.build(RecordEncoder(testbench.decoder_build(MAX_SIDE)), "encoder",
                         build_root / "encoder")
    rng = np.random.default_rng(3)
    requests = []
    for n in range(12):
        kind = list(RecordKind)[n % len(RecordKind)]
        requests.append([int(kind), int(rng.integers(0, 1 << 16)), int(rng.integers(1, 9)),
                         int(rng.integers(0, 1 << 32)),
                         rng.integers(0, 256, RESULT.size, dtype=np.uint8).tobytes().hex()])
    runner.run(build, MODULE, "records",
               {"seeds": [1, 2, 3], "requests": requests, "max_side": MAX_SIDE},
               build_root / "encoder" / "records")
