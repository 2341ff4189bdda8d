"""Binary reconstruction by a propagation wave, the twin of :mod:`lanner.rtl.recall`.

The wave alternates raster passes over the image, each pass in place:

* a *forward* pass visits pixels top-left to bottom-right and sets a pixel of the mask when it is
  set already or when one of its already visited neighbours (left, upper-left, up, upper-right) is;
* a *backward* pass does the same bottom-right to top-left (right, lower-right, down, lower-left).

It starts from ``marker & mask`` and stops after the first pass that changes nothing, or after
``max_passes`` passes, whichever comes first. The first pass is never the last: an unchanged
forward pass says nothing about what a backward one would reach, whereas after any later pass the
state is already stable in the other direction, so one unchanged pass proves convergence. The
result of a converged wave is the 8-connected reconstruction of the marker inside the mask
(``scipy.ndimage.binary_propagation``), reached after at least two passes.

:func:`recall` is the definition, the gateware's wave; :func:`fast_recall` is its exact twin,
which the per-frame system runs (``docs/system.md``, "Speed").
"""

from typing import NamedTuple

import cv2
import numpy as np

from . import _check

#: Default pass cap; the gateware has the same default.
MAX_PASSES = 32


class RecallResult(NamedTuple):
    """Outcome of :func:`recall`.

    Members
    -------
    image : numpy.ndarray
        The reconstructed binary image.
    passes : int
        Passes run, including the last one (which changed nothing if the wave converged).
    converged : bool
        False when the cap was reached while the last pass still changed pixels.
    """
    image: np.ndarray
    passes: int
    converged: bool


def _forward_pass(state, mask):
    """One in-place forward pass; returns the new state."""
    rows, cols = state.shape
    out = np.empty_like(state)
    index = np.arange(cols)
    above = np.zeros(cols + 2, dtype=bool)
    for i in range(rows):
        # Seeds: pixels set already or reached from the row above (already updated).
        seed = mask[i] & (state[i] | above[:-2] | above[1:-1] | above[2:])
        # Within a run of mask pixels, everything right of a seed is reached through `left`.
        last_seed = np.maximum.accumulate(np.where(seed, index, -1))
        run_start = np.maximum.accumulate(np.where(mask[i], 0, index + 1))
        out[i] = mask[i] & (last_seed >= run_start)
        above[1:-1] = out[i]
    return out


def recall(marker, mask, max_passes=MAX_PASSES):
    """Reconstruct the 8-connected parts of ``mask`` that ``marker`` touches.

    Parameters
    ----------
    marker : numpy.ndarray
        2-D bool array; only its pixels inside ``mask`` count.
    mask : numpy.ndarray
        2-D bool array of the same shape.
    max_passes : int
        Pass cap, a positive integer (a converged wave needs at least 2).

    Returns
    -------
    RecallResult
        The image, the number of passes run and whether the wave converged.

    Raises
    ------
    ValueError
        On non-bool, non-2-D, empty or differently shaped inputs, or a non-positive cap.
    """
    marker, mask, max_passes = _inputs(marker, mask, max_passes)
    return _wave(marker & mask, mask, max_passes, _forward_pass)


def _inputs(marker, mask, max_passes):
    """The checked inputs of :func:`recall` (``ValueError`` on bad ones)."""
    marker = _check.binary_image(marker, "marker")
    mask = _check.binary_image(mask, "mask")
    if marker.shape != mask.shape:
        raise ValueError(f"marker and mask must have the same shape, not {marker.shape} and {mask.shape}")
    return marker, mask, _check.positive(max_passes, "max_passes")


def _wave(state, mask, max_passes, forward_pass):
    """Alternate ``forward_pass`` and its turn by 180° from ``state`` until a pass after the
    first changes nothing, or ``max_passes`` passes."""
    for passes in range(1, max_passes + 1):
        if passes % 2 == 1:
            new = forward_pass(state, mask)
        else:
            # A backward pass is a forward pass on the image turned by 180°.
            new = forward_pass(state[::-1, ::-1], mask[::-1, ::-1])[::-1, ::-1]
        changed = not np.array_equal(new, state)
        state = new
        if not changed and passes > 1:
            return RecallResult(state, passes, True)
    return RecallResult(state, max_passes, False)


def _bit_rows(image):
    """The rows of a bool image as ints, bit j = column j."""
    packed = np.packbits(image, axis=1, bitorder="little")
    return [int.from_bytes(row.tobytes(), "little") for row in packed]


def _bitset_forward_pass(state, mask):
    """:func:`_forward_pass` with each row a Python int (bit j = column j, so "right" is up).

    Row by row, as there: the seeds are the mask pixels set already or below a pixel of the new
    row above (``above``, shifted one column either way for the diagonals), and every mask pixel
    right of a seed in its run of mask pixels is reached. For seeds ``x`` inside a mask row ``m``,
    ``m + x`` carries from the lowest seed of each run through the rest of the run and stops at
    the first 0 of ``m`` past it, so ``m & ~(m + x) | x`` is exactly that part of the run.
    """
    rows, cols = state.shape
    out, above = [], 0
    for s, m in zip(_bit_rows(state), _bit_rows(mask)):
        seed = (s | above | above << 1 | above >> 1) & m
        above = m & ~(m + seed) | seed
        out.append(above.to_bytes((cols + 7) // 8, "little"))
    packed = np.frombuffer(b"".join(out), np.uint8).reshape(rows, -1)
    return np.unpackbits(packed, axis=1, count=cols, bitorder="little").view(bool)


def fast_recall(marker, mask, max_passes=MAX_PASSES):
    """:func:`recall`, bit for bit (image, passes and convergence), on a smaller image.

    Why it is the same:

    1. The reconstruction ``reached`` is the union of the 8-connected components of ``mask``
       that hold a pixel of ``marker & mask`` (``cv2.connectedComponents``).
    2. The wave never sets a pixel outside ``reached``: a pixel it sets is joined to a marker
       pixel by a path inside the mask. So the wave on ``mask`` is the wave on ``reached``.
    3. Pixels outside the bounding box of ``reached`` are never set, so they never seed a
       neighbour, and a raster pass over the box visits its pixels in the same order with the
       same neighbours as a pass over the whole image. The wave on the box is the wave on the
       image, pass by pass: the same passes, the same last change.
    4. Each pass is :func:`_bitset_forward_pass`, the same recurrence on rows held as bit sets.
    """
    marker, mask, max_passes = _inputs(marker, mask, max_passes)
    count, labels = cv2.connectedComponents(mask.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    labels = labels.reshape(mask.shape)
    touched = np.zeros(count, bool)
    touched[labels[marker & mask]] = True
    touched[0] = False                                  # the background
    reached = touched[labels]
    if not touched.any():
        # An empty wave changes nothing: it stops at pass 2, or at a cap of 1.
        return RecallResult(reached, min(2, max_passes), max_passes >= 2)
    rows, cols = np.flatnonzero(reached.any(axis=1)), np.flatnonzero(reached.any(axis=0))
    box = slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)
    inside = _wave(marker[box] & reached[box], reached[box], max_passes, _bitset_forward_pass)
    image = np.zeros_like(mask)
    image[box] = inside.image
    return RecallResult(image, inside.passes, inside.converged)
