"""The field tables of the device contract: what a build fixes, what a configuration sets, what a
result record reports (``docs/protocol.md``).

Each table lists its fields in wire order with their wire type, their valid range where it
matters and their meaning. Everything else is made from them: the struct formats of
:mod:`lanner.golden.protocol`, the gateware's layouts (:mod:`lanner.rtl.protocol`,
:mod:`lanner.rtl.system`), the checks of the golden device, the gateware decoder and the host
(:func:`check`), and the tables of ``docs/protocol.md`` (:func:`markdown`).
"""

from dataclasses import dataclass

from . import _check
from .kalman import F_COV, NOISE_MAX
from .confirm import MAX_M

__all__ = ["Field", "WIRE", "BUILD_FIELDS", "CONFIG_FIELDS", "RESULT_FIELDS", "struct_format",
           "limits", "check", "markdown", "update_markdown"]

#: Wire types: struct code, low, high.
WIRE = {
    "u8": ("B", 0, (1 << 8) - 1), "bool": ("B", 0, 1), "u16": ("H", 0, (1 << 16) - 1),
    "i16": ("h", -(1 << 15), (1 << 15) - 1), "u32": ("I", 0, (1 << 32) - 1),
    "i32": ("i", -(1 << 31), (1 << 31) - 1), "u64": ("Q", 0, (1 << 64) - 1),
}


@dataclass(frozen=True)
class Field:
    """One field of a table.

    Members
    -------
    name : str
        The field's name; ``group.member`` for a member of a nested tuple (a result's moments).
    wire : str
        Its wire type, a key of :data:`WIRE` (little-endian; ``bool`` is a byte 0 or 1).
    meaning : str
    low, high : int, str or None
        Its valid range, inclusive; None: the wire type's. A str names the field or build
        parameter that bounds it (``max_window``, ``confirm_m``).
    odd : bool
        Only odd values are valid.
    """
    name: str
    wire: str
    meaning: str
    low: int | str | None = None
    high: int | str | None = None
    odd: bool = False

    @property
    def code(self):
        return WIRE[self.wire][0]

    @property
    def signed(self):
        return WIRE[self.wire][1] < 0

    @property
    def bits(self):
        return 8 * {"B": 1, "H": 2, "I": 4, "Q": 8}[self.code.upper()]


_WINDOW = dict(low=3, high="max_window", odd=True)
_NOISE = dict(low=0, high=NOISE_MAX)

#: What a bitstream fixes (:class:`lanner.golden.build.Build`), in INFO's wire order.
BUILD_FIELDS = (
    Field("max_width", "u16", "widest frame, px", 1),
    Field("max_height", "u16", "tallest frame, px", 1),
    Field("max_roi", "u16", "largest ROI side, px", 1),
    Field("max_window", "u8", "largest threshold window (`k_g`, `k_r`)", 3, odd=True),
    Field("contrast", "u8", "highest `polarity_l`: 3 with the local-contrast stage, 0 without",
          0, 3),
    Field("weights", "u8", "highest `weighted`: 1 with the contrast-weighted centroid, 0 without",
          0, 1),
)

#: The runtime configuration (:class:`lanner.golden.system.Config`, Kalman parameters flat), in
#: CONFIG's wire order.
CONFIG_FIELDS = (
    Field("k_g", "u8", "global threshold window", **_WINDOW),
    Field("c_g", "i16", "global threshold offset, gray levels", -256, 255),
    Field("polarity", "u8", "global threshold polarity: 1 dark, 2 bright, 3 both", 1, 3),
    Field("c_l", "u8", "local-contrast threshold, half gray levels", 1),
    Field("polarity_l", "u8", "local-contrast polarity: 0 none (the stage off), 1 dark, 2 bright, "
          "3 both", 0, "contrast"),
    Field("k_r", "u8", "ROI thresholds' window (both polarities)", **_WINDOW),
    Field("c_r", "i16", "ROI thresholds' offset, gray levels", -256, 255),
    Field("weighted", "bool", "the measurement: 1 the silhouette's contrast-weighted centroid, "
          "0 its binary centroid", 0, "weights"),
    Field("margin", "u8", "ROI margin around the wingspan, px"),
    Field("growth", "u8", "while a track exists, a silhouette as wide or tall as 2 × the "
          "predicted wingspan (at least this) + this is no measurement, px (128 and more: only "
          "`blob_max`)"),
    Field("max_passes", "u8", "recall pass cap", 1),
    Field("blob_max", "u8", "a candidate blob or silhouette is narrower and lower than this, px",
          1),
    Field("blob_min", "u16", "fewest pixels of a candidate blob", 1),
    Field("sky_margin", "u8", "rows kept clear above the sky limit"),
    Field("sky_step", "u8", "a row whose gray sum differs from the row 8 above by more than "
          "this a pixel is the sky limit; 0: none"),
    Field("confirm_n", "u8", "measurements of the last `confirm_m` frames that confirm a track",
          1, "confirm_m"),
    Field("confirm_m", "u8", "frames of the confirmation's history", 1, MAX_M),
    Field("q", "u32", f"Kalman process noise of x and y, px²/frame⁴ × 2^{F_COV}", **_NOISE),
    Field("q_wing", "u32", f"Kalman process noise of the wingspan, px²/frame⁴ × 2^{F_COV}",
          **_NOISE),
    Field("r", "u32", f"Kalman measurement noise of x and y, px² × 2^{F_COV}", **_NOISE),
    Field("r_wing", "u32", f"Kalman measurement noise of the wingspan, px² × 2^{F_COV}",
          **_NOISE),
    Field("v_var", "u32", f"initial velocity variance of a track, px²/frame² × 2^{F_COV}",
          **_NOISE),
    Field("miss_limit", "u8", "misses in a row before a track is lost"),
)


def _moments(group, what):
    return (
        Field(f"{group}.count", "u32", f"{what}: pixels"),
        Field(f"{group}.sum_x", "u64", f"{what}: Σ column"),
        Field(f"{group}.sum_y", "u64", f"{what}: Σ row"),
        Field(f"{group}.xmin", "u16", f"{what}: bounding box, first column"),
        Field(f"{group}.xmax", "u16", f"{what}: last column"),
        Field(f"{group}.ymin", "u16", f"{what}: first row"),
        Field(f"{group}.ymax", "u16", f"{what}: last row"),
    )


#: One frame's result (:class:`lanner.golden.system.Record`), in RESULT's wire order.
RESULT_FIELDS = (
    Field("frame", "u32", "frame number since the last configuration or reset (mod 2³²)"),
    Field("status", "u8", "0 acquiring, 1 tracking, 2 coasting, 3 lost"),
    Field("flags", "u8", "bit 0 recall not converged, bit 1 Kalman saturated, bit 2 silhouette "
          "rejected (wider than `blob_max`, or than the track's `growth` allows)"),
    *_moments("global_moments", "gated binary image"),
    *_moments("blob", "selected candidate blob (zeros: none)"),
    Field("sky", "u16", "rows 0 .. sky − 1 were inside the gates"),
    Field("roi.x", "u16", "ROI stored: first column"),
    Field("roi.y", "u16", "first row"),
    Field("roi.w", "u16", "width (0: no ROI)"),
    Field("roi.h", "u16", "height"),
    Field("passes", "u8", "recall passes run"),
    *_moments("silhouette", "silhouette, in ROI coordinates"),
    Field("measured", "bool", "the silhouette gave a measurement"),
    Field("detected", "bool", "a measurement of a confirmed track: x, y, wing are set"),
    Field("x", "i32", "measured centroid column, px × 2¹⁶ (0 unless detected)"),
    Field("y", "i32", "measured centroid row, px × 2¹⁶"),
    Field("wing", "i32", "measured wingspan (bounding box width), px × 2¹⁶"),
    Field("prediction.x", "i32", "predicted column for the next frame, px × 2¹⁶"),
    Field("prediction.y", "i32", "predicted row, px × 2¹⁶"),
    Field("prediction.wing", "i32", "predicted wingspan, px × 2¹⁶"),
    Field("prediction.var_x", "u32", "its variance, px² × 2⁸"),
    Field("prediction.var_y", "u32", "px² × 2⁸"),
    Field("prediction.var_wing", "u32", "px² × 2⁸"),
    Field("prediction.status", "u8", "track: 0 idle, 1 tracking, 2 coasting, 3 lost"),
    Field("prediction.misses", "u8", "misses in a row"),
    Field("prediction.saturated", "u8", "bit n: a result of axis n (x, y, wing) was clamped"),
)


def struct_format(fields):
    """The :mod:`struct` format of a table (little-endian, no padding)."""
    return "<" + "".join(field.code for field in fields)


def _bounds(field):
    """(low, high) of ``field``, the wire type's where it gives none, names left as they are."""
    _, low, high = WIRE[field.wire]
    return (low if field.low is None else field.low, high if field.high is None else field.high)


def limits(field, values):
    """(low, high) of ``field``, its named bounds looked up in ``values``."""
    return tuple(values[b] if isinstance(b, str) else b for b in _bounds(field))


def check(fields, values, limit_values=None):
    """Check ``values`` (name → int) against a table; ``ValueError`` naming the first bad field.

    Parameters
    ----------
    fields : tuple of Field
    values : dict
        A value for every field of ``fields`` (and nothing else).
    limit_values : dict, optional
        The build parameters that bound some fields (``max_window``, ``contrast``): a
        :meth:`~lanner.golden.build.Build.sizes`.
    """
    names = [field.name for field in fields]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ValueError(f"no field {unknown[0]!r}; the fields are {', '.join(names)}")
    values = {field.name: _check.integer(values[field.name], field.name) for field in fields}
    bounds = {**(limit_values or {}), **values}
    for field in fields:
        value = values[field.name]
        low, high = limits(field, bounds)
        if field.odd and value % 2 == 0 or not low <= value <= high:
            named = next((b for b in (field.high, field.low) if isinstance(b, str)), None)
            why = f" ({named} {bounds[named]})" if named else ""
            kind = "an odd integer" if field.odd else "an integer"
            raise ValueError(f"{field.name} must be {kind} from {low} to {high}{why}, not {value}")


def markdown(fields):
    """The table as Markdown, as ``docs/protocol.md`` shows it."""
    rows, offset = ["| offset | field | wire | range | meaning |", "|---|---|---|---|---|"], 0
    for field in fields:
        valid = ""
        if field.low is not None or field.high is not None:
            valid = ("odd " if field.odd else "") + " … ".join(
                f"`{b}`" if isinstance(b, str) else str(b) for b in _bounds(field))
        rows.append(f"| {offset} | `{field.name}` | {field.wire} | {valid} | {field.meaning} |")
        offset += field.bits // 8
    return "\n".join(rows)


_TABLES = {"BUILD_FIELDS": BUILD_FIELDS, "CONFIG_FIELDS": CONFIG_FIELDS,
           "RESULT_FIELDS": RESULT_FIELDS}


def update_markdown(text):
    """``text`` with each table that follows a line ``<!-- fields: NAME -->`` (NAME one of
    ``BUILD_FIELDS``, ``CONFIG_FIELDS``, ``RESULT_FIELDS``) replaced by :func:`markdown`'s.

    ``python -m lanner.golden.fields docs/protocol.md`` rewrites the page; a test checks that it
    would change nothing.
    """
    lines, out, n = text.split("\n"), [], 0
    while n < len(lines):
        out.append(lines[n])
        marker = lines[n].strip()
        n += 1
        if marker.startswith("<!-- fields: ") and marker.endswith(" -->"):
            out.extend(markdown(_TABLES[marker[len("<!-- fields: "):-len(" -->")]]).split("\n"))
            while n < len(lines) and lines[n].startswith("|"):
                n += 1
    return "\n".join(out)


if __name__ == "__main__":
    import sys
    from pathlib import Path

    for name in sys.argv[1:]:
        page = Path(name)
        page.write_text(update_markdown(page.read_text()))
