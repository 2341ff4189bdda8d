# amaranth: UnusedElaboratable=no
"""The bitstream flow without running it: board targets, the USB device's elaboration on the
Cynthion platform, nextpnr's report turned into report.json, and the CLI's errors. The build
itself runs in CI (`.ci/run`) and by hand: docs/hardware.md."""

import copy
import dataclasses
import json
import warnings
from pathlib import Path

import pytest

from lanner.bitstream.boards import TARGETS, target
from lanner.golden.build import Build
import lanner.bitstream.build as flow
from lanner.bitstream.build import BuildError, parse_nextpnr_report
from lanner.host.cli import main
from lanner.rtl.usb import UsbBridge

# nextpnr-ecp5's --report of a Cynthion build (LUNA's device and a loopback core).
REPORT = json.loads((Path(__file__).parent / "data" / "nextpnr-report.json").read_text())


def test_report_fields_from_nextpnr():
    fields = parse_nextpnr_report(REPORT, {"lut4": 12_000, "ebr": 32, "mult18": 28})
    assert fields["lut4"] == 1977 and fields["ff"] == 986 and fields["ebr"] == 6
    assert fields["mult18"] == 0 and fields["pll"] == 1
    assert fields["fmax_mhz"] == {"sync": 133.69, "usb": 96.4}
    assert fields["target_mhz"] == {"sync": 120.0, "usb": 60.0}
    assert fields["slack_mhz"] == {"sync": 13.69, "usb": 36.4}
    assert fields["timing_met"] is True
    assert fields["margin"] == {"lut4": 12_000 - 1977, "ebr": 26, "mult18": 28}
    assert fields["budget_met"] is True


def test_report_flags_missed_timing_and_budget():
    report = copy.deepcopy(REPORT)
    report["fmax"]["$glbnet$clocks.clk_sync"]["achieved"] = 100.0
    fields = parse_nextpnr_report(report, {"lut4": 1000, "ebr": 32})
    assert fields["timing_met"] is False and fields["slack_mhz"]["sync"] == -20.0
    assert fields["budget_met"] is False and fields["margin"]["lut4"] == 1000 - 1977
    assert "budget" not in parse_nextpnr_report(REPORT)


@pytest.mark.parametrize("broken, message", [
    ({}, r"not in the expected form \(KeyError\('utilization'\)\)"),
    ({"utilization": {}, "fmax": {}}, "names no clock: the design has no clocked logic"),
    ({"utilization": [], "fmax": {"c": {"achieved": 1}}}, r"not in the expected form \(Attr")])
def test_unreadable_report_is_a_build_error(broken, message):
    with pytest.raises(BuildError, match=message):
        parse_nextpnr_report(broken)


def test_unknown_board():
    with pytest.raises(ValueError, match="no board 'icebreaker'; known boards: cynthion, ulx3s-85f"):
        target("icebreaker")


def test_cli_rejects_unknown_board(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["build", "--board", "icebreaker"])
    assert exit.value.code == 2
    assert "invalid choice: 'icebreaker'" in capsys.readouterr().err


def test_cynthion_target_is_the_12f_within_its_data_sheet():
    cynthion = TARGETS["cynthion"]
    assert cynthion.device == "LFE5U-12F-8BG256"
    assert cynthion.budget == {"lut4": 12_000, "ff": 12_000, "ebr": 32, "mult18": 28}


@pytest.mark.parametrize("depth", [0, 1, 3, 1000, "8"])
def test_usb_bridge_fifo_depths(depth):
    with pytest.raises(ValueError, match="rx_depth must be a power of 2 of at least 2"):
        UsbBridge(None, rx_depth=depth)


def test_usb_device_elaborates_on_cynthion():
    # The Cynthion board design with a small top, up to the build files (no synthesis): the
    # AUX port's ULPI pins are constrained, LUNA's PLL clocks both domains.
    small = dataclasses.replace(TARGETS["cynthion"], build=Build(
        max_width=32, max_height=16, max_roi=16, max_window=3))
    platform = small.platform()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)      # LUNA's Record
        plan = platform.prepare(small.design(), "lanner", **small.overrides)
    lpf = plan.files["lanner.lpf"]
    for pin in ("F16", "G15", "D16", "E16", "F15", "E15"):       # AUX PHY data, clk, dir, nxt, stp
        assert f'SITE "{pin}"' in lpf
    rtlil = plan.files["lanner.il"]
    assert "EHXPLLL" in rtlil and "clk_usb" in rtlil and "clk_sync" in rtlil
    # The board's synthesis options reach Yosys; the ROM they put in block RAM is LUNA's.
    script = plan.files["lanner.ys"]
    assert "synth_ecp5 -nowidelut" in script
    assert 'setattr -set ram_style "block" *.get_descriptor/m:rom' in script
    assert "\nmodule \\lanner.device.usb.USBControlEndpoint.StandardRequestHandler.get_descriptor\n" \
        in rtlil and "memory width 32 size" in rtlil


def test_85f_comparison_elaborates():
    # The pipeline at the fast model's sizes behind the ULX3S serial port, up to the build files.
    small = dataclasses.replace(TARGETS["ulx3s-85f"], build=Build(
        max_width=32, max_height=16, max_roi=16, max_window=3))
    assert small.device == "LFE5U-85F-6BG381"
    plan = small.platform().prepare(small.design(), "lanner")
    assert 'SITE "M1"' in plan.files["lanner.lpf"] and 'SITE "L4"' in plan.files["lanner.lpf"]


def canned_report(tmp_path, budget):
    fields = parse_nextpnr_report(REPORT, budget)
    return {"board": "Cynthion r1.4", "device": "LFE5U-12F-8BG256", **fields,
            "bitstream": str(tmp_path / "lanner.bit")}


@pytest.mark.parametrize("budget, flags, code, message", [
    ({"lut4": 12_000}, [], 0, "within budget, margins: lut4 10023"),
    ({"lut4": 1000}, [], 1, "cynthion fails: lut4 over budget by 977"),
    ({"lut4": 1000}, ["--no-budget"], 0, "not within the data-sheet budget (lut4 over budget by 977)"),
])
def test_cli_build_exit_codes(monkeypatch, tmp_path, capsys, budget, flags, code, message):
    # The flow itself is not run here: the CLI's verdict on a report.
    monkeypatch.setattr(flow, "build", lambda board, out: canned_report(tmp_path, budget))
    assert main(["build", "--out", str(tmp_path), *flags]) == code
    out, err = capsys.readouterr()
    assert message in out + err
    assert "1977 LUT4" in out and "usb 96.4/60.0 MHz" in out
    assert ("within budget" in out) == (budget["lut4"] >= 1977)


def test_cli_build_missed_timing(monkeypatch, tmp_path, capsys):
    report = canned_report(tmp_path, None)
    report["slack_mhz"]["usb"] = -2.5
    monkeypatch.setattr(flow, "build", lambda board, out: report)
    assert main(["build", "--out", str(tmp_path), "--no-budget"]) == 1
    assert "usb misses 60.0 MHz by 2.5 MHz" in capsys.readouterr().err


def test_cli_build_tool_failure(monkeypatch, tmp_path, capsys):
    def fail(board, out):
        raise BuildError("the build of cynthion failed (ERROR: boom); see build.log")
    monkeypatch.setattr(flow, "build", fail)
    assert main(["build", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lanner build: error: the build of cynthion failed" in err


def test_a_failed_build_names_the_tool_s_error_not_its_tally(tmp_path):
    log = tmp_path / "build.log"
    log.write_text("Info: packing\nERROR: Net 'x' is multiply driven by cell ports a.Q and b.Q\n"
                   "0 warnings, 1 error\n")
    assert flow._failed_step(log) == "ERROR: Net 'x' is multiply driven by cell ports a.Q and b.Q"
