"""The defaults, pinned against the documents that state them: ``docs/system.md``'s table
against ``Config()``, and each board's build and power-on configuration against
``docs/protocol.md``'s table of builds and its sizes against ``docs/hardware.md``'s table of
boards.

A default that drifts from its documentation (``confirm_n`` from 3 to 2, say) would otherwise
pass every twin test: golden and gateware take their defaults from the same ``Config``.
"""

import re
from pathlib import Path

import pytest

from lanner.golden.build import DEFAULT_BUILD
from lanner.golden.kalman import F_COV, Params
from lanner.golden.protocol import VERSION, RecordType, decode_info, info_packet, split_records
from lanner.golden.roi import MAX_ROI
from lanner.golden.system import Config, System
from lanner.golden.threshold import Polarity
from lanner.golden.top import Device

DOCS = Path(__file__).resolve().parents[1] / "docs"
KALMAN = ("q", "q_wing", "r", "r_wing", "v_var", "miss_limit")
POLARITIES = ("polarity", "polarity_l")


def _polarity(value):
    """A documented polarity: a name (``both``) or a number (``0``, none)."""
    return Polarity(value) if isinstance(value, int) else Polarity[value.upper()]


def documented_defaults():
    """``{name: value}`` of the table under "## Defaults" in docs/system.md."""
    text = (DOCS / "system.md").read_text()
    section = text.split("## Defaults", 1)[1].split("\n## ", 1)[0]
    found = {}
    for line in section.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not cells[0] or cells[0] in ("parameter",) or set(cells[0]) <= {"-"}:
            continue
        names = [n.strip(" `") for n in re.sub(r"^Kalman ", "", cells[0]).split(",")]
        values = [v.strip().split(" ")[0] for v in cells[1].split(",")]
        if names == ["maximum ROI (build)"]:
            names = ["max_roi"]
        assert len(names) == len(values), line
        for name, value in zip(names, values):
            found[name] = value if value.isalpha() else float(value) if "." in value else int(value)
    return found


def test_the_documented_defaults_are_config_s():
    documented = documented_defaults()
    config = Config()
    fields = set(Config._fields) - {"kalman"} | set(KALMAN) | {"max_roi"}
    assert set(documented) == fields, "docs/system.md's table and Config() name different fields"
    for name in set(Config._fields) - {"kalman", *POLARITIES}:
        assert getattr(config, name) == documented[name], name
    for name in POLARITIES:
        assert getattr(config, name) == _polarity(documented[name]), name
    for name in KALMAN:
        raw = getattr(config.kalman, name)
        if name == "miss_limit":
            assert raw == documented[name]
        else:       # raw fixed point, 8 fraction bits: the nearest to the documented value
            assert abs(raw - documented[name] * (1 << F_COV)) <= 0.5, (name, raw)
    assert MAX_ROI == System().max_roi == DEFAULT_BUILD.max_roi == documented["max_roi"]


def documented_builds():
    """``{board: (max_width, max_height, max_roi, max_window, contrast, weights, config)}`` of
    docs/protocol.md's table of builds; a row names its boards as ``--board NAME``, its local
    contrast is ``yes`` (3) or ``no`` (0), its weighted centroid ``yes`` (1) or ``no`` (0), and
    its configuration is ``Config()`` or ``Config()`` with `name` value, ... (the documented
    defaults, changed)."""
    text = (DOCS / "protocol.md").read_text()
    section = text.split("| build | frames | ROI | window | local contrast | weighted centroid "
                         "| default configuration |", 1)[1]
    defaults = documented_defaults()
    found = {}
    for line in section.split("\n\n", 1)[0].strip().splitlines()[1:]:
        name, frames, roi, window, contrast, weights, config = (
            cell.strip() for cell in line.strip("| ").split("|"))
        contrast = {"yes": 3, "no": 0}[contrast.split(" ")[0]]
        weights = {"yes": 1, "no": 0}[weights.split(" ")[0]]
        width, height = (int(v) for v in frames.split("×"))
        assert config.startswith("`Config()`"), line
        changed = {key: int(value) for key, value in re.findall(r"`(\w+)` (-?\d+)", config)}
        assert set(changed) <= set(defaults), line
        for board in re.findall(r"`--board ([\w-]+)`", name):
            found[board] = (width, height, int(roi), int(window), contrast, weights,
                            {**defaults, **changed})
    return found


def hardware_builds():
    """``{board: (max_width, max_height, max_window, max_roi)}`` of docs/hardware.md's table of
    boards: its ``lanner build --board`` row names the columns' boards, its "frames, window,
    ROI" row gives their sizes."""
    text = (DOCS / "hardware.md").read_text()
    rows = {}
    for line in text.split("## Which board for what", 1)[1].split("\n## ", 1)[0].splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    boards = [cell.strip("`") for cell in rows["`lanner build --board`"]]
    sizes = {}
    for board, cell in zip(boards, rows["frames, window, ROI"], strict=True):
        width, height, window, roi = (int(n) for n in
                                      re.fullmatch(r"(\d+) × (\d+)(?: \(.*\))?, (\d+), (\d+)",
                                                   cell).groups())
        sizes[board] = (width, height, window, roi)
    return sizes


def expected_config(documented):
    """A :class:`Config` of documented values (Kalman ones in px², rounded to fixed point)."""
    values = {name: documented[name] for name in Config._fields if name != "kalman"}
    values.update({name: _polarity(documented[name]) for name in POLARITIES})
    kalman = {name: documented[name] if name == "miss_limit"
              else round(documented[name] * (1 << F_COV)) for name in KALMAN}
    return Config(**values, kalman=Params(**kalman))


def test_every_board_s_build_is_documented():
    from lanner.bitstream.boards import TARGETS
    assert set(documented_builds()) == set(TARGETS), "docs/protocol.md's builds name other boards"
    assert set(hardware_builds()) == set(TARGETS), "docs/hardware.md's table names other boards"


@pytest.mark.parametrize("board", sorted(documented_builds()))
def test_power_on_configuration_per_board(board):
    """Each board's build (``TARGETS[board].build``) and the configuration its device starts
    with (``Build.config``: the gateware's configuration register and the golden device start
    with it, and INFO reports it) as docs/protocol.md's table gives them."""
    from lanner.bitstream.boards import TARGETS
    width, height, roi, window, contrast, weights, documented = documented_builds()[board]
    build = TARGETS[board].build
    assert build.sizes() == {"max_width": width, "max_height": height, "max_roi": roi,
                             "max_window": window, "contrast": contrast, "weights": weights}
    assert hardware_builds()[board] == (width, height, window, roi), "docs/hardware.md differs"
    assert build.config == expected_config(documented)
    device = Device(build)
    assert device.config == build.config
    [(kind, _, payload)], rest = split_records(device.feed(info_packet(0)))
    assert kind == RecordType.INFO and rest == b""
    assert decode_info(payload) == (VERSION, build)


def test_the_default_build_is_documented():
    """``DEFAULT_BUILD`` (golden and sim backends without a board): docs/protocol.md's first
    row, ``Config()`` with windows up to 15."""
    assert DEFAULT_BUILD.sizes() == dict(max_width=2304, max_height=2304, max_roi=128,
                                         max_window=15, contrast=3, weights=1)
    assert DEFAULT_BUILD.config == Config() == expected_config(documented_defaults())
