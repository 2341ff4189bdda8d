"""Stream drivers for Amaranth's simulator, with random valid and ready gaps.

The same beats and the same checker (:mod:`lanner.sim.frames`) as the cocotb drivers, for fast
in-process tests of a kernel.
"""

from .frames import pack, unpack

__all__ = ["send", "receive"]


async def send(ctx, stream, layout, beats, rng, gap=0.0):
    """Drive ``beats`` into ``stream``, idling a cycle before a beat with probability ``gap``."""
    for beat in beats:
        ctx.set(stream.valid, 0)
        while rng.random() < gap:
            await ctx.tick()
        ctx.set(stream.payload.as_value(), pack(layout, beat))
        ctx.set(stream.valid, 1)
        await ctx.tick().until(stream.ready)
    ctx.set(stream.valid, 0)


async def receive(ctx, stream, layout, count, rng, gap=0.0, idle_limit=10_000):
    """Collect up to ``count`` beats from ``stream``, refusing each cycle with probability ``gap``.

    Stops early after ``idle_limit`` cycles without a transfer, so a stuck kernel fails its check
    instead of hanging the test.
    """
    beats, idle = [], 0
    while len(beats) < count and idle < idle_limit:
        ready = rng.random() >= gap
        ctx.set(stream.ready, ready)
        _, _, valid, payload = await ctx.tick().sample(stream.valid, stream.payload.as_value())
        if ready and valid:
            beats.append(unpack(layout, payload))
            idle = 0
        else:
            idle += 1
    ctx.set(stream.ready, 0)
    return beats
