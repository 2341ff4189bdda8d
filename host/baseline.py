"""The paper's pipeline in plain OpenCV floating point: the ratio baseline of ``lanner bench``.

Per frame: mean-based adaptive threshold of both polarities over the whole frame → centroid of
every marked pixel → ROI around it (last wingspan + margin) → both-polarity threshold of the ROI,
closing, recall (morphological reconstruction by iterated dilation) with the global binary as
marker → silhouette centroid and width. No tracking, no blob selection: exactly the paper's
acquisition loop, as a user would first write it with OpenCV.
"""

import cv2
import numpy as np

__all__ = ["PaperPipeline"]


def _both_polarities(gray, k, c):
    mean = cv2.blur(gray.astype(np.float32), (k, k), borderType=cv2.BORDER_REPLICATE)
    return (np.abs(gray.astype(np.float32) - mean) >= c).astype(np.uint8)


class PaperPipeline:
    """One frame at a time; :meth:`step` returns (x, y, wing_px) or None."""

    def __init__(self, k_g=15, c_g=20, k_r=7, c_r=8, margin=20, max_roi=128):
        self.k_g, self.c_g, self.k_r, self.c_r = k_g, c_g, k_r, c_r
        self.margin, self.max_roi = margin, max_roi
        self.kernel = np.ones((3, 3), np.uint8)
        self.roi = None

    def step(self, gray):
        binary = _both_polarities(gray, self.k_g, self.c_g)
        found = None
        if self.roi is not None:
            x0, y0, x1, y1 = self.roi
            mask = _both_polarities(gray[y0:y1, x0:x1], self.k_r, self.c_r)
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self.kernel)
            silhouette = binary[y0:y1, x0:x1] & mask
            while True:             # recall: grow the marker inside the mask until it stops
                grown = cv2.dilate(silhouette, self.kernel) & mask
                if np.array_equal(grown, silhouette):
                    break
                silhouette = grown
            m = cv2.moments(silhouette, binaryImage=True)
            if m["m00"]:
                xs = np.flatnonzero(silhouette.any(axis=0))
                found = (x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"],
                         float(xs[-1] - xs[0] + 1))
        m = cv2.moments(binary, binaryImage=True)
        if m["m00"]:
            cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
            half = min(int(found[2]) // 2 if found else 0, self.max_roi) + self.margin
            half = min(half, self.max_roi // 2)
            h, w = gray.shape
            self.roi = (max(int(cx) - half, 0), max(int(cy) - half, 0),
                        min(int(cx) + half + 1, w), min(int(cy) + half + 1, h))
        else:
            self.roi = None
        return found
