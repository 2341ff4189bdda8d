"""Golden model: exact integer NumPy reference of every lanner operator.

Each module here is the twin of the gateware kernel of the same name in :mod:`lanner.rtl`;
the gateware must agree with it bit for bit. Nothing here imports :mod:`lanner.rtl`.
"""

from .gray import gray
from .threshold import Polarity, box_sum, adaptive_threshold
from .morph import dilate, erode, close
from .recall import RecallResult, recall
from .centroid import Moments, centroid

__all__ = [
    "gray",
    "Polarity", "box_sum", "adaptive_threshold",
    "dilate", "erode", "close",
    "RecallResult", "recall",
    "Moments", "centroid",
]
