"""The frozen vectors of ``tests/data/`` (made by ``tests/data/make_vectors.py`` from the
documents, never from the golden model), loaded for the golden and the gateware tests."""

import json
from pathlib import Path

import numpy as np

from lanner.golden.kalman import Params
from lanner.golden.protocol import RESULT
from lanner.golden.system import Config
from lanner.golden.threshold import Polarity

DATA = Path(__file__).resolve().parent / "data"


def kalman_vectors():
    return json.loads((DATA / "kalman_vectors.json").read_text())


def system_vectors():
    """[(name, Config, frames, horizons, records as rows of RESULT fields)]."""
    data = np.load(DATA / "system_vectors.npz")
    sequences = []
    for n, meta in enumerate(json.loads(str(data["meta"]))):
        fields = dict(meta["config"])
        kalman = Params(**fields.pop("kalman"))
        config = Config(**dict(fields, polarity=Polarity(fields["polarity"]),
                               polarity_l=Polarity(fields["polarity_l"])), kalman=kalman)
        frames = [data[f"s{n}_f{m}"] for m in range(meta["frames"])]
        sequences.append((meta["name"], config, frames, meta["horizons"],
                          data[f"s{n}_records"].tolist()))
    return sequences


def device_vectors():
    """(host stream, the device's answer) for the default build."""
    data = np.load(DATA / "device_vectors.npz")
    return data["stream"].tobytes(), data["answer"].tobytes()


#: The RESULT fields in order (docs/protocol.md), to name a mismatch.
MOMENTS = ("count", "sum_x", "sum_y", "xmin", "xmax", "ymin", "ymax")
FIELDS = (("frame", "status", "flags") + tuple(f"global.{m}" for m in MOMENTS)
          + tuple(f"blob.{m}" for m in MOMENTS) + ("sky", "roi.x", "roi.y", "roi.w", "roi.h",
                                                  "passes")
          + tuple(f"silhouette.{m}" for m in MOMENTS)
          + ("measured", "detected", "x", "y", "wing", "predicted.x", "predicted.y",
             "predicted.wing", "var_x", "var_y", "var_wing", "kalman_status", "misses",
             "saturated"))
assert len(FIELDS) == len(RESULT.format) - 1     # '<' and one letter per field
