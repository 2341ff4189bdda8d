"""Runtime configuration from the command line: ``--config FILE.json`` and ``--set NAME=VALUE``.

The names are those of :data:`lanner.golden.fields.CONFIG_FIELDS` (the Kalman parameters among
them, raw fixed point as on the wire). A configuration file is a JSON object of such fields, or
the object ``lanner config`` prints, whose ``config`` member holds them (its ``board`` and
``build`` say where they came from and are not applied). What the user gives replaces the
build's defaults field by field, and the result is checked against the build before anything is
sent (``docs/protocol.md``).
"""

import json
from pathlib import Path

from ..golden import fields
from ..golden.build import config_from_values, config_values
from ..golden.threshold import Polarity

__all__ = ["board_build", "read_overrides", "apply_overrides", "describe", "fields_help"]

_NAMES = [field.name for field in fields.CONFIG_FIELDS]
_POLARITIES = {name.lower(): int(value) for name, value in Polarity.__members__.items()}
#: The polarity fields, which also take a name; the local contrast's may be "none" (off).
_POLARITY_FIELDS = {"polarity": _POLARITIES, "polarity_l": {"none": 0, **_POLARITIES}}


def _value(name, value, where):
    """An override's int; ``ValueError`` naming the field otherwise."""
    if name not in _NAMES:
        raise ValueError(f"{where}no configuration field {name!r}; the fields are "
                         f"{', '.join(_NAMES)}")
    names = _POLARITY_FIELDS.get(name, {})
    if isinstance(value, str) and value.lower() in names:
        return names[value.lower()]
    if isinstance(value, str):
        try:
            return int(value, 0)
        except ValueError:
            pass
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    also = f" or {', '.join(names)}" if names else ""
    raise ValueError(f"{where}{name} must be an integer{also}, not {value!r}")


def read_overrides(path=None, settings=()):
    """The fields a configuration file and ``--set NAME=VALUE`` settings give (a setting wins
    over the file): name → int.

    Raises
    ------
    ValueError
        One line: a file that cannot be read or is not a JSON object of configuration fields,
        a setting not of the form NAME=VALUE, an unknown field, a value that is not an integer.
    """
    overrides = {}
    if path is not None:
        where = f"{path}: "
        try:
            text = Path(path).read_text()
        except OSError as error:
            raise ValueError(f"{where}cannot be read ({error.strerror or error})") from None
        try:
            given = json.loads(text)
        except ValueError as error:
            raise ValueError(f"{where}not JSON ({error})") from None
        if isinstance(given, dict) and "config" in given:
            beside = sorted(set(given) - {"board", "build", "config"})
            if beside:
                raise ValueError(f"{where}no member {beside[0]!r} beside config (only board, "
                                 f"build)")
            given = given["config"]
        if not isinstance(given, dict):
            raise ValueError(f"{where}must hold a JSON object of configuration fields")
        overrides.update({name: _value(name, value, where) for name, value in given.items()})
    for setting in settings:
        name, equals, value = setting.partition("=")
        if not equals:
            raise ValueError(f"--set must be NAME=VALUE, not {setting!r}")
        overrides[name.strip()] = _value(name.strip(), value.strip(), "--set: ")
    return overrides


def board_build(board=None):
    """The :class:`~lanner.golden.build.Build` of a ``--board`` name, the default one without."""
    from ..bitstream.boards import target
    from ..golden.build import DEFAULT_BUILD
    return DEFAULT_BUILD if board is None else target(board).build


def apply_overrides(build, overrides):
    """``build``'s default configuration with ``overrides`` in place, checked against the build:
    a :class:`~lanner.golden.system.Config`, or ``ValueError`` naming the field, its value and
    the limit."""
    values = {**config_values(build.config), **overrides}
    fields.check(fields.CONFIG_FIELDS, values, build.sizes())
    return config_from_values(values)


def describe(board, build):
    """What ``lanner config`` prints: the board, its build's sizes and default configuration
    (a valid ``--config`` file)."""
    described = build.as_dict()
    return {"board": board, "build": {name: described[name] for name in build.sizes()},
            "config": described["config"]}


def fields_help(build):
    """The configuration fields, their ranges and ``build``'s defaults, one line each."""
    defaults = build.as_dict()["config"]
    lines = []
    for field in fields.CONFIG_FIELDS:
        low, high = fields.limits(field, {**build.sizes(), **config_values(build.config)})
        if field.high == "confirm_m":
            high = "confirm_m"
        odd = "odd " if field.odd else ""
        lines.append(f"  {field.name:<12} {defaults[field.name]!s:>8}  {odd}{low}..{high}: "
                     f"{field.meaning}")
    return "\n".join(lines)
