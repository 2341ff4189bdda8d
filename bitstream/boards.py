"""Board targets: which platform, which gateware on it, at which build, within which budget.

``cynthion`` is the product (``docs/hardware.md``): Cynthion r1.4's LFE5U-12F, the top behind
LUNA's high-speed device on the AUX port's ULPI PHY, its build cut to fit the 12F's data sheet
although nextpnr models it on a 25F die. ``ulx3s-85f`` is for comparison: the pipeline at full
width (frames 2304 wide, windows to 15, ROI 128) on ULX3S's LFE5U-85F, which has no high-speed
PHY; its byte streams go over the board's FTDI serial port at 1 Mbaud. It runs the default build
(:data:`~lanner.golden.build.DEFAULT_BUILD`), as the golden and sim backends do when no board is
named.

A board is one :class:`Target` with one :class:`~lanner.golden.build.Build`: the host runs that
build in the golden model and the fast model (``lanner run --board``), and the device reports it
(INFO).
"""

from collections.abc import Callable
from dataclasses import dataclass, field

from amaranth.hdl import *

from ..golden.build import DEFAULT_BUILD, Build
from ..golden.system import Config

__all__ = ["Target", "TARGETS", "target"]


def _cynthion():
    from cynthion.gateware.platform import CynthionPlatformRev1D4
    return CynthionPlatformRev1D4()


def _ulx3s_85f():
    from amaranth_boards.ulx3s import ULX3S_85F_Platform
    return ULX3S_85F_Platform()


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
        Returns the board's top-level elaboratable for the top's build parameters.
    overrides : dict
        Amaranth build overrides of the board's toolchain (``synth_opts``,
        ``script_after_read``, ...), on top of those the flow sets itself.
    """
    name: str
    board: str
    build: Build
    budget: dict | None
    make_platform: Callable = field(repr=False)
    make_design: Callable = field(repr=False)
    overrides: dict = field(default_factory=dict)

    def platform(self):
        """A fresh instance of the board's Amaranth platform."""
        return self.make_platform()

    def design(self):
        """The board's top-level elaboratable, of its build."""
        return self.make_design(self.build)

    @property
    def device(self):
        platform = self.platform()
        return f"{platform.device}-{platform.speed}{platform.package}"


class _UsbBoard(Elaboratable):
    """Clocks, the USB device and the top, on a LUNA platform."""

    def __init__(self, build):
        self._build = build

    def elaborate(self, platform):
        from ..rtl.top import Top
        from ..rtl.usb import UsbDevice

        m = Module()
        # LUNA's PLL: usb and sync at 60 MHz from the board's oscillator (docs/hardware.md).
        m.submodules.clocks = platform.clock_domain_generator(
            clock_frequencies={"fast": 240, "sync": 60, "usb": 60})
        bus = platform.request(platform.default_usb_connection)
        m.submodules.device = UsbDevice(bus, Top(self._build))
        return m


class _SerialBoard(Elaboratable):
    """The top behind the board's serial port, clocked by the board's oscillator."""

    BAUD = 1_000_000
    # The line has no flow control: a full queue would drop bytes. It fills only while the top
    # does a frame's ROI work, at most ~4.2 M clocks at the 85F's sizes (a 128 x 128 ROI, 255
    # recall passes, the configuration's cap), when 17 kB arrive at 100 kB/s.
    RX_DEPTH = 32768

    def __init__(self, build):
        self._build = build

    def elaborate(self, platform):
        from amaranth.lib import fifo, io, wiring

        from ..rtl.top import Top
        from ..rtl.uart import UartRx, UartTx

        m = Module()
        divisor = round(platform.default_clk_frequency / self.BAUD)
        uart = platform.request("uart", 0, dir="-")
        m.submodules.rx_pin = rx_pin = io.Buffer("i", uart.rx)
        m.submodules.tx_pin = tx_pin = io.Buffer("o", uart.tx)
        m.submodules.rx = rx = UartRx(divisor)
        m.submodules.tx = tx = UartTx(divisor)
        m.submodules.queue = queue = fifo.SyncFIFOBuffered(width=8, depth=self.RX_DEPTH)
        m.submodules.top = top = Top(self._build)
        m.d.comb += [rx.rx.eq(rx_pin.i), tx_pin.o.eq(tx.tx)]
        wiring.connect(m, rx.o, queue.w_stream)
        wiring.connect(m, queue.r_stream, top.i)
        wiring.connect(m, top.o, tx.i)
        return m


TARGETS = {
    "cynthion": Target(
        name="cynthion", board="Cynthion r1.4", make_platform=_cynthion, make_design=_UsbBoard,
        # Windows to 7, ROI 64 and frames to 640 x 512 fit the 12F (docs/hardware.md); the
        # defaults are measured on this build (docs/eval.md).
        build=Build(max_width=640, max_height=512, max_roi=64, max_window=7,
                    config=Config(k_g=7, k_r=7)),
        budget={"lut4": 12_000, "ff": 12_000, "ebr": 32, "mult18": 28},
        overrides={
            # LUNA's descriptor ROM (55 words) in block RAM, not logic: one EBR for ~270 LUT4.
            "script_after_read": 'setattr -set ram_style "block" *.get_descriptor/m:rom',
            # Wide multiplexers from LUT4s alone, not LUT4 pairs joined by PFUMX/L6MUX: about
            # 400 LUT4 fewer in all, the record encoder's byte multiplexer most (docs/hardware.md).
            "synth_opts": "-nowidelut",
        }),
    "ulx3s-85f": Target(
        name="ulx3s-85f", board="ULX3S (LFE5U-85F)", make_platform=_ulx3s_85f,
        make_design=_SerialBoard,
        build=DEFAULT_BUILD, budget=None),
}


def target(name):
    """The target called ``name``; ``ValueError`` naming the known ones otherwise."""
    try:
        return TARGETS[name]
    except KeyError:
        raise ValueError(f"no board {name!r}; known boards: {', '.join(TARGETS)}") from None
