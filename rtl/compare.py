"""Comparisons with a constant, as logic.

Yosys maps every ``<``, ``<=``, ``>``, ``>=`` to a carry chain, a constant operand included; on
the ECP5 a chain costs a LUT4 site per bit and a few more where it starts and ends. Against a
constant the answer is a small sum of products of the value's bits instead: ``v < n`` when, at
some bit where ``n`` has a one, ``v`` has a zero and agrees with ``n`` above it.
"""

from amaranth.hdl import *

__all__ = ["less_than", "at_most", "greater_than", "at_least"]


def less_than(value, constant):
    """``value < constant`` for a signed or unsigned ``value`` and an integer ``constant``."""
    if not isinstance(constant, int) or isinstance(constant, bool):
        raise TypeError(f"Constant must be an integer, not {constant!r}")
    value = Value.cast(value)
    width = len(value)
    if value.shape().signed:
        # Offset both by 2**(width - 1): flipping the sign bit makes the order unsigned.
        value = Cat(value[:-1], ~value[-1])
        constant += 1 << (width - 1)
    if constant <= 0:
        return C(0)
    if constant >= 1 << width:
        return C(1)
    terms = [~value[bit] & (value[bit + 1:] == constant >> (bit + 1)) if bit + 1 < width
             else ~value[bit]
             for bit in range(width) if constant >> bit & 1]
    return Cat(*terms).any()


def at_most(value, constant):
    """``value <= constant``."""
    return less_than(value, constant + 1)


def greater_than(value, constant):
    """``value > constant``."""
    return ~less_than(value, constant + 1)


def at_least(value, constant):
    """``value >= constant``."""
    return ~less_than(value, constant)
