"""The ``usb`` transport: a board over pyusb (``docs/hardware.md``).

:class:`UsbTransport` finds the device by VID/PID (:mod:`lanner.rtl.usb`), claims its interface,
writes host packets to the bulk OUT endpoint and keeps a reader thread on the bulk IN endpoint
with large reads, so that the device's records never wait for the host. Without hardware, tests
hand it :class:`lanner.sim.usb_backend.SimulatedBackend`; pyusb's code path is the same.

Every failure is a :class:`~lanner.host.transport.TransportError` with one line to show: no
libusb, no device, no permission, a device that vanished, a device that stopped taking data.
"""

import errno
import queue
import threading

import usb.core
import usb.util

from ..rtl.usb import EP_IN, EP_OUT, INTERFACE, PID, VID
from .transport import Transport, TransportError

__all__ = ["UsbTransport", "default_backend"]

READ_SIZE = 1 << 16         # bytes per bulk read: many 512-byte packets per transfer
POLL_MS = 100               # how often the reader looks at its stop flag


def default_backend():
    """libusb 1.0 through pyusb, from the ``libusb-package`` wheel when the system has none."""
    import libusb_package
    return libusb_package.get_libusb1_backend()


def _explain(error):
    """One line for a pyusb error."""
    if getattr(error, "errno", None) == errno.ENODEV:
        return "the USB device disconnected"
    if getattr(error, "errno", None) == errno.EACCES:
        return (f"no permission to use the USB device {VID:04x}:{PID:04x} "
                "(see docs/hardware.md for a udev rule)")
    return f"USB error: {error.strerror or error}"


class UsbTransport(Transport):
    """The device over USB.

    Parameters
    ----------
    backend : usb.backend.IBackend, optional
        pyusb backend; :func:`default_backend` when omitted.
    write_timeout : float
        Seconds a bulk OUT transfer may take before the device counts as stuck.
    """

    def __init__(self, backend=None, write_timeout=5.0):
        self.write_timeout_ms = round(write_timeout * 1000)
        self.records = queue.Queue()
        self.stop = threading.Event()
        self.device = None
        try:
            backend = backend if backend is not None else default_backend()
            if backend is None:
                raise TransportError("no libusb on this machine for the usb backend")
            device = usb.core.find(idVendor=VID, idProduct=PID, backend=backend)
            if device is None:
                raise TransportError(f"no lanner device ({VID:04x}:{PID:04x}) on USB; is the board "
                                     "plugged in and flashed? (docs/hardware.md)")
            self.device = device
            device.set_configuration()
            usb.util.claim_interface(device, INTERFACE)
            interface = device.get_active_configuration()[(INTERFACE, 0)]
            addresses = {endpoint.bEndpointAddress: endpoint for endpoint in interface}
            if EP_OUT not in addresses or EP_IN not in addresses:
                raise TransportError(f"the USB device {VID:04x}:{PID:04x} lacks the lanner "
                                     "endpoints; is it flashed with a lanner bitstream?")
            self.ep_out, self.ep_in = addresses[EP_OUT], addresses[EP_IN]
        except usb.core.NoBackendError:
            raise TransportError("no libusb on this machine for the usb backend") from None
        except usb.core.USBError as error:
            self._release()
            raise TransportError(_explain(error)) from None
        except TransportError:
            self._release()
            raise
        self.reader = threading.Thread(target=self._read_loop, name="lanner-usb-in", daemon=True)
        self.reader.start()

    def _read_loop(self):
        while not self.stop.is_set():
            try:
                data = self.ep_in.read(READ_SIZE, timeout=POLL_MS)
            except usb.core.USBTimeoutError:
                continue
            except usb.core.USBError as error:
                self.records.put(TransportError(_explain(error)))
                return
            if len(data):
                self.records.put(bytes(data))

    def write(self, data):
        try:
            written = self.ep_out.write(data, timeout=self.write_timeout_ms)
        except usb.core.USBTimeoutError:
            raise TransportError(f"the USB device took no data for {self.write_timeout_ms / 1000:g} "
                                 "s") from None
        except usb.core.USBError as error:
            raise TransportError(_explain(error)) from None
        if written != len(data):
            raise TransportError(f"the USB device took {written} of {len(data)} bytes")

    def read(self, timeout):
        try:
            chunks = [self.records.get(timeout=timeout)]
        except queue.Empty:
            return b""
        while not self.records.empty():
            chunks.append(self.records.get_nowait())
        for position, chunk in enumerate(chunks):
            if isinstance(chunk, TransportError):
                # Records read before the failure still count; the error comes on the next read.
                if position:
                    self.records.put(chunk)
                    return b"".join(chunks[:position])
                raise chunk
        return b"".join(chunks)

    def _release(self):
        if self.device is not None:
            try:
                usb.util.dispose_resources(self.device)
            except usb.core.USBError:
                pass            # already gone

    def close(self):
        self.stop.set()
        if getattr(self, "reader", None) is not None:
            self.reader.join()
        self._release()
