"""A USB 2.0 high-speed host on a device's UTMI bus, in Amaranth's simulator.

:class:`UtmiHost` stands where a board's ULPI PHY and the host beyond its cable are: it drives
the UTMI side of the PHY (:data:`lanner.rtl.usb.UTMI`) of the gateware's USB device with real
packets (PIDs with their check bits, CRC5 tokens, CRC16 data; built with LUNA's own test helpers,
``luna.gateware.test.contrib.usb_packet``) and reads the device's packets back, checking them the
same way. Layered as a host controller is:

* **PHY**: bytes with ``rx_active``/``rx_valid`` towards the device, ``tx_ready`` with a SYNC
  delay towards the host, random one-cycle gaps on both (bit stuffing, a ULPI PHY's RX CMDs), the
  line state a high-speed PHY reports (squelch when idle, J while a packet is on the wire).
* **Hub port**: :meth:`UtmiHost.bus_reset` resets the port and answers the device's chirp K with
  K-J chirps as a high-speed hub does (USB 2.0 §7.1.7.5); start-of-frame packets every 125 µs
  microframe between transactions, as a host schedules them.
* **Transactions**: SETUP, OUT, PING and IN with the high-speed turnaround timeout (736 bit
  times), each returning what came back, so tests can lose a handshake or corrupt a packet.
* **Transfers**: control transfers (SETUP, data stage, status stage), bulk OUT with the PING
  protocol after a NAK, bulk IN, both in turn as a host with a read always queued schedules
  them (:meth:`UtmiHost.exchange`), three strikes on errors, data toggles tracked per endpoint
  (a packet with the wrong toggle is acknowledged and dropped: a repeat).
* **Enumeration** (:func:`enumerate_device`): what an operating system does with a new device,
  every descriptor reply kept for :func:`check_replies`.

:func:`simulate` runs a scenario against a device, ``usb`` and the core's ``sync`` at 60 MHz as
on the Cynthion, with LUNA's millisecond reset timers shortened (:data:`RESET_SCALE`) so the
default tests stay short.
"""

import random
import struct
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from unittest import mock

from amaranth.hdl import Fragment

from .amaranth_stream import run_simulation, waveform_on_failure

with warnings.catch_warnings():
    # LUNA builds on Amaranth's deprecated Record; that is its business, not the user's.
    warnings.simplefilter("ignore", DeprecationWarning)
    from luna.gateware.test.contrib import usb_packet
    from luna.gateware.usb.usb2 import USBPacketID
    from luna.gateware.usb.usb2.reset import USBResetSequencer

__all__ = ["USBPacketID", "DEVICE", "CONFIGURATION", "STRING", "DEVICE_QUALIFIER", "UsbError",
           "Stall", "DescriptorMismatch", "Reply", "Enumeration", "token", "sof", "data",
           "handshake", "parse", "UtmiHost", "enumerate_device", "check_replies", "RESET_SCALE",
           "simulate"]

CLOCK_HZ = 60_000_000
MICROFRAME = 7_500          # cycles in 125 µs
TURNAROUND = 92             # high-speed bus turnaround timeout, 736 bit times (USB 2.0 §7.1.19.2)
PACKET_GAP = 11             # the high-speed inter-packet delay, 88 bit times (USB 2.0 §7.1.18.2)
SYNC_CYCLES = 4             # the PHY sends 32 bits of SYNC before it takes the first byte
STRIKES = 3                 # a host controller gives up a transaction after three errors

# Line states a PHY reports (UTMI LineState: bit 0 D+, bit 1 D-).
SE0, J, K = 0b00, 0b01, 0b10
# UTMI OpMode and XcvrSelect values LUNA's reset sequencer sets.
_OP_CHIRP = 2
_XCVR_HIGH_SPEED = 0

# USB 2.0 chapter 9.
GET_STATUS, CLEAR_FEATURE, SET_ADDRESS, GET_DESCRIPTOR, SET_CONFIGURATION = 0, 1, 5, 6, 9
DEVICE, CONFIGURATION, STRING, DEVICE_QUALIFIER = 1, 2, 3, 6
DESCRIPTOR_NAMES = {DEVICE: "device", CONFIGURATION: "configuration", STRING: "string",
                    DEVICE_QUALIFIER: "device qualifier"}
ENDPOINT_HALT = 0
HANDSHAKES = (USBPacketID.ACK, USBPacketID.NAK, USBPacketID.STALL, USBPacketID.NYET)

#: LUNA's reset sequencer counts milliseconds at 60 MHz: a 2 ms device chirp, 2.5 ms chirp
#: timeouts, 3 ms of high-speed idle before it looks for a reset, 200 µs of settling. In
#: Amaranth's simulator (about 3000 cycles per second for the device and a small top) those alone
#: would take a minute per reset, so the default tests divide them by this (the microsecond
#: filters stay as they are, as does every other timer); ``scale=1`` runs LUNA's own, and the
#: hub's chirps, at full length.
RESET_SCALE = 16
_RESET_TIMERS = ("_CYCLES_200_MICROSECONDS", "_CYCLES_1_MILLISECONDS", "_CYCLES_2_MILLISECONDS",
                 "_CYCLES_2P5_MILLISECONDS", "_CYCLES_3_MILLISECONDS")


class UsbError(AssertionError):
    """The device broke the protocol, or did not answer; one line naming the transaction."""


class Stall(UsbError):
    """The device stalled a request."""


class DescriptorMismatch(UsbError):
    """A descriptor the device returned differs from the expected one."""


# --- packets ------------------------------------------------------------------------------------

def _octets(bits):
    """Bytes from usb_packet's bit strings (least significant bit first)."""
    return bytes(int(bits[n:n + 8][::-1], 2) for n in range(0, len(bits), 8))


def token(pid, address, endpoint):
    """A token packet: PID, 7-bit address, 4-bit endpoint, CRC5."""
    if pid == USBPacketID.PING:     # a token like OUT (usb_packet builds OUT, IN and SETUP only)
        return bytes([USBPacketID.PING.byte()]) + token(USBPacketID.OUT, address, endpoint)[1:]
    return _octets(usb_packet.token_packet(pid, address, endpoint))


def sof(frame):
    """A start-of-frame packet for the 11-bit ``frame`` number."""
    return _octets(usb_packet.sof_packet(frame))


def data(pid, payload):
    """A data packet: PID, ``payload``, CRC16."""
    return _octets(usb_packet.data_packet(pid, list(payload)))


def handshake(pid):
    """A handshake packet: its PID alone."""
    return bytes([USBPacketID(pid).byte()])


def parse(packet, what):
    """``(pid, payload)`` of a packet from the device; :class:`UsbError` naming ``what`` if it
    is malformed (PID check bits, CRC16, a handshake with a body)."""
    if not packet:
        raise UsbError(f"{what}: the device sent an empty packet")
    if packet[0] >> 4 != (packet[0] & 0xF) ^ 0xF:
        raise UsbError(f"{what}: PID byte 0x{packet[0]:02x} fails its check bits")
    pid = USBPacketID(packet[0] & 0xF)
    if pid in (USBPacketID.DATA0, USBPacketID.DATA1, USBPacketID.DATA2, USBPacketID.MDATA):
        payload = bytes(packet[1:-2])
        if len(packet) < 3 or list(packet[-2:]) != usb_packet.crc16(payload):
            raise UsbError(f"{what}: {pid.name} packet of {len(payload)} bytes fails its CRC16")
        return pid, payload
    if pid not in HANDSHAKES or len(packet) != 1:
        raise UsbError(f"{what}: the device sent a {pid.name} packet of {len(packet)} bytes")
    return pid, b""


def _corrupt(packet):
    """The packet with one bit of its last byte (a CRC's) flipped."""
    return packet[:-1] + bytes([packet[-1] ^ 0x01])


def _request_name(request, value, index, length):
    if request == GET_DESCRIPTOR:
        kind = DESCRIPTOR_NAMES.get(value >> 8, f"type {value >> 8}")
        number = f" {value & 0xFF}" if value & 0xFF or kind == "string" else ""
        return f"GET_DESCRIPTOR({kind}{number}, {length} bytes)"
    names = {GET_STATUS: "GET_STATUS", CLEAR_FEATURE: "CLEAR_FEATURE", SET_ADDRESS: "SET_ADDRESS",
             SET_CONFIGURATION: "SET_CONFIGURATION"}
    return f"{names.get(request, f'request {request}')}({value}, index {index})"


# --- the host ------------------------------------------------------------------------------------

class UtmiHost:
    """A high-speed host and its hub port on a device's UTMI bus.

    Built inside an Amaranth testbench; every method is a coroutine of that testbench.

    Parameters
    ----------
    ctx : amaranth.sim.SimulatorContext
    bus : :data:`lanner.rtl.usb.UTMI` interface
        The device's PHY side.
    seed : int
        Seeds the PHY's gaps.
    gap : float
        Probability of a one-cycle gap before each byte in either direction.
    reset_scale : int
        The divisor of LUNA's reset timers in this simulation (:data:`RESET_SCALE`); the hub's
        own reset timing follows it.
    patience : int
        Cycles a transfer waits through NAKs before it gives up.
    domain : str
        The UTMI clock domain.

    Members
    -------
    address : int
        The device's address (0 until SET_ADDRESS).
    toggles : dict
        The next data toggle (0 or 1) per bulk endpoint address.
    out_naks : int
        NAKs to bulk OUT and PING so far.
    duplicates : int
        Bulk IN packets dropped for their toggle (repeats of a packet whose ACK was lost).
    now : int
        Cycles since the host started.
    attached : bool
        VBUS is on and the device's pull-up was seen (:meth:`attach`).
    """

    def __init__(self, ctx, bus, *, seed=0, gap=0.05, reset_scale=RESET_SCALE, patience=200_000,
                 domain="usb"):
        self.ctx, self.bus, self.domain = ctx, bus, domain
        self.rng = random.Random(seed)
        self.gap = gap
        self.reset_scale = reset_scale
        self.patience = patience
        self.address = 0
        self.max_packet0 = 8            # until the device descriptor says otherwise
        self.toggles = {}
        self.pinging = set()            # OUT endpoints that NAKed: PING before the next OUT
        self.out_naks = 0
        self.duplicates = 0
        self.now = 0
        self.microframe = 0
        self.next_sof = None            # no SOF before the port is enabled
        self.attached = False

    # PHY --------------------------------------------------------------------------------------

    async def idle(self, cycles):
        """Let ``cycles`` pass with the bus idle (start-of-frame packets still go out)."""
        end = self.now + cycles
        while self.now < end:
            if self.next_sof is not None and self.now >= self.next_sof:
                await self._sof()
            else:
                await self._tick()

    async def _tick(self, count=1):
        await self.ctx.tick(self.domain).repeat(count)
        self.now += count

    async def transmit(self, packet):
        """Send ``packet`` (bytes, PID first) to the device, then the inter-packet delay."""
        ctx, bus = self.ctx, self.bus
        ctx.set(bus.line_state, J)
        ctx.set(bus.rx_active, 1)
        await self._tick()                                  # SYNC
        for byte in packet:
            ctx.set(bus.rx_valid, 0)
            while self.rng.random() < self.gap:
                await self._tick()
            ctx.set(bus.rx_data, byte)
            ctx.set(bus.rx_valid, 1)
            await self._tick()
        ctx.set(bus.rx_valid, 0)
        await self._tick()                                  # EOP
        ctx.set(bus.rx_active, 0)
        ctx.set(bus.line_state, SE0)                        # squelch: high-speed idle
        await self._tick(PACKET_GAP)

    async def receive(self, timeout=TURNAROUND):
        """The device's next packet (bytes), or None if it starts none within ``timeout``."""
        ctx, bus = self.ctx, self.bus
        waited = 0
        while not ctx.get(bus.tx_valid):
            if waited >= timeout:
                return None
            await self._tick()
            waited += 1
        ctx.set(bus.line_state, J)
        packet, sync = bytearray(), SYNC_CYCLES
        while True:
            ready = sync <= 0 and self.rng.random() >= self.gap
            sync -= 1
            ctx.set(bus.tx_ready, ready)
            _, _, valid, byte = await ctx.tick(self.domain).sample(bus.tx_valid, bus.tx_data)
            self.now += 1
            if not valid:
                break
            if ready:
                packet.append(byte)
        ctx.set(bus.tx_ready, 0)
        ctx.set(bus.line_state, SE0)
        await self._tick(PACKET_GAP)
        return bytes(packet)

    # Hub port ---------------------------------------------------------------------------------

    def _cycles(self, seconds, minimum=0):
        """Real-time ``seconds`` as cycles, divided like LUNA's reset timers."""
        return max(round(seconds * CLOCK_HZ / self.reset_scale), minimum)

    async def attach(self):
        """VBUS on; wait for the device's pull-up and debounce the connection."""
        ctx, bus = self.ctx, self.bus
        for name, value in (("vbus_valid", 1), ("session_valid", 1), ("session_end", 0)):
            ctx.set(getattr(bus, name), value)
        ctx.set(bus.line_state, SE0)
        waited = 0
        while not ctx.get(bus.term_select):
            await self._tick()
            waited += 1
            if waited > self._cycles(100e-3):
                raise UsbError("the device never connected its pull-up")
        ctx.set(bus.line_state, J)                          # full-speed idle: the pull-up
        await self._tick(self._cycles(100e-6))              # connect debounce
        self.attached = True

    async def bus_reset(self):
        """Reset the port as a high-speed hub does, ending with the device at high speed.

        SE0 until the device chirps K (at once from full speed; from high speed after its 3 ms
        of idle and a look at the bus), K-J chirps back until it has switched to high speed, then
        high-speed idle. The device is back at address 0 with every toggle at DATA0.
        """
        ctx, bus = self.ctx, self.bus
        self.next_sof = None
        ctx.set(bus.line_state, SE0)
        waited, limit = 0, self._cycles(10e-3)              # T_DRST, the reset's length
        while not (ctx.get(bus.tx_valid) and ctx.get(bus.op_mode) == _OP_CHIRP):
            await self._tick()
            waited += 1
            if waited > limit:
                raise UsbError(f"bus reset: no chirp K from the device within {waited} cycles; "
                               "it did not ask for high speed")
        chirp = 0
        ctx.set(bus.tx_ready, 1)
        while ctx.get(bus.tx_valid):
            ctx.set(bus.line_state, K)
            await self._tick()
            chirp += 1
        ctx.set(bus.tx_ready, 0)
        ctx.set(bus.line_state, SE0)
        if chirp < 150:                                     # T_FILT, 2.5 µs
            raise UsbError(f"bus reset: the device's chirp K lasted {chirp} cycles, under 2.5 µs")
        await self._tick(60)                                # within T_WTDCH (100 µs)
        bit = self._cycles(40e-6, minimum=180)              # T_DCHBIT, 40-60 µs (at least 3 µs)
        pairs = 0
        while not (ctx.get(bus.xcvr_select) == _XCVR_HIGH_SPEED and not ctx.get(bus.term_select)
                   and ctx.get(bus.op_mode) != _OP_CHIRP):
            if pairs == 16:
                raise UsbError(f"bus reset: the device did not switch to high speed after "
                               f"{pairs} K-J chirp pairs")
            for state in (K, J):
                ctx.set(bus.line_state, state)
                await self._tick(bit)
            pairs += 1
        ctx.set(bus.line_state, SE0)                        # high-speed idle
        self.address = 0
        self.toggles = {endpoint: 0 for endpoint in self.toggles}
        self.pinging.clear()
        self.next_sof = self.now + MICROFRAME // 8
        await self.idle(MICROFRAME // 4)                    # reset recovery (shortened)

    async def _sof(self):
        self.microframe += 1
        self.next_sof = self.now + MICROFRAME
        await self.transmit(sof((self.microframe >> 3) & 0x7FF))

    async def _schedule(self):
        """Before a transaction: the start-of-frame packet, if one is due."""
        if self.next_sof is not None and self.now >= self.next_sof:
            await self._sof()

    # Transactions -----------------------------------------------------------------------------

    async def _handshake(self, what):
        packet = await self.receive()
        if packet is None:
            return None
        pid, _ = parse(packet, what)
        if pid not in HANDSHAKES:
            raise UsbError(f"{what}: the device answered with {pid.name}, not a handshake")
        return pid

    async def setup(self, request, *, corrupt=None):
        """SETUP and DATA0 with the 8 bytes of ``request``; the handshake or None.

        ``corrupt``: ``"token"`` or ``"data"`` sends that packet with a CRC bit flipped.
        """
        await self._schedule()
        packet = token(USBPacketID.SETUP, self.address, 0)
        await self.transmit(_corrupt(packet) if corrupt == "token" else packet)
        packet = data(USBPacketID.DATA0, request)
        await self.transmit(_corrupt(packet) if corrupt == "data" else packet)
        return await self._handshake("SETUP")

    async def out(self, endpoint, payload, toggle, *, corrupt=None):
        """OUT and DATA0/DATA1 (``toggle``) with ``payload``; the handshake or None."""
        await self._schedule()
        packet = token(USBPacketID.OUT, self.address, endpoint)
        await self.transmit(_corrupt(packet) if corrupt == "token" else packet)
        packet = data(USBPacketID.DATA1 if toggle else USBPacketID.DATA0, payload)
        await self.transmit(_corrupt(packet) if corrupt == "data" else packet)
        return await self._handshake(f"OUT 0x{endpoint:02x}")

    async def ping(self, endpoint):
        """PING: whether the OUT endpoint has room for a packet (ACK) or not (NAK)."""
        await self._schedule()
        await self.transmit(token(USBPacketID.PING, self.address, endpoint))
        return await self._handshake(f"PING 0x{endpoint:02x}")

    async def in_(self, endpoint, *, ack=True, corrupt=None):
        """IN; ``(pid, payload)``: a DATA packet (ACKed unless ``ack`` is false), a handshake
        with an empty payload, or ``(None, b"")`` when nothing came back."""
        await self._schedule()
        packet = token(USBPacketID.IN, self.address, endpoint)
        await self.transmit(_corrupt(packet) if corrupt == "token" else packet)
        reply = await self.receive()
        if reply is None:
            return None, b""
        pid, payload = parse(reply, f"IN 0x{0x80 | endpoint:02x}")
        if pid in (USBPacketID.DATA0, USBPacketID.DATA1) and ack:
            await self.transmit(handshake(USBPacketID.ACK))
        elif pid not in (USBPacketID.DATA0, USBPacketID.DATA1, USBPacketID.NAK, USBPacketID.STALL):
            raise UsbError(f"IN 0x{0x80 | endpoint:02x}: the device answered with {pid.name}")
        return pid, payload

    # Control transfers ------------------------------------------------------------------------

    async def _setup_stage(self, name, request):
        for _ in range(STRIKES):
            pid = await self.setup(request)
            if pid == USBPacketID.ACK:
                return
            if pid is not None:
                raise UsbError(f"{name}: the device answered SETUP with {pid.name}, not ACK")
        raise UsbError(f"{name}: no handshake for SETUP, {STRIKES} times")

    async def _control_packet(self, name, direction, transaction):
        """Repeat ``transaction()`` on endpoint 0 until the device answers it with other than a
        NAK: ``(pid, payload)``. A STALL raises :class:`Stall`; NAKs past the host's patience
        and three transactions without an answer raise :class:`UsbError`."""
        strikes, waited = 0, 0
        while True:
            pid, payload = await transaction()
            if pid == USBPacketID.STALL:
                raise Stall(f"{name}: the device stalled")
            if pid is None:
                strikes += 1
                if strikes == STRIKES:
                    raise UsbError(f"{name}: no answer to {direction} on endpoint 0, "
                                   f"{STRIKES} times")
            elif pid != USBPacketID.NAK:
                return pid, payload
            waited += 1
            if waited > self.patience // 100:
                raise UsbError(f"{name}: endpoint 0 NAKed {direction} {waited} times")

    async def _control_in_packet(self, name, toggle):
        pid, payload = await self._control_packet(name, "IN", lambda: self.in_(0))
        if pid != (USBPacketID.DATA1 if toggle else USBPacketID.DATA0):
            raise UsbError(f"{name}: {pid.name} where DATA{toggle} was due")
        return payload

    async def _control_out_packet(self, name, payload, toggle):
        async def out():
            return await self.out(0, payload, toggle), b""

        pid, _ = await self._control_packet(name, "OUT", out)
        if pid != USBPacketID.ACK:
            raise UsbError(f"{name}: {pid.name} to OUT on endpoint 0")

    async def control_in(self, request_type, request, value, index, length):
        """A control read: SETUP, IN data stage up to ``length`` bytes, OUT status stage."""
        name = _request_name(request, value, index, length)
        await self._setup_stage(name, struct.pack("<BBHHH", request_type, request, value, index,
                                                  length))
        reply, toggle = bytearray(), 1
        while len(reply) < length:
            payload = await self._control_in_packet(name, toggle)
            reply += payload
            toggle ^= 1
            if len(payload) < self.max_packet0:
                break
        if len(reply) > length:
            raise UsbError(f"{name}: the device returned {len(reply)} bytes")
        await self._control_out_packet(name, b"", 1)
        return bytes(reply)

    async def control_out(self, request_type, request, value, index, payload=b""):
        """A control write: SETUP, OUT data stage (if any), IN status stage."""
        name = _request_name(request, value, index, len(payload))
        await self._setup_stage(name, struct.pack("<BBHHH", request_type, request, value, index,
                                                  len(payload)))
        toggle = 1
        for start in range(0, len(payload), self.max_packet0):
            await self._control_out_packet(name, payload[start:start + self.max_packet0], toggle)
            toggle ^= 1
        status = await self._control_in_packet(name, 1)
        if status:
            raise UsbError(f"{name}: the status stage carried {len(status)} bytes")

    async def get_descriptor(self, kind, number, length, language=0):
        return await self.control_in(0x80, GET_DESCRIPTOR, kind << 8 | number, language, length)

    async def set_address(self, address):
        await self.control_out(0x00, SET_ADDRESS, address, 0)
        self.address = address
        await self.idle(MICROFRAME // 4)                    # SET_ADDRESS recovery (shortened)

    async def set_configuration(self, value, endpoints=()):
        """SET_CONFIGURATION; the toggles of ``endpoints`` (addresses) restart at DATA0."""
        await self.control_out(0x00, SET_CONFIGURATION, value, 0)
        self.toggles.update({endpoint: 0 for endpoint in endpoints})

    async def clear_halt(self, endpoint):
        """CLEAR_FEATURE(ENDPOINT_HALT) on ``endpoint`` (its address); its toggle restarts."""
        await self.control_out(0x02, CLEAR_FEATURE, ENDPOINT_HALT, endpoint)
        self.toggles[endpoint] = 0

    # Bulk transfers ---------------------------------------------------------------------------

    async def send_packet(self, endpoint, packet):
        """Offer one bulk OUT packet to ``endpoint`` (its address) with its toggle: True when it
        was taken, False when the endpoint had no room (NAK).

        After a NAK the next offer PINGs first and sends the packet only once the endpoint has
        room (the high-speed PING protocol); errors are retried, three strikes.
        """
        number = endpoint & 0x7F
        if endpoint in self.pinging:
            pid = await self.ping(number)
            if pid == USBPacketID.NAK:
                self.out_naks += 1
                return False
            if pid != USBPacketID.ACK:
                raise UsbError(f"PING 0x{endpoint:02x}: the device answered with "
                               f"{pid.name if pid is not None else 'nothing'}")
            self.pinging.discard(endpoint)
        for _ in range(STRIKES):
            pid = await self.out(number, packet, self.toggles.setdefault(endpoint, 0))
            if pid in (USBPacketID.ACK, USBPacketID.NYET):
                self.toggles[endpoint] ^= 1
                if pid == USBPacketID.NYET:
                    self.pinging.add(endpoint)
                return True
            if pid == USBPacketID.NAK:
                self.out_naks += 1
                self.pinging.add(endpoint)
                return False
            if pid == USBPacketID.STALL:
                raise Stall(f"OUT 0x{endpoint:02x}: the device stalled")
        raise UsbError(f"OUT 0x{endpoint:02x}: no handshake, {STRIKES} times")

    async def receive_packet(self, endpoint):
        """Ask bulk IN ``endpoint`` (its address) for a packet: its payload, or None on a NAK.

        A packet with the wrong toggle repeats one whose ACK the device missed: it is
        acknowledged and dropped, and the endpoint asked again. Errors: three strikes.
        """
        number, strikes = endpoint & 0x7F, 0
        while True:
            pid, payload = await self.in_(number)
            if pid == USBPacketID.NAK:
                return None
            if pid == USBPacketID.STALL:
                raise Stall(f"IN 0x{endpoint:02x}: the device stalled")
            if pid is None:
                strikes += 1
                if strikes == STRIKES:
                    raise UsbError(f"IN 0x{endpoint:02x}: no answer, {STRIKES} times")
                continue
            toggle = self.toggles.setdefault(endpoint, 0)
            if pid == (USBPacketID.DATA1 if toggle else USBPacketID.DATA0):
                self.toggles[endpoint] ^= 1
                return payload
            self.duplicates += 1

    async def exchange(self, out_endpoint, payload, in_endpoint, count, max_packet, *,
                       quiet=20_000):
        """Bytes through a bulk OUT and a bulk IN endpoint at once, as a host with a read always
        queued schedules them: the two endpoints in turn, ``payload`` in packets of
        ``max_packet`` (the last one short), until all is sent and ``count`` bytes have come
        back, or IN stayed quiet for ``quiet`` cycles after the last packet went out.

        Returns the bytes read. :class:`UsbError` if OUT stays NAKed past ``patience``.
        """
        packets = [payload[n:n + max_packet] for n in range(0, len(payload), max_packet)]
        received, heard, nak_since = bytearray(), self.now, None
        while packets or (len(received) < count and self.now - heard < quiet):
            busy = False
            if packets:
                if await self.send_packet(out_endpoint, packets[0]):
                    packets.pop(0)
                    busy, nak_since = True, None
                    heard = self.now
                elif nak_since is None:
                    nak_since = self.now
                elif self.now - nak_since > self.patience:
                    raise UsbError(f"OUT 0x{out_endpoint:02x}: NAKed for {self.now - nak_since} "
                                   "cycles")
            if len(received) < count:
                packet = await self.receive_packet(in_endpoint)
                if packet is not None:
                    received += packet
                    busy, heard = True, self.now
            if not busy:
                await self.idle(64)
        return bytes(received)


# --- enumeration ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Reply:
    """One GET_DESCRIPTOR and what came back.

    Members
    -------
    request : str
        E.g. ``"GET_DESCRIPTOR(device, 8 bytes)"``.
    kind, number, length : int
        Descriptor type, index and the length asked for.
    data : bytes
    """
    request: str
    kind: int
    number: int
    length: int
    data: bytes


@dataclass(frozen=True)
class Enumeration:
    """What the host learnt.

    Members
    -------
    replies : list of Reply
        Every descriptor read, in order.
    configuration : int
        The configuration set.
    endpoints : dict
        ``{address: wMaxPacketSize}`` of the configuration's bulk endpoints.
    """
    replies: list
    configuration: int
    endpoints: dict


async def enumerate_device(host, address=5, expect=None):
    """Enumerate the device as an operating system does (attaching it first if need be).

    Port reset, GET_DESCRIPTOR(device) for 8 bytes (its EP0 packet size) at address 0,
    SET_ADDRESS, the device descriptor in full, the configuration descriptor's 9 bytes and then
    its wTotalLength, string 0 (language IDs) and the strings the device descriptor names (255
    bytes each, as Linux asks), the device qualifier and SET_CONFIGURATION. The requests follow
    what the device returns, as a host's do. With ``expect`` (a descriptor collection) each
    reply is checked as it comes (:func:`check_replies`): the first wrong one stops it.
    """
    replies = []

    async def read(kind, number, length, language=0):
        reply = await host.get_descriptor(kind, number, length, language)
        replies.append(Reply(_request_name(GET_DESCRIPTOR, kind << 8 | number, language, length),
                             kind, number, length, reply))
        if expect is not None:
            check_replies(replies[-1:], expect)
        return reply

    if not host.attached:
        await host.attach()
    await host.bus_reset()
    head = await read(DEVICE, 0, 8)
    if len(head) < 8:
        raise UsbError(f"GET_DESCRIPTOR(device, 8 bytes): {len(head)} bytes came back")
    host.max_packet0 = head[7]
    await host.set_address(address)
    device = await read(DEVICE, 0, 18)
    configuration = await read(CONFIGURATION, 0, 9)
    total = struct.unpack_from("<H", configuration, 2)[0]
    configuration = await read(CONFIGURATION, 0, total)
    languages = await read(STRING, 0, 255)
    language = struct.unpack_from("<H", languages, 2)[0] if len(languages) >= 4 else 0
    for number in device[14:17]:            # iManufacturer, iProduct, iSerialNumber
        if number:
            await read(STRING, number, 255, language)
    await read(DEVICE_QUALIFIER, 0, 10)
    endpoints, offset = {}, 0
    while offset + 2 <= len(configuration) and configuration[offset]:
        if configuration[offset + 1] == 5 and configuration[offset + 3] & 3 == 2:   # bulk
            endpoints[configuration[offset + 2]] = struct.unpack_from("<H", configuration,
                                                                       offset + 4)[0]
        offset += configuration[offset]
    value = configuration[5]
    await host.set_configuration(value, endpoints)
    return Enumeration(replies, value, endpoints)


def check_replies(replies, collection):
    """Compare every reply with the descriptors of ``collection`` (a
    ``DeviceDescriptorCollection``), byte for byte; :class:`DescriptorMismatch` names the first
    request and byte that differ."""
    expected = {(int(kind), number): bytes(blob) for kind, number, blob in collection}
    for reply in replies:
        want = expected.get((reply.kind, reply.number))
        if want is None:
            raise DescriptorMismatch(f"{reply.request}: the device answered a descriptor that "
                                     "is not in the collection")
        want = want[:reply.length]
        for offset, (expect, got) in enumerate(zip(want, reply.data)):
            if expect != got:
                raise DescriptorMismatch(f"{reply.request}: byte {offset}: expected "
                                         f"0x{expect:02x}, got 0x{got:02x}")
        if len(reply.data) != len(want):
            raise DescriptorMismatch(f"{reply.request}: {len(reply.data)} bytes, expected "
                                     f"{len(want)}")


# --- running it ----------------------------------------------------------------------------------

@contextmanager
def _reset_timers(scale):
    """LUNA's reset sequencer with its millisecond timers divided by ``scale``, while a design
    is elaborated."""
    if not isinstance(scale, int) or scale < 1:
        raise ValueError(f"reset_scale must be a positive integer, not {scale!r}")
    with mock.patch.multiple(USBResetSequencer, **{
            name: getattr(USBResetSequencer, name) // scale for name in _RESET_TIMERS}):
        yield


def simulate(design, bus, scenario, *, reset_scale=RESET_SCALE, seed=0, gap=0.05, waveform=None,
             check=None):
    """Run ``scenario(host)`` (a coroutine function taking a :class:`UtmiHost`) against
    ``design``, whose USB device is on ``bus``; return what it returns, or what
    ``check(returned)`` (optional, raising an :class:`AssertionError` on a mismatch) returns.

    ``usb`` and the core's ``sync`` both run at 60 MHz, as on the Cynthion. With ``waveform`` (a
    path), a failure (:class:`AssertionError`, which :class:`UsbError` is) of the scenario or
    of ``check`` runs the scenario again recording a waveform there, and the error names it.
    """
    def run(vcd):
        with warnings.catch_warnings(), _reset_timers(reset_scale):
            warnings.simplefilter("ignore", DeprecationWarning)     # LUNA's Record
            elaborated = Fragment.get(design, None)
        outcome = []

        async def testbench(ctx):
            host = UtmiHost(ctx, bus, seed=seed, gap=gap, reset_scale=reset_scale)
            outcome.append(await scenario(host))

        run_simulation(elaborated, testbench, clocks={"usb": 1 / CLOCK_HZ, "sync": 1 / CLOCK_HZ},
                       vcd=vcd)
        return outcome[0]

    return waveform_on_failure(run, waveform, check)
