"""The device on USB: its identity (one function builds its descriptors) and the LUNA device
that carries the byte streams of the top (``docs/hardware.md``).

The gateware's control endpoint serves :func:`descriptors` (LUNA's
``USBDevice.add_standard_control_endpoint``), and the pyusb simulation backend
(:mod:`lanner.sim.usb_backend`) answers the host with the very same bytes, so what the host
enumerates in tests is what the board enumerates.

One vendor-specific interface with two bulk endpoints of :data:`MAX_PACKET` bytes (USB 2.0 high
speed): :data:`EP_OUT` takes host packets, :data:`EP_IN` sends records
(``docs/protocol.md``). The IDs are pid.codes' test VID and PID until a PID is allocated.

:class:`UsbDevice` is LUNA's ``USBDevice`` with those endpoints, on a board's ULPI PHY or, in
simulation, on the :data:`UTMI` bus such a PHY presents (what :mod:`lanner.sim.usb_host`'s host
model drives): one device definition, only the PHY differs. LUNA's stream records stay in this
file: :func:`from_luna` and :func:`to_luna` turn them into ``amaranth.lib.stream`` at the edge,
and two ``AsyncFIFO`` cross between LUNA's ``usb`` domain and the core's own clock.
"""

from importlib.metadata import version

from amaranth.hdl import *
from amaranth.lib import fifo, stream, wiring
from amaranth.lib.cdc import FFSynchronizer, ResetSynchronizer
from amaranth.lib.wiring import In, Out
from usb_protocol.emitters import DeviceDescriptorCollection
from usb_protocol.types import USBTransferType

from .stream import Register

__all__ = ["VID", "PID", "EP_OUT", "EP_IN", "INTERFACE", "MAX_PACKET", "MANUFACTURER", "PRODUCT",
           "RX_DEPTH", "RX_MORE", "TX_DEPTH", "UTMI", "descriptors", "from_luna", "to_luna",
           "UsbBridge", "UsbDevice"]

VID = 0x1209            # pid.codes
PID = 0x0001            # pid.codes test PID
INTERFACE = 0
EP_OUT = 0x01
EP_IN = 0x81
MAX_PACKET = 512        # bulk, high speed
MANUFACTURER = "lanner"
PRODUCT = "lanner sense-and-avoid front end"
# Bytes buffered between the endpoints and the core. RX covers what arrives at the full bulk
# rate while the pipeline finishes a frame (its ROI work, its record) before it takes the next
# one's bytes: 10.7 KB waited with frames back to back in the slow test (docs/hardware.md), so
# 8 KB across the clocks and 4 KB more behind them (12 KB in six block RAMs; a single FIFO's
# depth is a power of 2, and 16 KB took eight). TX only crosses clocks: LUNA's IN endpoint
# buffers two packets behind it, and 16 bytes fit LUT RAM where 256 took a block RAM.
RX_DEPTH = 8192
RX_MORE = 4096
TX_DEPTH = 16

#: The device's side of a UTMI+ level 0 bus (8 bits at 60 MHz), as LUNA's ``UTMITranslator``
#: makes it of a ULPI PHY: what a PHY model (the simulated host) drives and watches.
UTMI = wiring.Signature({
    "rx_data": In(8), "rx_active": In(1), "rx_valid": In(1), "rx_error": In(1),
    "tx_data": Out(8), "tx_valid": Out(1), "tx_ready": In(1),
    "line_state": In(2), "vbus_valid": In(1), "session_valid": In(1), "session_end": In(1),
    "host_disconnect": In(1), "id_digital": In(1),
    "xcvr_select": Out(2), "term_select": Out(1), "op_mode": Out(2), "suspend": Out(1),
    "id_pullup": Out(1), "dm_pulldown": Out(1), "dp_pulldown": Out(1), "chrg_vbus": Out(1),
    "dischrg_vbus": Out(1), "use_external_vbus_indicator": Out(1),
})


def descriptors(serial=None):
    """The device's descriptor collection.

    Parameters
    ----------
    serial : str, optional
        Serial number string; the package version by default.

    Returns
    -------
    usb_protocol.emitters.DeviceDescriptorCollection
    """
    if serial is None:
        serial = version("lanner")
    if not isinstance(serial, str) or not serial:
        raise ValueError(f"serial must be a non-empty string, not {serial!r}")
    collection = DeviceDescriptorCollection()
    with collection.DeviceDescriptor() as device:
        device.idVendor = VID
        device.idProduct = PID
        device.bcdDevice = 1.0            # BCD 01.00
        device.iManufacturer = MANUFACTURER
        device.iProduct = PRODUCT
        device.iSerialNumber = serial
        device.bNumConfigurations = 1
    # A high-speed device describes its full-speed self too (USB 2.0 §9.6.2): bLength 10,
    # DEVICE_QUALIFIER, bcdUSB 2.00, no class, 64-byte EP0, one configuration. Raw bytes:
    # usb_protocol's format says bLength 9. LUNA's control endpoint serves the whole collection.
    collection.add_descriptor(bytes([10, 6, 0x00, 0x02, 0, 0, 0, 64, 1, 0]))
    with collection.ConfigurationDescriptor() as configuration:
        configuration.bConfigurationValue = 1
        with configuration.InterfaceDescriptor() as interface:
            interface.bInterfaceNumber = INTERFACE
            interface.bInterfaceClass = 0xFF            # vendor specific
            for address in (EP_OUT, EP_IN):
                with interface.EndpointDescriptor() as endpoint:
                    endpoint.bEndpointAddress = address
                    endpoint.bmAttributes = USBTransferType.BULK
                    endpoint.wMaxPacketSize = MAX_PACKET
    return collection


def from_luna(source, sink):
    """Statements that carry a LUNA stream ``source`` into an ``amaranth.lib.stream`` ``sink``.

    LUNA's ``first``/``last`` mark USB packets, which mean nothing to the frame protocol (a
    host packet may span many USB packets); they are dropped.
    """
    return [sink.payload.eq(source.payload), sink.valid.eq(source.valid),
            source.ready.eq(sink.ready)]


def to_luna(source, sink):
    """Statements that carry an ``amaranth.lib.stream`` ``source`` into a LUNA stream ``sink``.

    ``last`` stays low: the IN endpoint then sends full packets, and the device's ``flush``
    sends a short one when nothing more is waiting (:class:`UsbDevice`).
    """
    return [sink.payload.eq(source.payload), sink.valid.eq(source.valid),
            sink.first.eq(0), sink.last.eq(0), source.ready.eq(sink.ready)]


class UsbBridge(wiring.Component):
    """A core in its own clock domain behind two ``AsyncFIFO``, its byte streams in ``usb``.

    Parameters
    ----------
    core : wiring.Component
        With ``i: In(stream.Signature(8))`` and ``o: Out(stream.Signature(8))`` (the top).
    rx_depth : int
        Bytes buffered towards the core across the clocks (a power of 2).
    rx_more : int
        Bytes buffered after them, in the core's domain (0: none). With ``rx_depth``, what
        covers the core's longest pause at the USB rate (``docs/hardware.md``).
    tx_depth : int
        Bytes buffered from the core (a power of 2).
    domain : str
        The core's clock domain. The bridge drives its reset (``usb``'s reset, and a restart):
        a domain of the core's own, clocked as the core's clock.

    Members
    -------
    rx : ``In(stream.Signature(8))``
        Bytes for the core, in the ``usb`` domain.
    tx : ``Out(stream.Signature(8))``
        The core's bytes, in the ``usb`` domain.
    idle : ``Out(1)``
        Nothing is waiting in ``tx`` (``usb`` domain).
    restart : ``In(1)``
        A strobe, from a register in ``usb``: every byte in flight is dropped and the core starts
        over as from power-on. Until that is done (a handshake across the clocks, a few cycles
        and the time to drain what ``rx`` held) ``rx`` takes nothing.
    """

    def __init__(self, core, *, rx_depth=RX_DEPTH, rx_more=RX_MORE, tx_depth=TX_DEPTH,
                 domain="sync"):
        for name, depth in (("rx_depth", rx_depth), ("tx_depth", tx_depth)):
            if not isinstance(depth, int) or depth < 2 or depth & (depth - 1):
                raise ValueError(f"{name} must be a power of 2 of at least 2, not {depth!r}")
        if not isinstance(rx_more, int) or isinstance(rx_more, bool) or rx_more < 0:
            raise ValueError(f"rx_more must be a non-negative integer, not {rx_more!r}")
        self._core = core
        self._rx_depth = rx_depth
        self._rx_more = rx_more
        self._tx_depth = tx_depth
        self._domain = domain
        super().__init__({"rx": In(stream.Signature(8)), "tx": Out(stream.Signature(8)),
                          "idle": Out(1), "restart": In(1)})

    def elaborate(self, platform):
        m = Module()
        core_domain = self._domain
        m.submodules.rx_fifo = rx = fifo.AsyncFIFO(width=8, depth=self._rx_depth,
                                                   w_domain="usb", r_domain=core_domain)
        m.submodules.tx_fifo = tx = fifo.AsyncFIFO(width=8, depth=self._tx_depth,
                                                   w_domain=core_domain, r_domain="usb")

        # The core's domain is reset with usb's and by a restart (asserted at once, released on
        # its own clock): tx, whose write domain it is, empties with it, and rx, whose write
        # domain is usb's, drains into the register held in reset. A restart also stops usb
        # writing rx and asks the core's side (through two more stages than the FIFO's pointers
        # take, so the last write's pointer is there first) whether rx is empty; once it says
        # so, and usb has withdrawn the request and seen the answer go, bytes flow again.
        restarting = Signal()           # usb: the core is held in reset, rx drained
        core_restart = Signal()
        dropped = Signal(reset_less=True)       # core, through its reset: rx is empty
        usb_dropped = Signal()
        m.submodules.core_reset = ResetSynchronizer(restarting | ResetSignal("usb"),
                                                    domain=core_domain)
        m.submodules.restart_cdc = FFSynchronizer(restarting, core_restart, o_domain=core_domain,
                                                  stages=4)
        m.submodules.dropped_cdc = FFSynchronizer(dropped, usb_dropped, o_domain="usb")
        with m.If(self.restart):
            m.d.usb += restarting.eq(1)
        with m.Elif(usb_dropped):
            m.d.usb += restarting.eq(0)
        flowing = Signal()
        m.d.comb += flowing.eq(~restarting & ~usb_dropped)
        m.d[core_domain] += dropped.eq(core_restart & ~rx.r_rdy)

        # Block RAM outputs are slow: a register between the FIFO and the core (timing).
        m.submodules.rx_reg = rx_reg = DomainRenamer(core_domain)(Register(8))
        m.submodules.core = core = DomainRenamer(core_domain)(self._core)
        m.d.comb += [
            rx.w_data.eq(self.rx.payload),
            rx.w_en.eq(self.rx.valid & flowing),
            self.rx.ready.eq(rx.w_rdy & flowing),
            self.idle.eq(~tx.r_rdy),
        ]
        if self._rx_more:
            # In the core's domain: held in reset with the core, it drains as the register does.
            m.submodules.rx_more = more = DomainRenamer(core_domain)(
                fifo.SyncFIFOBuffered(width=8, depth=self._rx_more))
            wiring.connect(m, rx.r_stream, more.w_stream)
            wiring.connect(m, more.r_stream, rx_reg.i)
        else:
            wiring.connect(m, rx.r_stream, rx_reg.i)
        wiring.connect(m, rx_reg.o, core.i)
        wiring.connect(m, core.o, tx.w_stream)
        wiring.connect(m, tx.r_stream, wiring.flipped(self.tx))
        return m


def _request_handler(collection):
    """LUNA's standard request handler serving ``collection``, starting over at each SETUP.

    A SETUP ends the control transfer under way (USB 2.0 §8.5.3). LUNA's control endpoint goes
    back to its SETUP stage, but its standard request handler stayed in the old request's state:
    a GET_DESCRIPTOR after one cut short in its data stage went out from the old one's position
    with its data toggle. This one is reset by every SETUP token, before the SETUP's data.
    """
    from luna.gateware.usb.request.standard import StandardRequestHandler as Luna

    class StandardRequestHandler(Luna):
        def elaborate(self, platform):
            tokenizer = self.interface.tokenizer
            return ResetInserter({"usb": tokenizer.new_token & tokenizer.is_setup})(
                super().elaborate(platform))

    return StandardRequestHandler(collection)


class UsbDevice(Elaboratable):
    """LUNA's high-speed device carrying a core's byte streams.

    Bulk OUT :data:`EP_OUT` → :class:`UsbBridge` → bulk IN :data:`EP_IN`. The control endpoint
    serves :func:`descriptors`. The IN endpoint flushes a short packet whenever nothing more is
    waiting, so a record reaches the host without waiting for 512 bytes.

    Parameters
    ----------
    bus : ULPI resource or :data:`UTMI` interface
        The PHY: a board's ULPI PHY as ``platform.request`` returns it, or (simulation) the UTMI
        side of one, ``UTMI.create()``, clocked by the ``usb`` domain at 60 MHz.
    core, rx_depth, rx_more, tx_depth, domain
        As for :class:`UsbBridge`.
    collection : usb_protocol.emitters.DeviceDescriptorCollection, optional
        What the control endpoint serves; :func:`descriptors` by default.
    """

    def __init__(self, bus, core, *, collection=None, **bridge):
        self.bus = bus
        self.collection = collection if collection is not None else descriptors()
        self.bridge = UsbBridge(core, **bridge)

    def elaborate(self, platform):
        # LUNA still builds on Amaranth's deprecated Record: import it only for a real device.
        from luna.usb2 import USBDevice, USBStreamInEndpoint, USBStreamOutEndpoint

        m = Module()
        m.submodules.usb = usb = USBDevice(bus=self.bus)
        if isinstance(self.bus, wiring.PureInterface) and self.bus.signature == UTMI:
            # LUNA takes a bare UTMI bus for its full-speed gateware PHY's (12 MHz); this one
            # is a ULPI PHY's at 60 MHz, as UTMITranslator presents it: high speed, as on a board.
            usb.always_fs = False
            usb.data_clock = 60e6
        control_ep = usb.add_control_endpoint()
        control_ep.add_request_handler(_request_handler(self.collection))
        # A bus reset or SET_CONFIGURATION (which libusb sends whenever a program opens the
        # device) sets the bulk endpoints' toggles back to DATA0 (USB 2.0 §9.1.1.5), which
        # LUNA's stream endpoints do not do themselves, and starts the data path over: the
        # host left whatever was in flight (a frame cut short, records unread) behind.
        # The OUT endpoint is reset; the IN endpoint discards what it holds, and a cycle later
        # (not while it discards: LUNA's own order) has its halt cleared, which is cheaper.
        restart, restarted = Signal(), Signal()
        m.d.usb += [restart.eq(usb.reset_detected | control_ep.interface.config_changed),
                    restarted.eq(restart)]
        out_ep = USBStreamOutEndpoint(endpoint_number=EP_OUT & 0x7F, max_packet_size=MAX_PACKET)
        in_ep = USBStreamInEndpoint(endpoint_number=EP_IN & 0x7F, max_packet_size=MAX_PACKET)
        usb.add_endpoint(ResetInserter({"usb": restart})(out_ep))
        usb.add_endpoint(in_ep)
        usb.add_endpoint(_HaltClearing(EP_IN, restarted))
        m.submodules.bridge = bridge = self.bridge
        m.d.comb += from_luna(out_ep.stream, bridge.rx)
        m.d.comb += to_luna(bridge.tx, in_ep.stream)
        m.d.comb += [
            bridge.restart.eq(restart),
            in_ep.discard.eq(restart),
            in_ep.flush.eq(bridge.idle),
            usb.connect.eq(1),
        ]
        return m


class _HaltClearing(Elaboratable):
    """An endpoint of LUNA's device that does one thing: clear the halt of ``address`` while
    ``strobe`` is high, as CLEAR_FEATURE(ENDPOINT_HALT) does, which puts its toggle back to
    DATA0. LUNA's endpoint multiplexer joins every endpoint's halt clearing by OR."""

    def __init__(self, address, strobe):
        from luna.usb2 import EndpointInterface

        self.interface = EndpointInterface()
        self._address, self._strobe = address, strobe

    def elaborate(self, platform):
        m = Module()
        halt = self.interface.clear_endpoint_halt_out
        m.d.comb += [halt.enable.eq(self._strobe),
                     halt.direction.eq(self._strobe & (self._address >> 7)),
                     halt.number.eq(Mux(self._strobe, self._address & 0x7F, 0))]
        return m
