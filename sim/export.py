"""Verilog export of any kernel, for Verilator and for reading."""

from pathlib import Path

from amaranth.back import verilog

__all__ = ["export_verilog"]


def export_verilog(component, name, path):
    """Write ``component`` as a Verilog module ``name`` to ``path`` and return the path.

    Ports are named after the component's signature members, flattened with ``__``
    (``i__valid``, ``i__payload``, ``o__ready``…), plus ``clk`` and ``rst``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(verilog.convert(component, name=name, emit_src=False))
    return path
