"""Input checks shared by the golden operators (``ValueError``, never ``assert``)."""

import numbers

import numpy as np


def gray_image(image, name="image"):
    """Return ``image`` as a 2-D uint8 array, or raise ``ValueError``."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"{name} must be a uint8 array, not {image.dtype}")
    if image.ndim != 2:
        raise ValueError(f"{name} must be 2-D (rows, columns), not {image.ndim}-D")
    if image.size == 0:
        raise ValueError(f"{name} must not be empty, not of shape {image.shape}")
    return image


def binary_image(image, name="image"):
    """Return ``image`` as a 2-D bool array, or raise ``ValueError``."""
    image = np.asarray(image)
    if image.dtype != np.bool_:
        raise ValueError(f"{name} must be a bool array, not {image.dtype} "
                         f"(convert with `{name} != 0`)")
    if image.ndim != 2:
        raise ValueError(f"{name} must be 2-D (rows, columns), not {image.ndim}-D")
    if image.size == 0:
        raise ValueError(f"{name} must not be empty, not of shape {image.shape}")
    return image


def integer(value, name):
    """Return ``value`` as a Python int, or raise ``ValueError`` (bools are refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, not {value!r}")
    return int(value)


def window_size(k, name="k"):
    """Return ``k`` as an odd integer of at least 3, or raise ``ValueError``."""
    k = integer(k, name)
    if k < 3 or k % 2 == 0:
        raise ValueError(f"{name} must be an odd integer of at least 3, not {k}")
    return k


def positive(value, name):
    """Return ``value`` as a positive int, or raise ``ValueError``."""
    value = integer(value, name)
    if value <= 0:
        raise ValueError(f"{name} must be a positive integer, not {value}")
    return value


def non_negative(value, name):
    """Return ``value`` as a non-negative int, or raise ``ValueError``."""
    value = integer(value, name)
    if value < 0:
        raise ValueError(f"{name} must not be negative, not {value}")
    return value
