"""Stream drivers for Amaranth's simulator, with random valid and ready gaps, and the one
simulator set-up every Amaranth test uses.

The same beats, the same checker and the same gap table (:mod:`lanner.sim.frames`) as the cocotb
drivers, for fast in-process tests of a kernel. A kernel with one input and one output stream
needs only :func:`check_stream_kernel` (beats) or :func:`check_record_kernel` (a record per
frame); several streams, :func:`simulate_ports`; anything else, :func:`run_simulation` with
testbenches of its own; each of them with :func:`waveform_on_failure` around its check.
"""

from amaranth.hdl import Value
from amaranth.sim import Simulator

from .frames import pack, unpack

__all__ = ["run_simulation", "waveform_on_failure", "send", "receive", "simulate_ports",
           "run_stream_kernel", "run_record_kernel", "check_stream_kernel", "check_record_kernel"]


def run_simulation(dut, *testbenches, background=(), clocks=None, vcd=None):
    """Simulate ``dut`` until every one of ``testbenches`` has returned.

    Parameters
    ----------
    dut : Elaboratable
        The design (a ``Module()`` for expressions alone, with ``clocks={}``).
    *testbenches : async functions of ``ctx``
        Added with :meth:`~amaranth.sim.Simulator.add_testbench`, after ``background``; the run
        ends when they have all returned.
    background : iterable of async functions of ``ctx``
        Testbenches that do not hold the run open (sources, typically); added first, in order.
    clocks : dict, optional
        Domain name to clock period in seconds; by default ``sync`` at 100 MHz.
    vcd : path, optional
        Where to write a waveform of the whole run (see :func:`waveform_on_failure`).

    Examples
    --------
    A kernel's input and output under the gaps of its seed (``gap_in, gap_out = seed_gaps(seed)``)::

        async def source(ctx):
            await send(ctx, dut.i, LAYOUT, beats, random.Random(seed), gap_in)
        async def sink(ctx):
            got.extend(await receive(ctx, dut.o, LAYOUT, count, random.Random(seed + 1), gap_out))
        run_simulation(dut, sink, background=[source], vcd=vcd)
    """
    sim = Simulator(dut)
    for domain, period in ({"sync": 1e-8} if clocks is None else clocks).items():
        sim.add_clock(period, domain=domain)
    for testbench in background:
        sim.add_testbench(testbench, background=True)
    for testbench in testbenches:
        sim.add_testbench(testbench)
    if vcd is None:
        sim.run()
    else:
        with sim.write_vcd(str(vcd)):
            sim.run()


def waveform_on_failure(run, vcd, check=None):
    """``check(run(None))``; when that fails, ``run(vcd)`` once more to write a waveform.

    ``run(vcd)`` simulates, with a waveform at ``vcd`` when it is a path, and returns what it
    got; ``check`` (optional) raises an :class:`AssertionError` (e.g. a
    :class:`~lanner.sim.frames.FrameMismatch`) on it. On a failure of either, the same run is
    repeated with the waveform and the failure is raised again, of the same type, its message
    ending ``(waveform: <vcd>)``. With ``vcd=None`` a failure is raised as it is. Returns what
    ``check`` returns, or what ``run`` got. ``run`` must start afresh each time (new random
    generators, new result lists)::

        waveform_on_failure(lambda vcd: simulate(beats, seed, vcd), tmp_path / "kernel.vcd",
                            check=lambda got: check_beats(expected, got))
    """
    try:
        got = run(None)
        return got if check is None else check(got)
    except AssertionError as failure:
        if vcd is None:
            raise
        try:
            run(vcd)
        except AssertionError:
            pass
        raise type(failure)(f"{failure} (waveform: {vcd})") from None


async def send(ctx, stream, layout, beats, rng, gap=0.0, domain="sync"):
    """Drive ``beats`` into ``stream``, idling a cycle before a beat with probability ``gap``."""
    for beat in beats:
        ctx.set(stream.valid, 0)
        while rng.random() < gap:
            await ctx.tick(domain)
        ctx.set(Value.cast(stream.payload), pack(layout, beat))
        ctx.set(stream.valid, 1)
        await ctx.tick(domain).until(stream.ready)
    ctx.set(stream.valid, 0)


async def receive(ctx, stream, layout, count, rng, gap=0.0, idle_limit=10_000, domain="sync"):
    """Collect ``count`` beats from ``stream``, refusing each cycle with probability ``gap``;
    then watch for surplus beats.

    Stops early after ``idle_limit`` cycles without a transfer, so a stuck kernel fails its check
    instead of hanging the test. After the ``count``-th beat it keeps ``ready`` high for as long
    again as the longest wait for a beat so far (at least 16 cycles, at most ``idle_limit``):
    beats that come then are surplus and are returned too (up to 16 of them), so that the checkers
    (:func:`~lanner.sim.frames.check_beats`, :func:`~lanner.sim.frames.check_records`) report
    them instead of the test passing on the first ``count``.
    """
    beats, idle, longest = [], 0, 0
    while len(beats) < count and idle < idle_limit:
        ready = rng.random() >= gap
        ctx.set(stream.ready, ready)
        _, _, valid, payload = await ctx.tick(domain).sample(stream.valid,
                                                              Value.cast(stream.payload))
        if ready and valid:
            beats.append(unpack(layout, payload))
            longest, idle = max(longest, idle), 0
        else:
            idle += 1
    if len(beats) == count:
        ctx.set(stream.ready, 1)
        watch = min(max(longest + 1, 16), idle_limit)
        idle = 0
        while idle < watch and len(beats) < count + 16:
            _, _, valid, payload = await ctx.tick(domain).sample(stream.valid,
                                                                  Value.cast(stream.payload))
            if valid:
                beats.append(unpack(layout, payload))
                idle = 0
            else:
                idle += 1
    ctx.set(stream.ready, 0)
    return beats


def run_stream_kernel(make_dut, beats, *, in_layout, out_layout, count, seed, gaps=(0.0, 0.0),
                      setup=None, idle_limit=10_000, vcd=None):
    """Simulate a kernel with one input and one output stream; return the output beats.

    ``make_dut()`` builds a fresh kernel, ``setup(ctx, dut)`` drives its runtime inputs, and
    ``vcd`` (a path) records a waveform.
    """
    import random

    dut = make_dut()
    received = []

    async def source(ctx):
        if setup is not None:
            setup(ctx, dut)
        await send(ctx, dut.i, in_layout, beats, random.Random(seed), gaps[0])

    async def sink(ctx):
        received.extend(await receive(ctx, dut.o, out_layout, count, random.Random(seed + 1000),
                                      gaps[1], idle_limit))

    run_simulation(dut, sink, background=[source], vcd=vcd)
    return received


def run_record_kernel(make_dut, frames, *, lanes=1, in_layout, out_layout, seed, gaps=(0.0, 0.0),
                      setup=None, idle_limit=10_000, vcd=None):
    """Simulate a kernel that emits one record per frame; return the records (dicts).

    ``setup(ctx, dut, n)`` drives the runtime inputs for frame ``n`` before it is sent, and
    ``vcd`` (a path) records a waveform.
    """
    import random

    from .frames import frame_beats

    dut = make_dut()
    records = []

    async def source(ctx):
        rng = random.Random(seed)
        for n, frame in enumerate(frames):
            if setup is not None:
                setup(ctx, dut, n)
            await send(ctx, dut.i, in_layout, frame_beats(frame, lanes), rng, gaps[0])

    async def sink(ctx):
        records.extend(await receive(ctx, dut.o, out_layout, len(frames), random.Random(seed + 1000),
                                     gaps[1], idle_limit))

    run_simulation(dut, sink, background=[source], vcd=vcd)
    return records


def check_stream_kernel(make_dut, frames, expected, *, vcd, lanes=1, **kwargs):
    """Run frames through a kernel and compare with ``expected``, bit for bit.

    On a mismatch the same run is repeated with a waveform written to ``vcd``, and the
    :class:`~lanner.sim.frames.FrameMismatch` names its location and the waveform.
    """
    from .frames import check_beats, frame_beats

    beats = [b for f in frames for b in frame_beats(f, lanes)]
    count = sum(len(frame_beats(e, lanes)) for e in expected)
    waveform_on_failure(lambda path: run_stream_kernel(make_dut, beats, count=count, vcd=path,
                                                       **kwargs),
                        vcd, check=lambda received: check_beats(expected, received, lanes))


def check_record_kernel(make_dut, frames, expected, *, vcd, **kwargs):
    """Run frames through a kernel that emits a record per frame and compare its records with
    ``expected`` (dicts), field by field.

    On a mismatch the same run is repeated with a waveform written to ``vcd``, and the
    :class:`~lanner.sim.frames.FrameMismatch` names the frame, the field and the waveform.
    """
    from .frames import check_records

    waveform_on_failure(lambda path: run_record_kernel(make_dut, frames, vcd=path, **kwargs),
                        vcd, check=lambda records: check_records(expected, records))


def simulate_ports(dut, inputs, outputs, *, seed=0, gaps=(0.0, 0.0), setup=None,
                   idle_limit=10_000, vcd=None):
    """Drive several input streams and collect several output streams of ``dut`` at once.

    ``inputs`` maps a port name to ``(layout, beats)``, ``outputs`` a port name to
    ``(layout, count)``; each port has its own random gaps. Returns ``{name: beats}``.
    """
    import random

    received = {name: [] for name in outputs}

    def source(n, name, layout, beats):
        async def run(ctx):
            if setup is not None and n == 0:
                setup(ctx, dut)
            await send(ctx, getattr(dut, name), layout, beats, random.Random(seed * 31 + n), gaps[0])
        return run

    def sink(n, name, layout, count):
        async def run(ctx):
            received[name].extend(await receive(ctx, getattr(dut, name), layout, count,
                                                random.Random(seed * 37 + n), gaps[1], idle_limit))
        return run

    run_simulation(dut, *(sink(n, name, layout, count)
                          for n, (name, (layout, count)) in enumerate(outputs.items())),
                   background=[source(n, name, layout, beats)
                               for n, (name, (layout, beats)) in enumerate(inputs.items())],
                   vcd=vcd)
    return received
