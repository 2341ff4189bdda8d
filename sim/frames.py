"""Frames as beat sequences, payload packing, the bit-exact frame checker, and the table of
random gaps (backpressure) the tests draw from.

Shared by every testbench, whichever simulator runs it: a beat is a dict
``{"data": [lane values], "sof": 0/1, "eol": 0/1, "eof": 0/1}``.
"""

import numpy as np
from amaranth.hdl import Shape
from amaranth.lib import data

__all__ = ["GAPS", "seed_gaps", "FrameMismatch", "frame_beats", "pack", "unpack", "check_beats",
           "check_records"]

# (input gap, output gap): the probability that a source idles a cycle before each beat, and that
# a sink refuses each cycle. Seeds cycle through the rows (:func:`seed_gaps`).
GAPS = (
    (0.3, 0.3),     # balanced: both sides stall now and then
    (0.6, 0.1),     # starved: the input idles more often than not, the output rarely refuses
    (0.1, 0.6),     # throttled: the output refuses more often than not, the input rarely idles
    (0.0, 0.0),     # full rate: no gap on either side (only with ``full_rate``)
)


def seed_gaps(seed, *, full_rate=False):
    """The (input, output) gaps of ``seed``: ``GAPS[seed % 3]``, the three backpressure rows; with
    ``full_rate``, ``GAPS[seed % 4]``, so that every fourth seed runs without gaps."""
    return GAPS[seed % (len(GAPS) if full_rate else len(GAPS) - 1)]


class FrameMismatch(AssertionError):
    """A received beat differs from the golden one; the message says where."""


def frame_beats(image, lanes=1):
    """The beats of one frame: ``lanes`` pixels per beat, raster order, with markers."""
    image = np.asarray(image)
    rows, cols = image.shape
    if cols % lanes:
        raise ValueError(f"Frame width {cols} is not a multiple of the lane count {lanes}")
    beats = []
    for y in range(rows):
        for x in range(0, cols, lanes):
            last = x + lanes == cols
            beats.append({
                "data": [int(v) for v in image[y, x:x + lanes]],
                "sof": int(x == 0 and y == 0),
                "eol": int(last),
                "eof": int(last and y == rows - 1),
            })
    return beats


def pack(shape, value):
    """Pack a (nested dict / list) value into the integer bits of a layout or shape."""
    if isinstance(shape, data.StructLayout):
        return sum(pack(field.shape, value[name]) << field.offset for name, field in shape)
    if isinstance(shape, data.ArrayLayout):
        width = Shape.cast(shape.elem_shape).width
        return sum(pack(shape.elem_shape, v) << (n * width) for n, v in enumerate(value))
    width = Shape.cast(shape).width
    return int(value) & ((1 << width) - 1)


def unpack(shape, bits):
    """Inverse of :func:`pack` (signed fields come back negative)."""
    bits = int(bits)
    if isinstance(shape, data.StructLayout):
        return {name: unpack(field.shape, bits >> field.offset) for name, field in shape}
    if isinstance(shape, data.ArrayLayout):
        width = Shape.cast(shape.elem_shape).width
        return [unpack(shape.elem_shape, bits >> (n * width)) for n in range(shape.length)]
    shape = Shape.cast(shape)
    bits &= (1 << shape.width) - 1
    if shape.signed and bits >> (shape.width - 1):
        bits -= 1 << shape.width
    return bits


def check_beats(expected_frames, beats, lanes=1):
    """Compare received beats with the beats of the expected frames, bit for bit.

    Raises
    ------
    FrameMismatch
        At the first difference, naming the frame, row and column, the expected and the received
        value (pixel data or a marker), or a missing or surplus beat.
    """
    position = []
    expected = []
    for f, frame in enumerate(expected_frames):
        frame = np.asarray(frame)
        for n, beat in enumerate(frame_beats(frame, lanes)):
            position.append((f, *divmod(n * lanes, frame.shape[1])))
            expected.append(beat)
    for n, (want, got) in enumerate(zip(expected, beats)):
        f, y, x = position[n]
        for lane, (a, b) in enumerate(zip(want["data"], got["data"])):
            if a != b:
                raise FrameMismatch(
                    f"frame {f}, row {y}, column {x + lane}: expected {a}, got {b}")
        for marker in ("sof", "eol", "eof"):
            if want[marker] != got[marker]:
                raise FrameMismatch(
                    f"frame {f}, row {y}, column {x}: expected {marker}={want[marker]}, "
                    f"got {marker}={got[marker]}")
    if len(beats) < len(expected):
        f, y, x = position[len(beats)]
        raise FrameMismatch(f"frame {f}, row {y}, column {x}: expected a beat, got none "
                            f"({len(beats)} of {len(expected)} beats received)")
    if len(beats) > len(expected):
        raise FrameMismatch(f"{len(beats) - len(expected)} beats more than expected "
                            f"after {len(expected_frames)} frames, first {beats[len(expected)]}")


def check_records(expected, records):
    """Compare per-frame records (dicts) with the expected ones, field by field.

    Raises
    ------
    FrameMismatch
        At the first difference, naming the frame and the field, or a missing or surplus record.
    """
    for f, (want, got) in enumerate(zip(expected, records)):
        for field, value in want.items():
            if got.get(field) != value:
                raise FrameMismatch(f"frame {f}, record field {field}: expected {value}, "
                                    f"got {got.get(field)}")
    if len(records) != len(expected):
        raise FrameMismatch(f"expected {len(expected)} records, got {len(records)}")
