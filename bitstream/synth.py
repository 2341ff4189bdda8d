"""Resource figures of one kernel: Yosys ``synth_ecp5`` on its exported Verilog (YoWASP)."""

import json
import subprocess
from pathlib import Path

from ..sim.export import export_verilog
from ..sim.toolchain import tool_environ

__all__ = ["synthesize", "blocks", "OLDER_XAIGER"]

_CELLS = {"lut4": "LUT4", "ff": "TRELLIS_FF", "ebr": "DP16KD", "mult18": "MULT18X18D",
          "carry": "CCU2C"}


#: Yosys 0.70's older AIGER writer for abc9 (docs/hardware.md, "A synthesis bug"): where the
#: default one makes ABC fail on a kernel, the figures come from this flow instead.
OLDER_XAIGER = "scratchpad -set abc9.xaiger 1; "


def _yosys(source, name, work_dir, synth, stats):
    env = tool_environ()

    def run(prefix):
        return subprocess.run(
            [env["YOSYS"], "-q", "-p", f"read_verilog {source.name}; {prefix}{synth} -top {name}; "
                                       f"tee -q -o {stats.name} stat -json"],
            cwd=work_dir, env=env, capture_output=True, text=True)

    result, older = run(""), False
    if result.returncode != 0 and not result.stderr.strip():
        # ABC died without a word (threshold k = 31 at 2304 wide): once more, the older writer.
        result, older = run(OLDER_XAIGER), True
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or [f"exit code {result.returncode}"])[-1]
        raise RuntimeError(f"Yosys failed on {name}: {last}")
    return json.loads(stats.read_text()), older


def synthesize(component, name, work_dir):
    """Synthesise ``component`` alone for the ECP5; return its cell counts.

    Returns
    -------
    dict
        ``lut4``, ``ff``, ``ebr`` (DP16KD block RAMs), ``mult18`` (MULT18X18D), ``carry``
        (CCU2C, two carry-chain bits each), as counted by Yosys before place and route;
        ``abc9_xaiger`` True when only the older AIGER writer synthesised it
        (:data:`OLDER_XAIGER`).
    """
    work_dir = Path(work_dir)
    source = export_verilog(component, name, work_dir / f"{name}.v")
    stats, older = _yosys(source, name, work_dir, "synth_ecp5", work_dir / f"{name}.stat.json")
    cells = stats["design"]["num_cells_by_type"]
    figures = {key: int(cells.get(cell, 0)) for key, cell in _CELLS.items()}
    return figures | {"abc9_xaiger": True} if older else figures


def blocks(component, name, work_dir):
    """Synthesise ``component`` unflattened; its cells per block (each direct submodule with
    everything below it, and the component's own logic as ``(own logic)``).

    Returns
    -------
    dict
        block → ``lut4`` (LUT4 plus two per CCU2C carry cell: what nextpnr counts as
        ``TRELLIS_COMB``), ``ff``, ``ebr``, ``mult18``, ``lutram`` (TRELLIS_DPR16X4). The sum
        is a little above the flattened design's, which Yosys optimises across blocks.
    """
    work_dir = Path(work_dir)
    source = export_verilog(component, name, work_dir / f"{name}.v")
    stats, _ = _yosys(source, name, work_dir, "synth_ecp5 -noflatten",
                   work_dir / f"{name}.blocks.json")
    table = {}
    for module, figures in stats["modules"].items():
        path = module.lstrip("\\").split(".")
        block = path[1].split("$")[0] if len(path) > 1 else "(own logic)"
        cells = figures["num_cells_by_type"]
        row = table.setdefault(block, dict.fromkeys(("lut4", "ff", "ebr", "mult18", "lutram"), 0))
        row["lut4"] += cells.get("LUT4", 0) + 2 * cells.get("CCU2C", 0)
        row["ff"] += cells.get("TRELLIS_FF", 0)
        row["ebr"] += cells.get("DP16KD", 0)
        row["mult18"] += cells.get("MULT18X18D", 0)
        row["lutram"] += cells.get("TRELLIS_DPR16X4", 0)
    return dict(sorted(table.items(), key=lambda item: -item[1]["lut4"]))


def kernel_table(max_width=2304, max_roi=128):
    """The kernels at the widths the docs report: label → (component factory, module name)."""
    from ..rtl.centroid import Centroid
    from ..rtl.contrast import LocalContrast
    from ..rtl.kalman import KalmanFilter
    from ..rtl.morph import Morph
    from ..rtl.recall import Recall
    from ..rtl.roi import RoiCapture
    from ..rtl.segment import RoiSegment
    from ..rtl.threshold import AdaptiveThreshold
    from ..rtl.weighted import WeightedCentroid

    table = {f"threshold k={k}, max width {max_width}":
             (lambda k=k: AdaptiveThreshold(max_width=max_width, k=k), "threshold")
             for k in (7, 15, 31)}
    table.update({
        f"local contrast s=3 d=3, max width {max_width}":
            (lambda: LocalContrast(max_width=max_width, s=3, d=3), "contrast"),
        f"morph close, max width {max_width}":
            (lambda: Morph(operation="close", max_width=max_width), "morph"),
        "centroid, 4096x4096": (Centroid, "centroid"),
        f"ROI capture gray, {max_roi}x{max_roi}":
            (lambda: RoiCapture(bits=8, max_roi=max_roi, max_width=max_width), "roi"),
        f"ROI capture binary, {max_roi}x{max_roi}":
            (lambda: RoiCapture(bits=1, max_roi=max_roi, max_width=max_width), "roi"),
        f"recall, {max_roi}x{max_roi}": (lambda: Recall(max_width=max_roi, max_height=max_roi), "recall"),
        f"ROI segmentation k=7, {max_roi}x{max_roi}": (lambda: RoiSegment(k=7, max_roi=max_roi), "segment"),
        f"weighted centroid, {max_roi}x{max_roi}":
            (lambda: WeightedCentroid(max_roi=max_roi), "weighted"),
        "Kalman filter block": (KalmanFilter, "kalman"),
    })
    return table
