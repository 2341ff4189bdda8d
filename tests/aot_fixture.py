"""A small data set in AOT's layout, made on the spot: ``ImageSets/groundtruth.json`` and
``Images/FLIGHT/IMG_NAME.png``, as the AOT starter kit reads them (``docs/eval.md``)."""

import json
import math

import cv2
import fsspec
import numpy as np

SHAPE = (96, 160)           # rows, columns: wider than 20 × the aircraft (the sky limit)
FPS = 10.0


def flight_frames(frames=60, seed=0, start=(20.0, 30.0), speed=(1.5, 0.2), far=1000.0, near=250.0):
    """A dark 5 × 3 aircraft crossing a noisy sky, its range falling from ``far`` to ``near``;
    returns the images and each frame's box [left, top, width, height] and range."""
    rng = np.random.default_rng(seed)
    images, truth = [], []
    for n in range(frames):
        image = np.clip(rng.normal(170, 2, SHAPE), 0, 255).astype(np.uint8)
        x, y = int(round(start[0] + speed[0] * n)), int(round(start[1] + speed[1] * n))
        image[y - 1:y + 2, x - 2:x + 3] = 90
        images.append(image)
        truth.append(([x - 2.5, y - 1.5, 5.0, 3.0], far + (near - far) * n / (frames - 1)))
    return images, truth


def entity(flight, n, box=None, range_m=None, name="Airplane1", time0=1550000000000000000):
    """One entity of the ground truth as AOT writes it (no ``id`` when the frame is empty)."""
    time = time0 + n * 100_000_000
    record = {"time": time, "blob": {"frame": n, "range_distance_m": float("nan")
                                     if range_m is None else range_m},
              "flight_id": flight, "img_name": f"{time}{flight}.png"}
    if box is not None:
        record.update({"id": name, "bb": box, "labels": {"is_above_horizon": 1}})
    return record


def write_aot(root, flights, write_images=True):
    """Write ``flights`` ({flight: (images, entities)}) under ``root`` (a path or fsspec URL)."""
    root = str(root).rstrip("/")
    samples = {}
    for flight, (images, entities) in flights.items():
        samples[flight] = {"metadata": {"data_path": f"train1/{flight}/", "fps": FPS,
                                        "number_of_frames": len(images),
                                        "resolution": {"height": SHAPE[0], "width": SHAPE[1]}},
                           "entities": entities}
        if write_images:
            names = sorted({e["blob"]["frame"]: e["img_name"] for e in entities}.items())
            for n, name in names:
                ok, png = cv2.imencode(".png", images[n])
                with fsspec.open(f"{root}/Images/{flight}/{name}", "wb") as file:
                    file.write(png.tobytes())
    with fsspec.open(f"{root}/ImageSets/groundtruth.json", "w") as file:
        file.write(json.dumps({"metadata": {"version": "fixture"}, "samples": samples}))
    return root


def crossing_flight(flight="f1", frames=60, seed=0, empty=()):
    """One flight of :func:`flight_frames`, frames in ``empty`` without the aircraft's entity."""
    images, truth = flight_frames(frames, seed)
    entities = [entity(flight, n) if n in empty else entity(flight, n, box, range_m)
                for n, (box, range_m) in enumerate(truth)]
    return images, entities


def shared_aot_root(root, shared):
    """../shared's ten AOT frames in AOT's layout: links (never copies) under a made-up ground
    truth whose boxes are the approximate ones (NOT ground truth: a smoke case only)."""
    approx = json.loads((shared / "approx_locations_NOT_GROUND_TRUTH.json").read_text())
    samples = {}
    for entry in approx["frames"]:
        # AOT names a frame by its time stamp (19 digits) followed by its flight's id.
        time, flight = entry["file"][:19], entry["file"][19:-4]
        folder = root / "Images" / flight
        folder.mkdir(parents=True, exist_ok=True)
        (folder / entry["file"]).symlink_to(shared / entry["file"])
        record = {"time": int(time), "img_name": entry["file"],
                  "blob": {"frame": 0, "range_distance_m": math.nan}}
        if entry.get("approx_box"):
            record.update({"id": "Helicopter1", "bb": entry["approx_box"]})
        samples[flight] = {"metadata": {"fps": 10.0, "resolution": {"width": 2448,
                                                                     "height": 2048}},
                           "entities": [record]}
    (root / "ImageSets").mkdir()
    (root / "ImageSets" / "groundtruth.json").write_text(json.dumps({"samples": samples}))
    return root
