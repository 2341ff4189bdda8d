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
"""

from typing import NamedTuple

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
    marker = _check.binary_image(marker, "marker")
    mask = _check.binary_image(mask, "mask")
    if marker.shape != mask.shape:
        raise ValueError(f"marker and mask must have the same shape, not {marker.shape} and {mask.shape}")
    max_passes = _check.positive(max_passes, "max_passes")
    state = marker & mask
    for passes in range(1, max_passes + 1):
        if passes % 2 == 1:
            new = _forward_pass(state, mask)
        else:
            # A backward pass is a forward pass on the image turned by 180°.
            new = _forward_pass(state[::-1, ::-1], mask[::-1, ::-1])[::-1, ::-1]
        changed = not np.array_equal(new, state)
        state = new
        if not changed and passes > 1:
            return RecallResult(state, passes, True)
    return RecallResult(state, max_passes, False)
