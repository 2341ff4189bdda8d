"""Adversarial recall cases shared by the golden and gateware tests: (mask, marker pixel)."""

import numpy as np


def serpentine(rows, cols):
    """A one-pixel path winding down through the image: each bend needs another pass."""
    mask = np.zeros((rows, cols), bool)
    mask[::2] = True
    for n, row in enumerate(range(1, rows, 2)):
        mask[row, -1 if n % 2 == 0 else 0] = True
    return mask


def spiral(size):
    mask = np.zeros((size, size), bool)
    top, left, bottom, right = 0, 0, size - 1, size - 1
    while top <= bottom and left <= right:
        mask[top, left:right + 1] = True
        mask[top:bottom + 1, right] = True
        if top + 2 <= bottom:
            mask[bottom, left:right + 1] = True
        if left + 2 <= right and top + 2 <= bottom:
            mask[top + 2:bottom + 1, left] = True
        if top + 2 <= bottom and left + 2 <= right:
            mask[top + 2, left:left + 3] = True
        top, left, bottom, right = top + 2, left + 2, bottom - 2, right - 2
        mask[top - 1:top, :] &= False
    return mask


ADVERSARIAL = {
    "serpentine from the end": lambda: (serpentine(21, 15), (20, 0)),
    "serpentine from the start": lambda: (serpentine(21, 15), (0, 0)),
    "spiral": lambda: (spiral(25), (12, 12)),
    "diagonal chain": lambda: (np.eye(17, dtype=bool)[::-1], (16, 0)),
    "anti-diagonal chain": lambda: (np.eye(17, dtype=bool), (16, 16)),
    "full mask": lambda: (np.ones((9, 11), bool), (4, 5)),
    "single pixel": lambda: (np.ones((1, 1), bool), (0, 0)),
}
