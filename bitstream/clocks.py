"""A board's pipeline clock from its oscillator through an ECP5 PLL (``EHXPLLL``).

The ECPIX-5's oscillator is 100 MHz and its USB PHY brings its own 60 MHz, so unlike the
Cynthion (LUNA's domain generator, which assumes a 60 MHz input) the pipeline's ``sync``
domain gets a PLL of its own (docs/hardware.md, "Clocks").
"""

from dataclasses import dataclass
from fractions import Fraction

from amaranth.hdl import *
from amaranth.lib.cdc import ResetSynchronizer

__all__ = ["PllDividers", "pll_dividers", "Ecp5Pll"]

# The ECP5 family data sheet's sysCLOCK PLL timing (FPGA-DS-02012): input 8-400 MHz, phase
# detector 3.125-400 MHz, VCO 400-800 MHz, outputs 3.125-400 MHz; every divider 1-128.
INPUT_MHZ = (8, 400)
PFD_MHZ = (Fraction(3125, 1000), 400)
VCO_MHZ = (400, 800)
OUTPUT_MHZ = (Fraction(3125, 1000), 400)
DIVIDERS = range(1, 129)


@dataclass(frozen=True)
class PllDividers:
    """An ``EHXPLLL``'s dividers, with CLKOP fed back: ``out = in · clkfb_div / clki_div``,
    the VCO at ``out · clkop_div``.

    Members
    -------
    clki_div, clkfb_div, clkop_div : int
    input_mhz, output_mhz, pfd_mhz, vco_mhz : Fraction
    """
    clki_div: int
    clkfb_div: int
    clkop_div: int
    input_mhz: Fraction

    @property
    def pfd_mhz(self):
        return self.input_mhz / self.clki_div

    @property
    def output_mhz(self):
        return self.pfd_mhz * self.clkfb_div

    @property
    def vco_mhz(self):
        return self.output_mhz * self.clkop_div


def _within(value, bounds):
    return bounds[0] <= value <= bounds[1]


def pll_dividers(input_mhz, output_mhz):
    """The dividers that make exactly ``output_mhz`` from ``input_mhz``: the smallest input
    divider (the highest phase-detector frequency, the least jitter), then the highest VCO.

    Parameters
    ----------
    input_mhz, output_mhz : int, float or Fraction
        MHz; a float is taken at its decimal value (``62.5``).

    Raises
    ------
    ValueError
        A frequency outside the data sheet's range, or no exact divider.
    """
    f_in, f_out = (Fraction(str(value)) if isinstance(value, float) else Fraction(value)
                   for value in (input_mhz, output_mhz))
    if not _within(f_in, INPUT_MHZ):
        raise ValueError(f"PLL input must be within {INPUT_MHZ[0]}-{INPUT_MHZ[1]} MHz, "
                         f"not {float(f_in)} MHz")
    if not _within(f_out, OUTPUT_MHZ):
        raise ValueError(f"PLL output must be within {float(OUTPUT_MHZ[0])}-{OUTPUT_MHZ[1]} MHz, "
                         f"not {float(f_out)} MHz")
    for clki_div in DIVIDERS:
        clkfb_div = f_out * clki_div / f_in
        if clkfb_div.denominator != 1 or clkfb_div not in DIVIDERS:
            continue
        dividers = [PllDividers(clki_div, int(clkfb_div), clkop_div, f_in)
                    for clkop_div in reversed(DIVIDERS)]
        for candidate in dividers:
            if _within(candidate.pfd_mhz, PFD_MHZ) and _within(candidate.vco_mhz, VCO_MHZ):
                return candidate
    raise ValueError(f"no ECP5 PLL dividers make exactly {float(f_out)} MHz "
                     f"from {float(f_in)} MHz")


def _mhz(value):
    return f"{float(value):g}"


class Ecp5Pll(Elaboratable):
    """A clock domain driven by one ``EHXPLLL`` output, held in reset until the PLL locks.

    nextpnr derives the output's frequency constraint from the input's and the dividers.

    Parameters
    ----------
    clock : Signal
        The PLL's input, ``input_mhz``.
    input_mhz, output_mhz : int, float or Fraction
        See :func:`pll_dividers`.
    domain : str
        The domain it creates and clocks.

    Members
    -------
    dividers : PllDividers
    """

    def __init__(self, clock, input_mhz, output_mhz, *, domain="sync"):
        self.dividers = pll_dividers(input_mhz, output_mhz)
        self._clock = clock
        self._domain = domain

    def elaborate(self, platform):
        m = Module()
        dividers = self.dividers
        locked = Signal()
        m.domains += ClockDomain(self._domain)
        m.submodules.pll = Instance(
            "EHXPLLL",
            p_FEEDBK_PATH="CLKOP",
            p_CLKI_DIV=dividers.clki_div,
            p_CLKFB_DIV=dividers.clkfb_div,
            p_CLKOP_ENABLE="ENABLED",
            p_CLKOP_DIV=dividers.clkop_div,
            p_CLKOP_CPHASE=dividers.clkop_div - 1,      # no phase shift
            p_CLKOP_FPHASE=0,
            p_OUTDIVIDER_MUXA="DIVA",
            p_PLLRST_ENA="DISABLED",
            p_INTFB_WAKE="DISABLED",
            p_STDBY_ENABLE="DISABLED",
            p_DPHASE_SOURCE="DISABLED",
            # Loop filter settings as Lattice's and Project Trellis' PLL tools write them.
            a_FREQUENCY_PIN_CLKI=_mhz(dividers.input_mhz),
            a_FREQUENCY_PIN_CLKOP=_mhz(dividers.output_mhz),
            a_ICP_CURRENT="12",
            a_LPF_RESISTOR="8",
            a_MFG_ENABLE_FILTEROPAMP="1",
            a_MFG_GMCREF_SEL="2",
            i_CLKI=self._clock,
            i_CLKFB=ClockSignal(self._domain),
            i_RST=0, i_STDBY=0, i_PLLWAKESYNC=0, i_ENCLKOP=0,
            i_PHASESEL0=0, i_PHASESEL1=0, i_PHASEDIR=0, i_PHASESTEP=0, i_PHASELOADREG=0,
            o_CLKOP=ClockSignal(self._domain),
            o_LOCK=locked,
        )
        # Asserted at once, released on the domain's own clock: every register leaves reset
        # on the same edge, once the clock is stable.
        m.submodules.reset = ResetSynchronizer(~locked, domain=self._domain)
        return m
