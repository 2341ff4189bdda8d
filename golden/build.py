"""What a bitstream fixes: :class:`Build`, the sizes it takes and the configuration it starts with.

Every part that takes build parameters takes a :class:`Build`: the golden device
(:class:`lanner.golden.top.Device`), the gateware top (:class:`lanner.rtl.top.Top`), the fast
model (:class:`lanner.sim.fast.FastModel`), the transports and the board targets
(:mod:`lanner.bitstream.boards`). A device reports its build in its INFO record
(``docs/protocol.md``), so the host learns it from the device.
"""

from dataclasses import dataclass, fields as dataclass_fields

from . import fields
from .kalman import Params
from .system import Config
from .threshold import Polarity

__all__ = ["Build", "DEFAULT_BUILD", "C_G_WITHOUT_CONTRAST", "config_values", "config_from_values",
           "check_config"]

_KALMAN = Params._fields

#: The global threshold's offset in a build without the local contrast, whose marks are then
#: the only ones (the default build's ``Config`` has it off, 255; docs/system.md step 2).
C_G_WITHOUT_CONTRAST = 20


def config_values(config):
    """A :class:`~lanner.golden.system.Config` as a flat dict (name → int) of
    :data:`~lanner.golden.fields.CONFIG_FIELDS`, the Kalman parameters beside the others."""
    values = {name: getattr(config, name) for name in Config._fields if name != "kalman"}
    values.update(config.kalman._asdict())
    return {name: int(value) for name, value in values.items()}


def config_from_values(values):
    """The :class:`~lanner.golden.system.Config` of a flat dict as :func:`config_values` makes
    (values checked by :func:`check_config` first: a polarity out of range is a ValueError)."""
    kalman = Params(**{name: values[name] for name in _KALMAN})
    rest = {name: values[name] for name in Config._fields if name != "kalman"}
    return Config(**{**rest, "polarity": Polarity(rest["polarity"]),
                     "polarity_l": Polarity(rest["polarity_l"])}, kalman=kalman)


def check_config(config, build):
    """``ValueError`` naming the first field of ``config`` that ``build`` cannot run (the field,
    its value and the limit), else None."""
    fields.check(fields.CONFIG_FIELDS, config_values(config), build.sizes())


@dataclass(frozen=True)
class Build:
    """The parameters a bitstream fixes.

    Parameters
    ----------
    max_width, max_height : int
        The largest frame taken, px; a larger one is refused whole (``oversize``).
    max_roi : int
        The largest ROI side, px.
    max_window : int
        The largest threshold window, odd: ``k_g`` and ``k_r`` go up to it.
    contrast : int
        3 when the build has the local-contrast stage (``docs/system.md``), 0 when it has none:
        ``polarity_l`` goes up to it.
    weights : int
        1 when the build has the contrast-weighted centroid (:mod:`~lanner.golden.weighted`), 0
        when it measures the binary centroid only: ``weighted`` goes up to it.
    config : Config, optional
        The configuration the device starts with and the host sends when the user gives none;
        by default :class:`~lanner.golden.system.Config`'s defaults with the windows cut to
        ``max_window``, the local contrast and the weights off without them, and without the
        local contrast the global threshold on at ``c_g`` 20 (its marks are then the only ones).
        It must be one the build runs.

    Raises
    ------
    ValueError
        A parameter out of range (:data:`~lanner.golden.fields.BUILD_FIELDS`), or a ``config``
        the build cannot run.
    """
    max_width: int = 2304
    max_height: int = 2304
    max_roi: int = 128
    max_window: int = 15
    contrast: int = 3
    weights: int = 1
    config: Config | None = None

    def __post_init__(self):
        fields.check(fields.BUILD_FIELDS, self.sizes())
        if self.contrast not in (0, 3):
            raise ValueError(f"contrast must be 0 (no local-contrast stage) or 3, not {self.contrast}")
        config = self.config
        if config is None:
            config = Config()
            config = config._replace(c_g=config.c_g if self.contrast else C_G_WITHOUT_CONTRAST,
                                     k_g=min(config.k_g, self.max_window),
                                     k_r=min(config.k_r, self.max_window),
                                     polarity_l=Polarity(min(config.polarity_l, self.contrast)),
                                     weighted=min(config.weighted, self.weights))
        if not isinstance(config, Config):
            raise ValueError(f"config must be a Config, not {config!r}")
        check_config(config, self)
        object.__setattr__(self, "config", config)

    def __str__(self):
        return (f"frames to {self.max_width}x{self.max_height}, ROI {self.max_roi}, window "
                f"{self.max_window}" + ("" if self.contrast else ", no local contrast")
                + ("" if self.weights else ", binary centroid"))

    def sizes(self):
        """The build parameters but the configuration: name → int, in INFO's order."""
        return {field.name: getattr(self, field.name) for field in fields.BUILD_FIELDS}

    def as_dict(self):
        """JSON-ready: the sizes and the default configuration (flat, polarity by name)."""
        config = config_values(self.config)
        for name in ("polarity", "polarity_l"):
            config[name] = Polarity(config[name]).name.lower() if config[name] else "none"
        return {**self.sizes(), "config": config}


assert [f.name for f in dataclass_fields(Build)] == [*(f.name for f in fields.BUILD_FIELDS),
                                                      "config"]

#: The build of the golden and sim backends when no board is named, and of the 85F boards:
#: the whole detector at full size.
DEFAULT_BUILD = Build()
