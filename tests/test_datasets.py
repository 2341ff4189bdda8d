"""Data set readers: Halmstad's and AOT's layouts, from local paths and fsspec URLs."""

import json
import uuid

import fsspec
import numpy as np
import pytest

from aot_fixture import crossing_flight, entity, shared_aot_root, write_aot
from lanner.host.datasets import (DatasetError, aot_flights, check_aot_frames, halmstad_clips,
                                  open_clip, read_aot_frame, read_labels)
from synthetic import write_clip

LABELS = "frame,label,x,y,width,height\n0,AIRPLANE,10.00,12.00,8.00,6.00\n" \
         "0,BIRD,30,5,4,4\n2,AIRPLANE,11.5,12.25,8,6\n"


def write_noise_clip(path, frames=5, shape=(48, 64)):
    rng = np.random.default_rng(0)
    write_clip(path, [rng.integers(0, 256, (*shape, 3), dtype=np.uint8) for _ in range(frames)])


@pytest.fixture
def memory_root():
    root = f"memory://lanner-{uuid.uuid4().hex}"
    yield root
    fs = fsspec.filesystem("memory")
    if fs.exists(root):
        fs.rm(root, recursive=True)


@pytest.fixture(params=["path", "file", "memory"])
def halmstad_root(request, tmp_path, memory_root):
    """A Halmstad folder with one clip, as a plain path, a file:// URL and a memory:// URL."""
    write_noise_clip(tmp_path / "V_AIRPLANE_900.mp4")
    (tmp_path / "V_AIRPLANE_900_LABELS.csv").write_text(LABELS)
    if request.param == "path":
        return str(tmp_path)
    if request.param == "file":
        return f"file://{tmp_path}"
    fs = fsspec.filesystem("memory")
    for name in ("V_AIRPLANE_900.mp4", "V_AIRPLANE_900_LABELS.csv"):
        fs.pipe(f"{memory_root}/{name}", (tmp_path / name).read_bytes())
    return memory_root


def test_halmstad_layout_from_paths_and_urls(halmstad_root):
    [clip] = halmstad_clips(halmstad_root)
    assert clip.name == "V_AIRPLANE_900" and clip.labels.endswith("V_AIRPLANE_900_LABELS.csv")
    assert read_labels(clip.labels) == {0: [(10.0, 12.0, 8.0, 6.0), (30.0, 5.0, 4.0, 4.0)],
                                        2: [(11.5, 12.25, 8.0, 6.0)]}
    with open_clip(clip.video) as (fps, frames):
        frames = list(frames)
    assert fps == 30.0 and len(frames) == 5 and frames[0].shape == (48, 64, 3)


def test_halmstad_pattern_and_missing_folder(tmp_path):
    write_noise_clip(tmp_path / "V_DRONE_001.mp4", frames=1)
    assert halmstad_clips(tmp_path, "V_AIRPLANE_*.mp4") == []
    assert [c.name for c in halmstad_clips(tmp_path)] == ["V_DRONE_001"]
    with pytest.raises(DatasetError, match="no such folder"):
        halmstad_clips(tmp_path / "absent")


@pytest.mark.parametrize("text, message", [
    ("frame,label,x,y,w,h\n0,AIRPLANE,1,2,3,4\n",
     "not a Halmstad label file: no column width, height in its header"),
    (LABELS + "three,AIRPLANE,1,2,3,4\n",
     "line 5: frame must be an integer and x, y, width, height numbers, not three,1,2,3,4"),
    (LABELS + "4,AIRPLANE,1,2\n", "line 5: frame must be an integer"),
    (LABELS + "-1,AIRPLANE,1,2,3,4\n", "line 5: frame must be >= 0"),
    (LABELS + "4,AIRPLANE,nan,2,3,4\n", "line 5: frame must be >= 0 and the box finite"),
    ("", "no column frame, x, y, width, height"),
])
def test_a_malformed_label_file_is_one_line_naming_it(tmp_path, text, message):
    path = tmp_path / "V_AIRPLANE_901_LABELS.csv"
    path.write_text(text)
    with pytest.raises(DatasetError) as error:
        read_labels(path)
    assert str(error.value).startswith("V_AIRPLANE_901_LABELS.csv: ") and message in str(error.value)
    assert "\n" not in str(error.value)


def test_missing_labels_and_undecodable_clips_are_named(tmp_path, memory_root):
    with pytest.raises(DatasetError, match=r"^V_AIRPLANE_902_LABELS.csv: no such label file$"):
        read_labels(tmp_path / "V_AIRPLANE_902_LABELS.csv")
    junk = np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes()
    (tmp_path / "V_AIRPLANE_903.mp4").write_bytes(junk)
    fsspec.filesystem("memory").pipe(f"{memory_root}/V_AIRPLANE_903.mp4", junk)
    for url in (tmp_path / "V_AIRPLANE_903.mp4", f"{memory_root}/V_AIRPLANE_903.mp4"):
        with pytest.raises(DatasetError, match=r"^V_AIRPLANE_903.mp4: not a readable video"):
            with open_clip(url):
                pass


def test_a_clip_cut_short_is_named_where_it_breaks(tmp_path):
    write_noise_clip(tmp_path / "whole.mp4", frames=30)
    data = (tmp_path / "whole.mp4").read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[:len(data) // 2])
    with pytest.raises(DatasetError, match=r"^cut.mp4: "):
        with open_clip(tmp_path / "cut.mp4") as (_, frames):
            for _ in frames:
                pass


@pytest.mark.parametrize("where", ["path", "memory"])
def test_aot_layout_as_the_starter_kit_reads_it(tmp_path, memory_root, where):
    root = str(tmp_path) if where == "path" else memory_root
    images, entities = crossing_flight("f1", frames=6, empty={1})
    entities.append(entity("f1", 3, [1.0, 2.0, 3.0, 4.0], None, name="Bird1"))
    write_aot(root, {"f1": (images, entities)})
    [(flight, data)] = aot_flights(root).items()
    assert flight == "f1" and data["fps"] == 10.0 and (data["width"], data["height"]) == (160, 96)
    numbers = [frame[0] for frame in data["frames"]]
    assert numbers == list(range(6))
    assert data["frames"][1][2] == []                          # the entity without an id
    bird = data["frames"][3][2][1]
    assert bird == ["Bird1", [1.0, 2.0, 3.0, 4.0], None, 1.0]  # NaN range: not a planned intruder
    airplane = data["frames"][0][2][0]
    assert airplane[0] == "Airplane1" and airplane[2] == 1000.0
    assert json.loads(json.dumps(data)) == data                # JSON-ready (no NaN)
    check_aot_frames(root, flight, data["frames"])
    image = read_aot_frame(root, data["frames"][2][1])
    assert image.shape == (96, 160) and image.dtype == np.uint8
    assert np.array_equal(image, images[2])


def test_an_aot_json_that_names_absent_frames_is_named(tmp_path):
    images, entities = crossing_flight("f2", frames=4)
    write_aot(tmp_path, {"f2": (images, entities)})
    flights = aot_flights(tmp_path)
    (tmp_path / flights["f2"]["frames"][2][1]).unlink()
    with pytest.raises(DatasetError, match=r"^ImageSets/groundtruth.json names 1 of the flight's 4 "
                                           r"frames that are not there \(first: Images/f2/"):
        check_aot_frames(tmp_path, "f2", flights["f2"]["frames"])
    write_aot(tmp_path, {"f3": crossing_flight("f3", frames=2)}, write_images=False)
    with pytest.raises(DatasetError, match="names 2 of the flight's 2 frames"):
        check_aot_frames(tmp_path, "f3", aot_flights(tmp_path)["f3"]["frames"])


@pytest.mark.parametrize("truth, message", [
    ("{", "not JSON"),
    ("[]", "no \"samples\" object of flights"),
    ('{"samples": {"f": {"entities": []}}}', "flight f: needs \"metadata\" with \"fps\""),
    ('{"samples": {"f": {"metadata": {"fps": 0}, "entities": []}}}', "fps must be positive"),
    ('{"samples": {"f": {"metadata": {"fps": 10}, "entities": [{"time": 1}]}}}',
     "flight f: entity 0: needs \"blob\""),
    ('{"samples": {"f": {"metadata": {"fps": 10}, "entities": '
     '[{"time": 1, "blob": {"frame": -2}}]}}}', "frame must be a non-negative integer, not -2"),
    ('{"samples": {"f": {"metadata": {"fps": 10}, "entities": '
     '[{"time": 1, "blob": {"frame": 0}, "id": "A", "bb": [1, 2, 3]}]}}}',
     "\"bb\" must be [left, top, width, height], not [1, 2, 3]"),
    ('{"samples": {"f": {"metadata": {"fps": 10}, "entities": '
     '[{"time": 1, "blob": {"frame": 0, "range_distance_m": "far"}, "id": "A", '
     '"bb": [1, 2, 3, 4]}]}}}', "range must be a number, not 'far'"),
])
def test_a_malformed_aot_json_is_one_line(tmp_path, truth, message):
    (tmp_path / "ImageSets").mkdir()
    (tmp_path / "ImageSets" / "groundtruth.json").write_text(truth)
    with pytest.raises(DatasetError) as error:
        aot_flights(tmp_path)
    assert str(error.value).startswith(f"{tmp_path}/ImageSets/groundtruth.json: ")
    assert message in str(error.value) and "\n" not in str(error.value)


def test_aot_root_without_ground_truth(tmp_path):
    with pytest.raises(DatasetError, match=f"^{tmp_path}/ImageSets/groundtruth.json: no such "
                                           f"ground truth file$"):
        aot_flights(tmp_path)


def test_shared_aot_frames_read_through_the_aot_layout(tmp_path, aot_frames):
    root = shared_aot_root(tmp_path, aot_frames)
    flights = aot_flights(f"file://{root}")
    assert len(flights) == 10
    for flight, data in flights.items():
        check_aot_frames(root, flight, data["frames"])
    first = next(iter(flights.values()))["frames"][0][1]
    assert read_aot_frame(root, first).shape == (2048, 2448)
