"""``lanner run --board/--config/--set`` and ``lanner config``: a board's build from the command
line, every configuration field settable, every bad value one line naming the field."""

import json

import cv2
import pytest

from lanner.bitstream.boards import TARGETS
from lanner.golden.build import DEFAULT_BUILD, config_values
from lanner.golden.fields import CONFIG_FIELDS, check
from lanner.golden.protocol import MAGIC_PREFIX, VERSION
from lanner.golden.system import Config, run
from lanner.golden.top import Device
from lanner.host import usb as host_usb
from lanner.host.cli import main
from lanner.sim.usb_backend import SimulatedBackend
from synthetic import moving_target


@pytest.fixture
def frames(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    frames, _ = moving_target(frames=6)
    for n, frame in enumerate(frames):
        cv2.imwrite(str(folder / f"f{n:03d}.png"), frame)
    return folder, frames


def records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_config_prints_a_board_build_and_its_defaults(capsys):
    assert main(["config", "--board", "cynthion"]) == 0
    printed = json.loads(capsys.readouterr().out)
    cynthion = TARGETS["cynthion"].build
    assert printed["board"] == "cynthion" and printed["build"] == cynthion.sizes()
    assert printed["config"] == {**config_values(cynthion.config), "polarity": "both",
                                 "polarity_l": "none"}
    assert main(["config"]) == 0
    assert json.loads(capsys.readouterr().out)["build"] == DEFAULT_BUILD.sizes()


def test_the_printed_config_is_a_config_file(frames, tmp_path, capsys):
    folder, images = frames
    assert main(["config", "--board", "cynthion"]) == 0
    file = tmp_path / "cynthion.json"
    file.write_text(capsys.readouterr().out)
    for name, extra in [("file", ["--config", str(file)]), ("board", ["--board", "cynthion"])]:
        assert main(["run", str(folder), *extra, "--out", str(tmp_path / f"{name}.jsonl")]) == 0
    # The Cynthion's defaults through the default build: the same records as the board's.
    assert (tmp_path / "file.jsonl").read_text() == (tmp_path / "board.jsonl").read_text()


def test_set_and_config_reach_the_device(frames, tmp_path):
    folder, images = frames
    file = tmp_path / "mine.json"
    file.write_text(json.dumps({"k_g": 9, "c_g": 30, "polarity": "dark", "q": 200}))
    out = tmp_path / "r.jsonl"
    assert main(["run", str(folder), "--config", str(file), "--set", "c_g=14", "--set",
                 "miss_limit=2", "--set", "r_wing=0x80", "--out", str(out)]) == 0
    config = Config(k_g=9, c_g=14, polarity=1)
    config = config._replace(kalman=config.kalman._replace(q=200, miss_limit=2, r_wing=128))
    assert records(out) == [r.as_json() for r in run(images, config)]


def test_run_help_lists_every_field_and_its_default(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    defaults = config_values(DEFAULT_BUILD.config)
    for field in CONFIG_FIELDS:
        value = "both" if field.name in ("polarity", "polarity_l") else defaults[field.name]
        assert any(line.split()[:2] == [field.name, str(value)] for line in text.splitlines()), \
            field.name


@pytest.mark.parametrize("args, content, message", [
    (["--config", "{file}"], "{k_g: 9}", "{file}: not JSON (Expecting property name"),
    (["--config", "{file}"], "[1, 2]", "{file}: must hold a JSON object of configuration fields"),
    (["--config", "{file}"], '{"k_gg": 9}', "{file}: no configuration field 'k_gg'"),
    (["--config", "{file}"], '{"k_g": 9.5}', "{file}: k_g must be an integer, not 9.5"),
    (["--config", "{file}"], '{"config": {"k_g": 9}, "extra": 1}', "no member 'extra' beside"),
    (["--config", "{file}"], '{"polarity": "up"}',
     "polarity must be an integer or dark, bright, both, not 'up'"),
    (["--config", "{file}"], '{"c_g": 300}', "c_g must be an integer from -256 to 255, not 300"),
    (["--config", "{missing}"], None, "{missing}: cannot be read (No such file"),
    (["--set", "k_g"], None, "--set must be NAME=VALUE, not 'k_g'"),
    (["--set", "kalman=3"], None, "--set: no configuration field 'kalman'"),
    (["--set", "confirm_n=5"], None, "confirm_n must be an integer from 1 to 4 (confirm_m 4), "
                                     "not 5"),
    (["--set", "v_var=16777216"], None, "v_var must be an integer from 0 to 16777215, not "),
    (["--board", "cynthion", "--set", "k_g=9"], None,
     "k_g must be an odd integer from 3 to 7 (max_window 7), not 9"),
    (["--board", "cynthion", "--backend", "sim", "--set", "k_r=15"], None,
     "k_r must be an odd integer from 3 to 7 (max_window 7), not 15"),
])
def test_a_bad_configuration_is_one_line_naming_the_field(frames, tmp_path, capsys, args,
                                                          content, message):
    folder, _ = frames
    file, missing = tmp_path / "c.json", tmp_path / "none.json"
    if content is not None:
        file.write_text(content)
    args = [arg.format(file=file, missing=missing) for arg in args]
    assert main(["run", str(folder), *args, "--out", str(tmp_path / "r.jsonl")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lanner run: error: "), err
    assert message.format(file=file, missing=missing) in err[0]
    assert not (tmp_path / "r.jsonl").exists()


def test_a_field_that_bounds_another_is_an_integer_before_it_bounds():
    """``confirm_m`` bounds ``confirm_n``: a string there is named, not compared."""
    values = {**config_values(DEFAULT_BUILD.config), "confirm_m": "4"}
    with pytest.raises(ValueError, match="confirm_m must be an integer, not '4'"):
        check(CONFIG_FIELDS, values, {"max_window": DEFAULT_BUILD.max_window})


def test_usb_takes_the_build_from_the_device(frames, tmp_path, monkeypatch, capsys):
    """A Cynthion on USB (its golden device behind the real pyusb path): its defaults are sent,
    a field beyond its build is the host's one-line error, another board's name too."""
    folder, images = frames
    cynthion = TARGETS["cynthion"].build
    monkeypatch.setattr(host_usb, "default_backend", lambda: SimulatedBackend(Device(cynthion)))
    out = tmp_path / "usb.jsonl"
    assert main(["run", str(folder), "--backend", "usb", "--out", str(out)]) == 0
    assert records(out) == [r.as_json() for r in run(images, cynthion.config, cynthion.max_roi)]
    for args, message in [
            (["--set", "k_g=9"], "the configuration does not fit the device's build: k_g must be "
                                 "an odd integer from 3 to 7 (max_window 7), not 9"),
            (["--set", "weighted=1"], "the configuration does not fit the device's build: weighted "
                                      "must be an integer from 0 to 0 (weights 0), not 1"),
            (["--board", "ecpix5-85f"], "the device's build (frames to 640x512, ROI 64, window 7, "
                                       "no local contrast, binary centroid) "
                                       "is not ecpix5-85f's (frames to 2304x2304")]:
        assert main(["run", str(folder), "--backend", "usb", *args, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err[-1].startswith("lanner run: error: ") and message in err[-1], err


def test_usb_device_of_another_version_is_exit_2(frames, tmp_path, monkeypatch, capsys):
    from lanner.golden.protocol import ERROR_PAYLOAD, NO_SEQ, Error, RecordType, record

    class Newer:
        def feed(self, data):
            return record(RecordType.ERROR, NO_SEQ, ERROR_PAYLOAD.pack(Error.BAD_VERSION, 7)) \
                if data.startswith(MAGIC_PREFIX) else b""

    monkeypatch.setattr(host_usb, "default_backend", lambda: SimulatedBackend(Newer()))
    folder, _ = frames
    assert main(["run", str(folder), "--backend", "usb", "--out", str(tmp_path / "r.jsonl")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("lanner run: error: the device speaks lanner protocol version 7, "
                              f"this host version {VERSION}")
