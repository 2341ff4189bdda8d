# amaranth: UnusedElaboratable=no
"""The stream plumbing of the top in Amaranth's simulator: the pipeline register keeps every
beat in order under random gaps on both sides and runs at one beat per cycle; the frame merge
passes whole frames of several streams, never interleaved; a frame position built for
well-formed streams shows them as the checking one does."""

import random

import pytest

from lanner.rtl.frame import FramePosition
from lanner.rtl.stream import FrameMerge, Register, pixel_layout
from lanner.sim.amaranth_stream import (receive, run_simulation, run_stream_kernel, send,
                                        waveform_on_failure)
from lanner.sim.frames import FrameMismatch, frame_beats

LAYOUT = pixel_layout(8)


def beats(count, seed):
    rng = random.Random(seed)
    return [{"data": [rng.randrange(256)], "sof": rng.random() < 0.1, "eol": rng.random() < 0.2,
             "eof": 0} for _ in range(count)]


@pytest.mark.parametrize("seed, gaps", [(1, (0.0, 0.0)), (2, (0.5, 0.0)), (3, (0.0, 0.5)),
                                        (4, (0.3, 0.6))])
def test_register_keeps_every_beat(seed, gaps):
    sent = beats(200, seed)
    got = run_stream_kernel(lambda: Register(LAYOUT), sent, in_layout=LAYOUT, out_layout=LAYOUT,
                            count=len(sent), seed=seed, gaps=gaps)
    assert got == sent


@pytest.mark.parametrize("gaps", [(0.0, 0.0), (0.6, 0.3)])
def test_surplus_beats_after_the_expected_count_are_returned(gaps):
    """A kernel that sends more than the test expects: ``receive`` returns the surplus, so the
    checker fails, instead of stopping at the expected count."""
    sent = beats(30, 5)
    got = run_stream_kernel(lambda: Register(LAYOUT), sent, in_layout=LAYOUT, out_layout=LAYOUT,
                            count=len(sent) - 2, seed=5, gaps=gaps)
    assert got == sent


def test_a_failed_check_repeats_the_run_with_a_waveform(tmp_path):
    """``waveform_on_failure``: a passing check runs once, without a waveform; a failing one runs
    the simulation again writing the waveform, and its error names the file."""
    sent, runs = beats(40, 6), []

    def run(vcd):
        runs.append(vcd)
        return run_stream_kernel(lambda: Register(LAYOUT), sent, in_layout=LAYOUT,
                                 out_layout=LAYOUT, count=len(sent), seed=6, gaps=(0.3, 0.3),
                                 vcd=vcd)

    def check(expected):
        def compare(got):
            if got != expected:
                raise FrameMismatch("the register reordered its beats")
            return len(got)
        return compare

    vcd = tmp_path / "register.vcd"
    assert waveform_on_failure(run, vcd, check(sent)) == len(sent)
    assert runs == [None] and not vcd.exists()
    with pytest.raises(FrameMismatch, match=r"reordered its beats \(waveform: .*register\.vcd\)$"):
        waveform_on_failure(run, vcd, check(sent[::-1]))
    assert runs == [None, None, vcd] and vcd.stat().st_size > 0


def test_register_takes_a_beat_per_cycle():
    dut = Register(LAYOUT)
    cycles = []

    async def bench(ctx):
        ctx.set(dut.i.valid, 1)
        ctx.set(dut.o.ready, 1)
        moved = 0
        for cycle in range(100):
            _, _, taken = await ctx.tick().sample(dut.i.ready)
            moved += taken
        cycles.append(moved)

    run_simulation(dut, bench)
    assert cycles[0] >= 98


def frames_of(stream, count, rng):
    """Small frames whose pixels name their stream and frame."""
    return [[{**beat, "data": [stream * 100 + n]}
             for beat in frame_beats([[0] * rng.randrange(1, 4)] * rng.randrange(1, 4))]
            for n in range(count)]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_frame_merge_passes_whole_frames(seed):
    rng = random.Random(seed)
    streams = [frames_of(n, 6, rng) for n in range(3)]
    dut = FrameMerge(LAYOUT, 3)
    got = []

    def source(n):
        async def run(ctx):
            await send(ctx, dut.i[n], LAYOUT, [b for f in streams[n] for b in f],
                       random.Random(seed * 10 + n), 0.4)
        return run

    async def sink(ctx):
        total = sum(len(f) for frames in streams for f in frames)
        got.extend(await receive(ctx, dut.o, LAYOUT, total, random.Random(seed), 0.3))

    run_simulation(dut, sink, background=[source(n) for n in range(3)])
    # Cut the output at each eof: every piece is one whole input frame, each stream in order.
    pieces, piece = [], []
    for beat in got:
        piece.append(beat)
        if beat["eof"]:
            pieces.append(piece)
            piece = []
    assert piece == []
    for n, frames in enumerate(streams):
        assert [p for p in pieces if p[0]["data"][0] // 100 == n] == frames
    assert len(pieces) == sum(len(frames) for frames in streams)


def test_frame_merge_rejects_one_input():
    with pytest.raises(ValueError, match="at least 2, not 1"):
        FrameMerge(LAYOUT, 1)


def test_a_well_formed_position_counts_as_the_checked_one():
    """The top's positions leave the checks out (docs/malformed.md): on well-formed frames, with
    idle cycles between beats, they show every beat where the checked one does."""
    rng = random.Random(5)
    shapes = [rng.choice([(1, 1), (3, 7), (5, 1), (4, 9), (16, 16)]) for _ in range(12)]
    frames = [frame_beats([[0] * width] * height) for height, width in shapes]
    stream = [(beat["sof"], beat["eol"], beat["eof"]) for frame in frames for beat in frame]
    names = ("x", "y", "first_line", "last_x", "ok", "done", "error")
    seen = {}
    for well_formed in (False, True):
        dut = FramePosition(max_beats=16, max_lines=16, well_formed=well_formed)
        shown = seen[well_formed] = []

        async def bench(ctx, dut=dut, shown=shown):
            for markers in stream:
                while rng.random() < 0.3:                   # an idle cycle
                    ctx.set(dut.beat, 0)
                    await ctx.tick()
                ctx.set(dut.beat, 1)
                for port, value in zip((dut.sof, dut.eol, dut.eof), markers):
                    ctx.set(port, value)
                shown.append(tuple(ctx.get(getattr(dut, name)) for name in names))
                await ctx.tick()

        run_simulation(dut, bench)
    assert seen[True] == seen[False]
    assert all(beat[4] and not beat[6] for beat in seen[True])
    assert sum(beat[5] for beat in seen[True]) == len(frames)
