# amaranth: UnusedElaboratable=no
"""The bitstream flow without running it: board targets, the USB device's elaboration on each
board's platform, the ECPIX-5's PLL, nextpnr's reports turned into report.json, and the CLI's
errors. The builds themselves run in CI (`.ci/run`) and by hand: docs/hardware.md."""

import copy
import dataclasses
import functools
import json
import re
import warnings
from fractions import Fraction
from pathlib import Path

import pytest

from lanner.bitstream.boards import TARGETS, target
from lanner.golden.build import DEFAULT_BUILD, Build
import lanner.bitstream.build as flow
from lanner.bitstream.build import BuildError, parse_nextpnr_report
from lanner.bitstream.clocks import pll_dividers
from lanner.host.cli import main
from lanner.rtl.usb import UsbBridge

DATA = Path(__file__).parent / "data"
# nextpnr-ecp5's --report of a Cynthion build (LUNA's device and a loopback core).
REPORT = json.loads((DATA / "nextpnr-report.json").read_text())
# ... and of `lanner build --board ecpix5-85f` (its utilization and fmax).
ECPIX5_REPORT = json.loads((DATA / "nextpnr-report-ecpix5.json").read_text())
SMALL = Build(max_width=32, max_height=16, max_roi=16, max_window=3)
SYNC_MHZ = TARGETS["ecpix5-85f"].make_design.SYNC_MHZ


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
    with pytest.raises(ValueError, match="no board 'icebreaker'; known boards: cynthion, ecpix5-85f"):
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


@pytest.mark.parametrize("more", [-1, "8", 1.5, True])
def test_usb_bridge_rx_more(more):
    with pytest.raises(ValueError, match=f"rx_more must be a non-negative integer, not {more!r}"):
        UsbBridge(None, rx_more=more)


@functools.cache
def prepare(name):
    """A board's build files for a small top, without synthesis (once per test process)."""
    small = dataclasses.replace(TARGETS[name], build=SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)      # LUNA's Record
        return small.platform().prepare(small.design(), "lanner", **small.overrides)


def module(rtlil, name):
    """One module's text in an RTLIL file."""
    start = rtlil.index(f"\nmodule \\{name}\n")
    return rtlil[start:rtlil.index("\nend\n", start)]


DESCRIPTOR_ROM = "lanner.device.usb.USBControlEndpoint.StandardRequestHandler.get_descriptor"


def test_usb_device_elaborates_on_cynthion():
    # The Cynthion board design with a small top, up to the build files (no synthesis): the
    # AUX port's ULPI pins are constrained, LUNA's PLL clocks both domains.
    plan = prepare("cynthion")
    lpf = plan.files["lanner.lpf"]
    for pin in ("F16", "G15", "D16", "E16", "F15", "E15"):       # AUX PHY data, clk, dir, nxt, stp
        assert f'SITE "{pin}"' in lpf
    rtlil = plan.files["lanner.il"]
    assert "EHXPLLL" in rtlil and "clk_usb" in rtlil and "clk_sync" in rtlil
    # The board's synthesis options reach Yosys; the ROM they put in block RAM is LUNA's.
    script = plan.files["lanner.ys"]
    assert "synth_ecp5 -nowidelut" in script
    assert 'setattr -set ram_style "block" *.get_descriptor/m:rom' in script
    assert "memory width 32 size" in module(rtlil, DESCRIPTOR_ROM)


def test_ecpix5_target_is_the_85f_with_the_default_build():
    ecpix5 = TARGETS["ecpix5-85f"]
    assert ecpix5.device == "LFE5UM5G-85F-8BG554"
    assert ecpix5.budget == {"lut4": 83_640, "ff": 83_640, "ebr": 208, "mult18": 156}
    # What `--backend sim` runs by default, and at least the 2304 x 1152 the detector needs.
    assert ecpix5.build == DEFAULT_BUILD
    assert ecpix5.build.max_width >= 2304 and ecpix5.build.max_height >= 1152
    assert (ecpix5.build.max_window, ecpix5.build.max_roi) == (15, 128)


def test_usb_device_elaborates_on_ecpix5():
    # The PHY on the USB-C port clocks `usb` (LUNA takes its clock) and is constrained to its
    # 60 MHz; `sync` comes from the 100 MHz oscillator through the PLL, held in reset until lock.
    plan = prepare("ecpix5-85f")
    lpf = plan.files["lanner.lpf"]
    for pin in ("M26", "L25", "L26", "K25", "K26", "J23", "P25", "H25",   # data
                "H24", "F22", "F23", "H23", "E23", "K23"):          # clk, dir, nxt, stp, rst; 100 MHz
        assert f'SITE "{pin}"' in lpf
    assert 'FREQUENCY PORT "ulpi_0__clk__io" 60000000.0 HZ;' in lpf
    assert 'FREQUENCY PORT "clk100_0__io" 100000000.0 HZ;' in lpf
    rtlil = plan.files["lanner.il"]
    pll = module(rtlil, "lanner.clocks.pll")
    dividers = pll_dividers(100, SYNC_MHZ)
    for parameter, value in (("CLKI_DIV", dividers.clki_div), ("CLKFB_DIV", dividers.clkfb_div),
                             ("CLKOP_DIV", dividers.clkop_div)):
        assert f"parameter \\{parameter} {value}\n" in pll
    assert "connect \\CLKI \\clk100_0__i" in pll and "connect \\LOCK \\locked" in pll
    assert "input 1  \\locked" in module(rtlil, "lanner.clocks.pll.reset")  # the reset synchroniser


def test_both_boards_serve_the_same_descriptors():
    # One device definition (rtl.usb.UsbDevice): the control endpoint's descriptor ROM holds
    # the same bytes on both boards, beside the same two stream endpoints.
    cynthion, ecpix5 = (prepare(name).files["lanner.il"] for name in ("cynthion", "ecpix5-85f"))
    roms = [re.search(r"cell \$meminit_v2 .*?connect \\DATA (\S+)\n", module(rtlil, DESCRIPTOR_ROM),
                      re.DOTALL).group(1) for rtlil in (cynthion, ecpix5)]
    assert roms[0] == roms[1] and roms[0].startswith("1760'")       # 55 words of 32 bits
    # ... and the same modules in the device's USB block (its endpoints among them).
    cynthion_usb, ecpix5_usb = (set(re.findall(r"\nmodule \\(lanner\.device\.usb\.\S+)\n", rtlil))
                                for rtlil in (cynthion, ecpix5))
    assert cynthion_usb == ecpix5_usb
    assert "lanner.device.usb.USBStreamInEndpoint" in ecpix5_usb


@pytest.mark.parametrize("input_mhz, output_mhz, dividers", [
    (100, 75, (4, 3, 10)),          # the ECPIX-5's pipeline clock: PFD 25 MHz, VCO 750 MHz
    (100, 62.5, (8, 5, 12)),
    (60, 60, (1, 1, 13)),
])
def test_pll_dividers(input_mhz, output_mhz, dividers):
    found = pll_dividers(input_mhz, output_mhz)
    assert (found.clki_div, found.clkfb_div, found.clkop_div) == dividers
    assert found.output_mhz == Fraction(str(output_mhz))
    assert 400 <= found.vco_mhz <= 800 and found.pfd_mhz >= Fraction(3125, 1000)


@pytest.mark.parametrize("input_mhz, output_mhz, message", [
    (100, 66.666, "no ECP5 PLL dividers make exactly 66.666 MHz from 100.0 MHz"),
    (100, 401, "PLL output must be within 3.125-400 MHz, not 401.0 MHz"),
    (100, 3, "PLL output must be within 3.125-400 MHz, not 3.0 MHz"),
    (5, 60, "PLL input must be within 8-400 MHz, not 5.0 MHz"),
])
def test_pll_dividers_refuse(input_mhz, output_mhz, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        pll_dividers(input_mhz, output_mhz)


def test_ecpix5_report_names_both_clocks():
    # Amaranth names the PLL's net `clk` (sync) and the PHY's `usb_clk`; LUNA `clk_usb`.
    fields = parse_nextpnr_report(ECPIX5_REPORT, TARGETS["ecpix5-85f"].budget)
    assert set(fields["fmax_mhz"]) == {"sync", "usb"}
    assert fields["target_mhz"] == {"sync": SYNC_MHZ, "usb": 60.0}
    assert fields["pll"] == 1 and fields["budget_met"] and fields["timing_met"]


def test_ecpix5_budget_is_the_whole_85f():
    # Unlike the 12F (modelled on a 25F die), the 85F's die is the part: the budget is what
    # nextpnr says the device has.
    available = {key: ECPIX5_REPORT["utilization"][cell]["available"]
                 for key, cell in (("lut4", "TRELLIS_COMB"), ("ff", "TRELLIS_FF"),
                                   ("ebr", "DP16KD"), ("mult18", "MULT18X18D"))}
    assert TARGETS["ecpix5-85f"].budget == available


def canned_report(tmp_path, budget, nextpnr=REPORT):
    fields = parse_nextpnr_report(nextpnr, budget)
    return {"board": "Cynthion r1.4", "device": "LFE5U-12F-8BG256", **fields,
            "bitstream": str(tmp_path / "lanner.bit"), "seconds": 330.0}


@pytest.mark.parametrize("budget, flags, code, message", [
    ({"lut4": 12_000}, [], 0, "within budget, margins: lut4 10023"),
    ({"lut4": 1000}, [], 1, "cynthion fails: lut4 over budget by 977"),
    ({"lut4": 1000}, ["--no-budget"], 0, "not within the data-sheet budget (lut4 over budget by 977)"),
])
def test_cli_build_exit_codes(monkeypatch, tmp_path, capsys, budget, flags, code, message):
    # The flow itself is not run here: the CLI's verdict on a report.
    monkeypatch.setattr(flow, "build", lambda board, out, seed: canned_report(tmp_path, budget))
    assert main(["build", "--out", str(tmp_path), *flags]) == code
    out, err = capsys.readouterr()
    assert message in out + err
    assert "1977 LUT4" in out and "usb 96.4/60.0 MHz" in out
    assert ("within budget" in out) == (budget["lut4"] >= 1977)


def test_cli_builds_the_board_and_seed_asked_for(monkeypatch, tmp_path, capsys):
    asked = []

    def build(board, out, seed):
        asked.append((board, seed))
        return canned_report(tmp_path, TARGETS[board].budget, ECPIX5_REPORT)
    monkeypatch.setattr(flow, "build", build)
    assert main(["build", "--board", "ecpix5-85f", "--seed", "3", "--out", str(tmp_path)]) == 0
    assert asked == [("ecpix5-85f", 3)]
    out = capsys.readouterr().out
    assert "sync 73.6/62.5 MHz, usb 108.5/60.0 MHz" in out and "within budget" in out


@pytest.mark.parametrize("board, seed, expected", [
    ("cynthion", None, 1), ("ecpix5-85f", None, 2), ("ecpix5-85f", 5, 5),
])
def test_the_flow_places_with_the_board_s_seed_unless_told_one(monkeypatch, tmp_path, board,
                                                                seed, expected):
    # Stopped at the platform: the options nextpnr would be run with.
    class Stop(Exception):
        pass

    class Platform:
        def prepare(self, design, name, **options):
            raise Stop(options["nextpnr_opts"])
    monkeypatch.setattr(flow, "find_target", lambda name: dataclasses.replace(
        TARGETS[name], make_platform=Platform, make_design=lambda target: None))
    with pytest.raises(Stop) as stop:
        flow.build(board, tmp_path, seed=seed)
    assert re.search(r"--seed (\d+)", str(stop.value)).group(1) == str(expected)


def test_cli_build_missed_timing(monkeypatch, tmp_path, capsys):
    report = canned_report(tmp_path, None)
    report["slack_mhz"]["usb"] = -2.5
    monkeypatch.setattr(flow, "build", lambda board, out, seed: report)
    assert main(["build", "--out", str(tmp_path), "--no-budget"]) == 1
    assert "usb misses 60.0 MHz by 2.5 MHz" in capsys.readouterr().err


def test_cli_build_tool_failure(monkeypatch, tmp_path, capsys):
    def fail(board, out, seed):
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
