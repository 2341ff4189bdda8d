"""Board targets: which platform, which gateware on it, at which sizes, within which budget.

Both boards carry the top behind one USB device (:class:`lanner.rtl.usb.UsbDevice`: LUNA's
high-speed device on a ULPI PHY, the same descriptors and endpoints); only the PHY and the
clocks differ (docs/hardware.md). ``cynthion``: Cynthion r1.4's LFE5U-12F, sized to fit the
12F's data sheet although nextpnr models it on a 25F die. ``ecpix5-85f``: the ECPIX-5's
LFE5UM5G-85F with the whole detector at the sizes of the fast model (frames to 2304 × 2304,
windows to 15, ROI 128), its pipeline on a PLL of its own: the default build
(:data:`~lanner.golden.build.DEFAULT_BUILD`), as the golden and sim backends run it when no board
is named.

A board is one :class:`Target` with one :class:`~lanner.golden.build.Build`: the host runs that
build in the golden model and the fast model (``lanner run --board``), and the device reports it
(INFO).
"""

from collections.abc import Callable
from dataclasses import dataclass, field

from amaranth.hdl import *

from ..golden.build import C_G_WITHOUT_CONTRAST, DEFAULT_BUILD, Build
from ..golden.system import Config
from ..golden.threshold import Polarity

__all__ = ["Target", "TARGETS", "target"]


def _cynthion():
    from cynthion.gateware.platform import CynthionPlatformRev1D4
    return CynthionPlatformRev1D4()


def _ecpix5_85f():
    from amaranth_boards.ecpix5 import ECPIX585Platform
    return ECPIX585Platform()


@dataclass(frozen=True)
class Target:
    """One board build.

    Members
    -------
    name : str
        ``--board`` value.
    board : str
        The board, as reports name it.
    build : Build
        What the bitstream fixes: sizes and the default configuration.
    budget : dict or None
        Data-sheet resources the design must stay within (``lut4``, ``ff``, ``ebr``,
        ``mult18``); None: whatever the device holds.
    make_platform : callable
        Returns a fresh instance of the board's Amaranth platform.
    make_design : callable
        Returns the board's top-level elaboratable for the target (its build, its USB device).
    overrides : dict
        Amaranth build overrides of the board's toolchain (``synth_opts``,
        ``script_after_read``, ...), on top of those the flow sets itself.
    usb : dict or None
        Keyword arguments of the board's :class:`lanner.rtl.usb.UsbDevice` (its FIFO depths;
        ``{}``: the device's defaults); None: the board has no USB device.
    seed : int
        nextpnr's placement seed when ``lanner build`` is given none: one this design meets
        timing with and routes in minutes at (docs/hardware.md, "Seeds").
    """
    name: str
    board: str
    build: Build
    budget: dict | None
    make_platform: Callable = field(repr=False)
    make_design: Callable = field(repr=False)
    overrides: dict = field(default_factory=dict)
    usb: dict | None = None
    seed: int = 1

    def platform(self):
        """A fresh instance of the board's Amaranth platform."""
        return self.make_platform()

    def design(self):
        """The board's top-level elaboratable, of its build (and USB device)."""
        return self.make_design(self)

    def usb_device(self, bus, core, **kwargs):
        """The board's USB device carrying ``core`` on ``bus``: its ULPI PHY in the board's
        design, the UTMI side of one in simulation (``lanner.sim.usb_host``). ``kwargs`` go to
        :class:`~lanner.rtl.usb.UsbDevice` over the board's own (a test's descriptor collection,
        a smaller buffer)."""
        from ..rtl.usb import UsbDevice

        if self.usb is None:
            raise ValueError(f"board {self.name!r} has no USB device")
        return UsbDevice(bus, core, **{**self.usb, **kwargs})

    @property
    def device(self):
        platform = self.platform()
        return f"{platform.device}-{platform.speed}{platform.package}"


class _UsbBoard(Elaboratable):
    """Clocks, the USB device and the top: what every board shares.

    A board says where its ULPI PHY is (:meth:`phy`), which elaboratable makes the ``usb`` and
    ``sync`` domains (:meth:`clocks`) and the pipeline's clock (``SYNC_MHZ``); its target, how
    many bytes wait for the pipeline (``Target.usb``).
    """

    SYNC_MHZ = None

    def __init__(self, target):
        self._target = target

    def phy(self, platform):
        """The ULPI resource."""
        raise NotImplementedError

    def clocks(self, platform):
        """The elaboratable that makes the ``usb`` and ``sync`` domains."""
        raise NotImplementedError

    def elaborate(self, platform):
        from ..rtl.top import Top

        m = Module()
        m.submodules.clocks = self.clocks(platform)
        # The top on sync's clock in a domain of its own: the USB device drives its reset.
        m.domains.core = ClockDomain("core")
        m.d.comb += ClockSignal("core").eq(ClockSignal("sync"))
        m.submodules.device = self._target.usb_device(self.phy(platform),
                                                      Top(self._target.build), domain="core")
        return m


class _Cynthion(_UsbBoard):
    """The AUX port's PHY, clocked by the FPGA; LUNA's PLL makes ``usb`` and ``sync``, both 60
    MHz, from the board's 60 MHz oscillator."""

    SYNC_MHZ = 60

    def phy(self, platform):
        return platform.request(platform.default_usb_connection)

    def clocks(self, platform):
        return platform.clock_domain_generator(
            clock_frequencies={"fast": 240, "sync": self.SYNC_MHZ, "usb": 60})


class _Ecpix5(_UsbBoard):
    """The USB-C port's USB3300, which clocks ``usb`` at 60 MHz itself (LUNA takes the PHY's
    clock: ``handle_clocking``); ``sync`` from the 100 MHz oscillator through a PLL."""

    # Above the bulk rate with room for a frame's ROI work; timing met with margin over seeds
    # (docs/hardware.md, "The ECPIX-5 design").
    SYNC_MHZ = 62.5

    def phy(self, platform):
        bus = platform.request("ulpi")
        # Unconstrained, nextpnr would check the PHY's clock against its 12 MHz default. On the
        # pin: the names of the nets behind it do not survive synthesis.
        pin = next(port for pin, port, _ in platform.iter_pins() if pin is bus.clk)
        platform.add_clock_constraint(pin.io, 60e6)
        return bus

    def clocks(self, platform):
        from .clocks import Ecp5Pll

        clock = platform.request(platform.default_clk, dir="i").i
        m = Module()
        m.domains.usb = ClockDomain()
        m.submodules.pll = Ecp5Pll(clock, platform.default_clk_frequency / 1e6, self.SYNC_MHZ)
        return m


TARGETS = {
    "cynthion": Target(
        name="cynthion", board="Cynthion r1.4", make_platform=_cynthion, make_design=_Cynthion,
        # Windows to 7, ROI 64 and frames to 640 x 512 fit the 12F, the local-contrast stage
        # and the weighted centroid do not (docs/hardware.md); the defaults are measured on this build (docs/eval.md).
        # Without the local contrast the global threshold marks every candidate (its offset
        # on, not the default build's 255).
        build=Build(max_width=640, max_height=512, max_roi=64, max_window=7, contrast=0,
                    weights=0, config=Config(k_g=7, k_r=7, polarity_l=Polarity(0), weighted=0,
                                             c_g=C_G_WITHOUT_CONTRAST)),
        budget={"lut4": 12_000, "ff": 12_000, "ebr": 32, "mult18": 28},
        overrides={
            # LUNA's descriptor ROM (55 words) in block RAM, not logic: one EBR for ~270 LUT4.
            "script_after_read": 'setattr -set ram_style "block" *.get_descriptor/m:rom',
            # Wide multiplexers from LUT4s alone, not LUT4 pairs joined by PFUMX/L6MUX: about
            # 400 LUT4 fewer in all, the record encoder's byte multiplexer most (docs/hardware.md).
            "synth_opts": "-nowidelut",
        },
        usb={}),
    "ecpix5-85f": Target(
        name="ecpix5-85f", board="ECPIX-5 85F", make_platform=_ecpix5_85f, make_design=_Ecpix5,
        # The fast model's default build: `--backend sim` runs what this board runs.
        build=DEFAULT_BUILD,
        # The LFE5UM5G-85F (ECP5 family data sheet: 84K LUTs, 208 sysMEM blocks, 156 18x18
        # multipliers; the exact LUT and FF counts are the die's, as nextpnr reports them).
        budget={"lut4": 83_640, "ff": 83_640, "ebr": 208, "mult18": 156},
        # What arrives at the bulk rate during a frame's ROI work: a full 128 x 128 ROI with up
        # to 6 recall passes (real targets take 2 to 4) before the host is NAKed; one FIFO, as
        # block RAM is plenty on the 85F.
        usb={"rx_depth": 131072, "rx_more": 0},
        # At seed 1 nextpnr's router took an hour on the build with the local contrast's marks
        # alone (3½ minutes at seed 2; docs/hardware.md, "Seeds").
        seed=2),
}


def target(name):
    """The target called ``name``; ``ValueError`` naming the known ones otherwise."""
    try:
        return TARGETS[name]
    except KeyError:
        raise ValueError(f"no board {name!r}; known boards: {', '.join(TARGETS)}") from None
