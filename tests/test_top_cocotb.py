"""The gateware top in Verilator through cocotb: host bytes in, record bytes out, random gaps on
both sides, three seeds, equal to the golden device's bytes."""

import numpy as np
import pytest

from lanner.golden.protocol import config_packet, frame_packet, record, split_records
from lanner.golden.system import Config
from lanner.golden.top import Device
from lanner.host.bench import COCOTB_BUILD
from lanner.rtl.top import Top
from lanner.sim import runner
from mismatch import cocotb_fails_at
from packet_streams import packet_stream
from synthetic import moving_target

MODULE = "lanner.sim.testbench.top"
BUILD = COCOTB_BUILD           # lanner bench's: one Verilator build serves both


@pytest.fixture(scope="module")
def top_build():
    return runner.cached_build(Top, "top", BUILD)


def _run(top_build, build_root, name, data, flip=False):
    run_dir = build_root / "top" / name
    run_dir.mkdir(parents=True, exist_ok=True)
    expected = Device(BUILD).feed(data)
    if flip:
        # A bit of the first record's payload, under a good CRC: a golden record with a wrong
        # field, which the comparison must locate.
        (kind, seq, payload), *others = split_records(expected)[0]
        payload = bytearray(payload)
        payload[len(payload) // 2] ^= 1
        expected = record(kind, seq, bytes(payload)) + b"".join(record(*r) for r in others)
    (run_dir / "input.bin").write_bytes(data)
    (run_dir / "expected.bin").write_bytes(bytes(expected))
    runner.run(top_build, MODULE, "byte_streams",
               {"seeds": [1, 2, 3], "input": str(run_dir / "input.bin"),
                "expected": str(run_dir / "expected.bin")}, run_dir)
    return run_dir


def test_cached_build_keeps_the_executable_not_the_objects(top_build):
    """A cached build stays for every gateware version built; its scratch must not."""
    kept = {path.suffix for path in top_build.build_dir.iterdir()}
    assert (top_build.build_dir / "top").is_file() and not kept & {".gch", ".o", ".a"}


def test_top_tracks_under_backpressure(top_build, build_root):
    frames, _ = moving_target(frames=8, shape=(30, 48), start=(10.0, 12.0), speed=(2.0, 1.0))
    data = config_packet(Config(k_g=9, k_r=7), 0) + b"".join(
        frame_packet(f, n + 1) for n, f in enumerate(frames))
    _run(top_build, build_root, "track", data)


def test_top_damaged_stream_under_backpressure(top_build, build_root):
    data, _ = packet_stream(5, count=20, max_side=12, max_width=BUILD.max_width)
    _run(top_build, build_root, "damaged", data)


def test_top_mismatch_is_located_and_leaves_a_waveform(top_build, build_root):
    frames = [np.full((6, 9), 120, np.uint8)]
    with cocotb_fails_at("record 0 (packet 1), frame 0, field", build_root / "top" / "wrong"):
        _run(top_build, build_root, "wrong", b"".join(frame_packet(f, 1) for f in frames),
             flip=True)
