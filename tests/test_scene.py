"""The encounter renderer: geometry, supersampled small targets, the paper's FoV calibration."""

import json
import math

import cv2
import numpy as np
import pytest

from lanner.host.cli import main
from lanner.host.scene import ENCOUNTERS, WINGSPAN, Camera, Encounter, render_sequence, write_scene


def still(distance, camera=Camera(), **kwargs):
    encounter = Encounter("still", own_velocity=(0, 0, 0), intruder_position=(distance, 0, -300),
                          intruder_velocity=(-1e-9, 0, 0))
    return next(render_sequence(encounter, camera, frames=1, **kwargs))


@pytest.mark.parametrize("distance", [200, 300, 500, 1000])
def test_paper_fov_calibration(distance):
    """Eq. 3 of the paper, FoV = 2·atan(5.5/d) / w_a · w, on noise-free renders: it recovers the
    camera's angular scale at the image centre, 2·tan(hfov/2) for a pinhole."""
    camera = Camera()
    _, truth = still(distance, camera, noise=0, blur=0)
    fov = 2 * math.atan(5.5 / distance) / truth["rendered_wing_px"] * camera.width
    assert fov == pytest.approx(2 * math.tan(math.radians(camera.hfov) / 2), rel=0.01)


def test_paper_resolution_at_one_kilometre():
    """1024 px across 60°: about 1 m per pixel at 1 km, as in the paper."""
    camera = Camera()
    assert 1000 / camera.focal == pytest.approx(1.13, abs=0.01)


def test_small_targets_keep_their_coverage():
    """Supersampling: a target of 1-3 px still covers its projected area, which falls with the
    square of the distance, not 0 or a whole pixel, and it does not flicker as it moves by
    fractions of a pixel (with a fixed 8 samples a pixel its thin wing and fin came and went:
    0.09 to 0.47 px² at 4 km)."""
    _, near = still(1000, noise=0, blur=0)
    for distance in (3000, 6000, 10000):
        _, truth = still(distance, noise=0, blur=0)
        assert truth["visible"]
        assert truth["coverage_px"] * (distance / 1000) ** 2 == pytest.approx(
            near["coverage_px"], rel=0.1)
        assert truth["wing_px"] == pytest.approx(Camera().focal * WINGSPAN / distance)
    coverage = [truth["coverage_px"] for _, truth in render_sequence(
        ENCOUNTERS["head-on"], frames=20, fps=10.0, start=-10.0, noise=0)]
    assert np.std(coverage) < 0.1 * np.mean(coverage)


def test_truth_geometry_of_a_head_on_encounter():
    frames = list(render_sequence(ENCOUNTERS["head-on"], frames=5, fps=1.0))
    for n, (image, truth) in enumerate(frames):
        assert image.shape == (512, 1024, 3) and image.dtype == np.uint8
        assert truth["range_m"] == pytest.approx(math.hypot(3000 - 100 * n, 30))
        assert truth["direction_cam"][1] == pytest.approx(0)
        assert truth["direction_cam"][2] == pytest.approx(-30 / truth["range_m"], rel=1e-3)
        assert truth["subtended_rad"] == pytest.approx(2 * math.atan(5.5 / truth["range_m"]))
        assert truth["x"] == pytest.approx(511.5, abs=0.5)


def test_target_is_darker_and_brighter_than_the_sky():
    image, truth = still(150, noise=0, blur=0)
    gray = image[..., 1].astype(int)
    y, x = int(truth["y"]), int(truth["x"])
    patch = gray[y - 10:y + 10, x - 40:x + 40]
    sky = gray[y - 60, x]
    assert patch.min() < sky - 40 and patch.max() > sky + 20


def _contrasty_tiles(image, horizon_row, tile=32):
    """Fraction of 32×32 sky tiles whose largest |p - 15×15 box mean| reaches 20 (the global
    threshold's offset): edges and texture a local threshold sees."""
    gray = image[..., 1].astype(np.float32)
    contrast = np.abs(gray - cv2.blur(gray, (15, 15), borderType=cv2.BORDER_REPLICATE))
    rows, cols = (horizon_row - 8) // tile, image.shape[1] // tile
    tiles = contrast[:rows * tile, :cols * tile].reshape(rows, tile, cols, tile).max(axis=(1, 3))
    return float((tiles >= 20).mean())


def test_medium_clouds_are_not_clear_sky_to_a_local_threshold():
    """The renderer's clouds as real ones (docs/eval.md): the old medium clouds had no such tile,
    like clear sky; cumulus edges and back-lit rims do."""
    share = {clouds: np.mean([_contrasty_tiles(image, truth["horizon_row"]) for image, truth in
                              (still(2000, clouds=clouds, seed=seed) for seed in (1, 2))])
             for clouds in ("clear", "low", "medium", "high")}
    assert share["clear"] == share["low"] == 0, share
    assert share["medium"] > 0.1 and share["high"] > 0.3, share


def test_renders_are_deterministic_per_seed():
    first, truth = still(2000, clouds="high", seed=4)
    again, _ = still(2000, clouds="high", seed=4)
    other, _ = still(2000, clouds="high", seed=5)
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    assert truth["background"] in ("clear", "cloud")


def _steady(target_sky, clouds="medium", frames=6, **kwargs):
    encounter = Encounter("steady", own_velocity=(50, 0, 0), intruder_position=(1500, 200, -400),
                          intruder_velocity=(50, 8, 0))
    return list(render_sequence(encounter, frames=frames, clouds=clouds, seed=2,
                                target_sky=target_sky, **kwargs))


@pytest.mark.parametrize("clouds", ["low", "medium", "high"])
def test_the_target_can_have_clear_sky_or_a_cloud_behind_it(clouds):
    clear = _steady("clear", clouds)
    assert all(truth["background"] == "clear" for _, truth in clear)
    if clouds != "low":
        # Clear sky around the target, cloud edges elsewhere in the same frame.
        assert _contrasty_tiles(clear[0][0], clear[0][1]["horizon_row"]) > 0.05
    assert all(truth["background"] == "cloud" for _, truth in _steady("cloud", clouds))


@pytest.mark.parametrize("clouds", ["clear", "medium"])
def test_clouds_drift_and_the_ground_flows_past(clouds):
    frames = _steady("any", clouds, frames=11, noise=0)
    (first, truth), (last, _) = frames[0], frames[-1]
    horizon = truth["horizon_row"]
    sky = np.abs(first[:horizon - 8, :, 1].astype(int) - last[:horizon - 8, :, 1])
    ground = np.abs(first[horizon + 20:, :, 1].astype(int) - last[horizon + 20:, :, 1])
    # One second apart: the target moved a few pixels, the clouds a few more, the ground a lot.
    assert (sky > 0).mean() < 0.01 if clouds == "clear" else (sky > 2).mean() > 0.02
    assert ground.mean() > 5


def test_block_compression_flattens_the_noise_like_the_real_clips():
    """JPEG quality 60: the Halmstad clips' H.264 look, noise of a few hundredths of a level in
    flat sky with the steps at the 8-px block boundaries (docs/eval.md)."""
    def flat_sky_noise_and_blocks(quality):
        image, truth = still(2000, quality=quality)
        sky = image[:truth["horizon_row"] - 8, :, 1].astype(np.float32)
        laplacian = cv2.filter2D(sky, -1, np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32))
        steps = np.abs(np.diff(sky, axis=1))
        at_boundary = (np.arange(steps.shape[1]) % 8) == 7
        return (np.sqrt(np.pi / 2) * np.abs(laplacian[1:-1, 1:-1]).mean() / 6,
                steps[:, at_boundary].mean() / steps[:, ~at_boundary].mean())
    raw_noise, raw_blocks = flat_sky_noise_and_blocks(None)
    noise, blocks = flat_sky_noise_and_blocks(60)
    assert raw_noise == pytest.approx(2.0, rel=0.1) and raw_blocks == pytest.approx(1.0, abs=0.1)
    assert noise < 0.2 and blocks > 3


def test_tall_objects_rise_above_the_horizon_at_low_altitude():
    def skyline(altitude):
        encounter = Encounter("low", own_position=(0, 0, -altitude), own_velocity=(0, 0, 0),
                              intruder_position=(-10, 0, -altitude), intruder_velocity=(0, 0, 0))
        image, truth = next(render_sequence(encounter, noise=0, blur=0))
        band = image[truth["horizon_row"] - 6:truth["horizon_row"] - 1, :, 1].astype(int)
        return int((band < band.max() - 40).sum())
    assert skyline(300) == 0 and skyline(5) > 20


def test_scene_command_writes_frames_and_truth(tmp_path):
    out = tmp_path / "scene"
    assert main(["scene", "--encounter", "crossing", "--frames", "3", "--width", "320",
                 "--height", "160", "--out", str(out)]) == 0
    assert len(list((out / "frames").glob("*.png"))) == 3
    truth = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    assert [t["frame"] for t in truth] == [0, 1, 2]
    assert json.loads((out / "scene.json").read_text())["encounter"]["name"] == "crossing"


@pytest.mark.parametrize("camera, message", [
    (dict(width=0), "width must be a positive integer, not 0"),
    (dict(height=2.5), "height must be a positive integer, not 2.5"),
    (dict(hfov=180), "hfov must be between 0 and 180 degrees, not 180"),
    (dict(mount="wing"), "mount must be ned or body, not 'wing'"),
])
def test_camera_rejects_what_it_cannot_be(camera, message):
    with pytest.raises(ValueError, match=message):
        Camera(**camera)


@pytest.mark.parametrize("frames, fps, message", [
    (0, 10.0, "frames must be a positive integer, not 0"),
    (3, 0.0, "fps must be positive, not 0.0"),
])
def test_write_scene_rejects_an_empty_or_timeless_scene(tmp_path, frames, fps, message):
    with pytest.raises(ValueError, match=message):
        write_scene(tmp_path, "head-on", Camera(64, 32), frames, fps)
    assert not any(tmp_path.iterdir()), "nothing written"


def test_a_shorter_scene_replaces_a_longer_one_whole(tmp_path):
    """The frames of an earlier, longer scene do not stay for lanner run to take."""
    write_scene(tmp_path, "head-on", Camera(64, 32), frames=5)
    write_scene(tmp_path, "crossing", Camera(64, 32), frames=2)
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == ["00000.png", "00001.png"]
    assert len((tmp_path / "truth.jsonl").read_text().splitlines()) == 2
    assert json.loads((tmp_path / "scene.json").read_text())["frames"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames", "scene.json", "truth.jsonl"]


@pytest.mark.parametrize("stop", [KeyboardInterrupt, OSError])
def test_an_interrupted_scene_leaves_the_folder_as_it_was(tmp_path, monkeypatch, stop):
    from lanner.host import scene
    write_scene(tmp_path, "head-on", Camera(64, 32), frames=3)
    before = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    real = scene.render_sequence

    def stopped(*args, **kwargs):
        for n, frame in enumerate(real(*args, **kwargs)):
            if n == 2:
                raise stop()
            yield frame
    monkeypatch.setattr(scene, "render_sequence", stopped)
    with pytest.raises(stop):
        write_scene(tmp_path, "crossing", Camera(64, 32), frames=6)
    after = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before


def test_a_scene_is_not_written_over_frames_of_another_kind(tmp_path):
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "holiday.jpg").write_bytes(b"mine")
    with pytest.raises(ValueError, match="holds holiday.jpg, which is not a scene's frame"):
        write_scene(tmp_path, "head-on", Camera(64, 32), frames=2)
    assert [p.name for p in tmp_path.rglob("*")] == ["frames", "holiday.jpg"]


def test_scene_files_are_strict_json(tmp_path):
    write_scene(tmp_path, "head-on", Camera(64, 32), frames=2)
    json.loads((tmp_path / "scene.json").read_text(), parse_constant=pytest.fail)
    for line in (tmp_path / "truth.jsonl").read_text().splitlines():
        json.loads(line, parse_constant=pytest.fail)
