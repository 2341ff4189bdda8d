"""Annotated output video for ``lanner run --video``: what the detector saw, frame by frame.

Drawn on each frame: the sky limit (yellow line; nothing below it is searched), the ROI (blue),
the selected acquisition blob (cyan, while acquiring), the measurement (green when reported,
orange when measured but the track is not confirmed yet) with its wingspan as a bar, a status
line and, once a track has a range estimate, range, time to closest approach, miss distance and
the alert.
"""

import cv2
import numpy as np

from .frames import InputError

__all__ = ["VideoAnnotator"]

_COLOURS = {"sky": (0, 220, 255), "roi": (255, 120, 0), "blob": (255, 255, 0),
            "detected": (0, 220, 0), "measured": (0, 140, 255), "text": (255, 255, 255), "alert": (0, 0, 255)}


class VideoAnnotator:
    """Writes an MP4 with one annotated frame per :meth:`add` call; :meth:`close` finishes it.

    Parameters
    ----------
    path : pathlib.Path
        Output file; its folder is created.
    fps : float or None
        Frame rate (10 when the input has none).
    """

    def __init__(self, path, fps):
        self.path, self.fps, self.writer = path, fps or 10.0, None

    def add(self, frame, record):
        """Annotate ``frame`` (gray or BGR) with ``record`` (the JSON form) and write it."""
        image = frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        image = np.ascontiguousarray(image)
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"),
                                          self.fps, (image.shape[1], image.shape[0]))
            if not self.writer.isOpened():
                raise InputError(f"{self.path}: cannot write a video there")
        if record["sky_rows"] < image.shape[0]:
            cv2.line(image, (0, record["sky_rows"]), (image.shape[1] - 1, record["sky_rows"]),
                     _COLOURS["sky"], 1)
        x, y, w, h = record["roi"]
        if w and h:
            cv2.rectangle(image, (x, y), (x + w - 1, y + h - 1), _COLOURS["roi"], 1)
        blob = record["blob"]
        if record["status"] == "acquiring" and blob["count"]:
            cv2.rectangle(image, (blob["xmin"] - 2, blob["ymin"] - 2),
                          (blob["xmax"] + 2, blob["ymax"] + 2), _COLOURS["blob"], 1)
        if record["measured"]:
            silhouette = record["silhouette"]
            colour = _COLOURS["detected" if record["detected"] else "measured"]
            cx = x + silhouette["sum_x"] / silhouette["count"]
            cy = y + silhouette["sum_y"] / silhouette["count"]
            centre = (int(round(cx)), int(round(cy)))
            cv2.drawMarker(image, centre, colour, cv2.MARKER_CROSS, 9, 1)
            y_bar = y + silhouette["ymax"] + 4
            cv2.line(image, (x + silhouette["xmin"], y_bar), (x + silhouette["xmax"], y_bar),
                     colour, 1)
        text = f"{record['frame']:5d} {record['status']}"
        if record["detected"]:
            text += f"  x {record['x']:.2f} y {record['y']:.2f} wing {record['wing_px']:.0f} px"
        cv2.putText(image, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _COLOURS["text"], 1,
                    cv2.LINE_AA)
        if record.get("range_m") is not None:
            threat = (f"range {record['range_m']:.0f} m  tcpa {record['tcpa_s']:.1f} s  "
                      f"miss {record['miss_m']:.0f} m" + ("  ALERT" if record["alert"] else ""))
            cv2.putText(image, threat, (6, 34), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                        _COLOURS["alert" if record["alert"] else "text"], 1, cv2.LINE_AA)
        self.writer.write(image)

    def close(self):
        if self.writer is not None:
            self.writer.release()
