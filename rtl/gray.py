"""Colour to gray conversion, the twin of :mod:`lanner.golden.gray`."""


from ..golden.gray import SHIFT, WEIGHT_B, WEIGHT_G, WEIGHT_R

__all__ = ["gray"]


def gray(b, g, r):
    """The gray value of one B, G, R pixel (8-bit values), as OpenCV 5 rounds it.

    ``(9798 R + 19235 G + 3735 B + 16384) >> 15``: three constant products, no division.
    """
    total = WEIGHT_R * r + WEIGHT_G * g + WEIGHT_B * b + (1 << (SHIFT - 1))
    return (total >> SHIFT)[:8]
