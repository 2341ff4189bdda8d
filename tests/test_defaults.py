"""The defaults, pinned against the documents that state them: ``docs/system.md``'s table
against ``Config()``, and each board's power-on configuration against the docs.

A default that drifts from its documentation (``confirm_n`` from 3 to 2, say) would otherwise
pass every twin test: golden and gateware take their defaults from the same ``Config``.
"""

import re
from pathlib import Path

import pytest

from lanner.golden.kalman import F_COV
from lanner.golden.roi import MAX_ROI
from lanner.golden.system import Config, System
from lanner.golden.threshold import Polarity

DOCS = Path(__file__).resolve().parents[1] / "docs"
KALMAN = ("q", "q_wing", "r", "r_wing", "v_var", "miss_limit")

#: The largest threshold window of each board's build (docs/hardware.md: "windows up to 7" on
#: the Cynthion; window 15 on the ULX3S), which cuts the power-on windows (docs/protocol.md).
BOARD_WINDOWS = {"cynthion": 7, "ulx3s-85f": 15}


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
    for name in set(Config._fields) - {"kalman", "polarity"}:
        assert getattr(config, name) == documented[name], name
    assert config.polarity == Polarity[documented["polarity"].upper()]
    for name in KALMAN:
        raw = getattr(config.kalman, name)
        if name == "miss_limit":
            assert raw == documented[name]
        else:       # raw fixed point, 8 fraction bits: the nearest to the documented value
            assert abs(raw - documented[name] * (1 << F_COV)) <= 0.5, (name, raw)
    assert MAX_ROI == System().max_roi == documented["max_roi"]


def power_on(board):
    """The configuration the device of ``board``'s build starts with, as the gateware's
    configuration register holds it (field by field as the packet decoder shows it).

    Today the board's build is a keyword dict with ``max_window`` and the register's initial
    value comes from ``golden.top.power_on_config`` through ``rtl.top._power_on``; this is the
    one place that knows it.
    """
    from lanner.bitstream.boards import TARGETS
    from lanner.golden.top import Device
    from lanner.rtl.top import _power_on
    build = TARGETS[board].build
    fields = _power_on(build["max_window"])
    golden = Device(**build).config             # the golden device starts the same
    flat = {**golden._asdict(), **golden.kalman._asdict()}
    assert {name: int(flat[name]) for name in fields} == fields, board
    return fields


@pytest.mark.parametrize("board", sorted(BOARD_WINDOWS))
def test_power_on_configuration_per_board(board):
    """The documented defaults, with the windows cut to the board's largest."""
    from lanner.bitstream.boards import TARGETS
    assert set(TARGETS) == set(BOARD_WINDOWS), "a board without a documented window"
    documented = documented_defaults()
    window = BOARD_WINDOWS[board]
    want = {name: value for name, value in documented.items() if name != "max_roi"}
    want.update(k_g=min(want["k_g"], window), k_r=min(want["k_r"], window),
                polarity=int(Polarity[want["polarity"].upper()]))
    for name in KALMAN[:-1]:
        want[name] = round(want[name] * (1 << F_COV))
    assert power_on(board) == want
