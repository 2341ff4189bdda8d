"""A pyusb backend that presents a simulated lanner device (``docs/hardware.md``).

:class:`SimulatedBackend` implements :class:`usb.backend.IBackend`: pyusb enumerates, configures
and talks to it exactly as to libusb, so :class:`lanner.host.usb.UsbTransport` runs its real
pyusb code path without hardware. Descriptors come from the gateware's own descriptor code
(:func:`lanner.rtl.usb.descriptors`); bulk OUT bytes go into a device model (anything with
``feed(bytes) -> bytes``: the gateware top's fast Verilator model by default, or
:class:`lanner.golden.top.Device`) and its record bytes come back on bulk IN.

Faults a host must survive: :meth:`~SimulatedBackend.unplug` (every later call fails with
``ENODEV``, as libusb does for a vanished device) and :meth:`~SimulatedBackend.hang` (the device
stops taking and giving data: transfers time out). ``present=False`` is an empty bus.
"""

import errno
import struct
import threading
import types

import usb.backend
import usb.core
import usb.util

from ..rtl.usb import descriptors
from .fast import FastModel

__all__ = ["SimulatedBackend", "descriptor_fields"]

_DEVICE = struct.Struct("<BBHBBBBHHHBBBB")
_CONFIGURATION = struct.Struct("<BBHBBBBB")
_INTERFACE = struct.Struct("<BBBBBBBBB")
_ENDPOINT = struct.Struct("<BBBBHB")
_FIELDS = {
    _DEVICE: ("bLength", "bDescriptorType", "bcdUSB", "bDeviceClass", "bDeviceSubClass",
              "bDeviceProtocol", "bMaxPacketSize0", "idVendor", "idProduct", "bcdDevice",
              "iManufacturer", "iProduct", "iSerialNumber", "bNumConfigurations"),
    _CONFIGURATION: ("bLength", "bDescriptorType", "wTotalLength", "bNumInterfaces",
                     "bConfigurationValue", "iConfiguration", "bmAttributes", "bMaxPower"),
    _INTERFACE: ("bLength", "bDescriptorType", "bInterfaceNumber", "bAlternateSetting",
                 "bNumEndpoints", "bInterfaceClass", "bInterfaceSubClass", "bInterfaceProtocol",
                 "iInterface"),
    _ENDPOINT: ("bLength", "bDescriptorType", "bEndpointAddress", "bmAttributes",
                "wMaxPacketSize", "bInterval"),
}
_LAYOUTS = {usb.util.DESC_TYPE_DEVICE: _DEVICE, usb.util.DESC_TYPE_CONFIG: _CONFIGURATION,
            usb.util.DESC_TYPE_INTERFACE: _INTERFACE, usb.util.DESC_TYPE_ENDPOINT: _ENDPOINT}
_GET_DESCRIPTOR = 6
_SET_CONFIGURATION = 9
# libusb's error codes, as its pyusb backend reports them.
_LIBUSB_NO_DEVICE = -4
_LIBUSB_TIMEOUT = -7


def descriptor_fields(raw):
    """The fields of a device, configuration (its first 9 bytes), interface or endpoint
    descriptor (bytes), named as pyusb names them."""
    layout = _LAYOUTS[raw[1]]
    return dict(zip(_FIELDS[layout], layout.unpack_from(raw)))


def _parse(raw, **extra):
    return types.SimpleNamespace(**descriptor_fields(raw), extra_descriptors=b"", **extra)


class SimulatedBackend(usb.backend.IBackend):
    """The simulated device on a bus of its own.

    Parameters
    ----------
    device : object with ``feed(bytes) -> bytes``, optional
        The device model behind the endpoints; the gateware top in Verilator
        (:class:`lanner.sim.fast.FastModel`) by default.
    present : bool
        Whether the device is on the bus at all.
    serial : str, optional
        Serial number string (see :func:`~lanner.rtl.usb.descriptors`).
    """

    def __init__(self, device=None, present=True, serial=None):
        super().__init__()
        self.device = device if device is not None else FastModel()
        self.present = present
        self.collection = descriptors(serial)
        self.raw = {(int(kind), index): bytes(blob) for kind, index, blob in self.collection}
        self._split_configuration(self.raw[(usb.util.DESC_TYPE_CONFIG, 0)])
        self.configuration = 0
        self.claimed = set()
        self.incoming = bytearray()         # record bytes not yet read by the host
        self.hung = False
        self.changed = threading.Condition()

    def _split_configuration(self, raw):
        self.config_desc = _parse(raw)
        self.interfaces, self.endpoints = [], []
        offset = self.config_desc.bLength
        while offset < len(raw):
            length, kind = raw[offset], raw[offset + 1]
            if kind == usb.util.DESC_TYPE_INTERFACE:
                self.interfaces.append(_parse(raw[offset:]))
                self.endpoints.append([])
            elif kind == usb.util.DESC_TYPE_ENDPOINT:
                # pyusb also wants the audio endpoints' two extra fields.
                self.endpoints[-1].append(_parse(raw[offset:], bRefresh=0, bSynchAddress=0))
            offset += length

    # Faults ------------------------------------------------------------------------------------

    def unplug(self):
        """The device vanishes: every later operation fails as on a disconnected device."""
        with self.changed:
            self.present = False
            self.changed.notify_all()

    def hang(self):
        """The device stops moving data: bulk transfers time out."""
        with self.changed:
            self.hung = True
            self.changed.notify_all()

    def _check_present(self):
        if not self.present:
            raise usb.core.USBError("No such device (it may have been disconnected)",
                                    _LIBUSB_NO_DEVICE, errno.ENODEV)

    @staticmethod
    def _timeout():
        return usb.core.USBTimeoutError("Operation timed out", _LIBUSB_TIMEOUT, errno.ETIMEDOUT)

    # IBackend ----------------------------------------------------------------------------------

    def enumerate_devices(self):
        if self.present:
            yield self

    def get_device_descriptor(self, dev):
        self._check_present()
        return _parse(self.raw[(usb.util.DESC_TYPE_DEVICE, 0)], bus=1, address=1,
                      port_number=1, port_numbers=(1,), speed=usb.util.SPEED_HIGH)

    def get_configuration_descriptor(self, dev, config):
        self._check_present()
        if config != 0:
            raise IndexError(f"no configuration {config}")
        return self.config_desc

    def get_interface_descriptor(self, dev, intf, alt, config):
        self.get_configuration_descriptor(dev, config)
        if alt != 0:
            raise IndexError(f"no alternate setting {alt}")
        return self.interfaces[intf]

    def get_endpoint_descriptor(self, dev, ep, intf, alt, config):
        self.get_interface_descriptor(dev, intf, alt, config)
        return self.endpoints[intf][ep]

    def open_device(self, dev):
        self._check_present()
        return self

    def close_device(self, dev_handle):
        pass

    def set_configuration(self, dev_handle, config_value):
        self._check_present()
        if config_value not in (0, self.config_desc.bConfigurationValue):
            raise usb.core.USBError("Invalid parameter", -2, errno.EINVAL)
        self.configuration = config_value

    def get_configuration(self, dev_handle):
        self._check_present()
        return self.configuration

    def claim_interface(self, dev_handle, intf):
        self._check_present()
        if intf >= len(self.interfaces):
            raise usb.core.USBError("Entity not found", -5, errno.ENOENT)
        self.claimed.add(intf)

    def release_interface(self, dev_handle, intf):
        self.claimed.discard(intf)

    def ctrl_transfer(self, dev_handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        self._check_present()
        if bRequest == _GET_DESCRIPTOR and bmRequestType & 0x80:
            raw = self.raw.get((wValue >> 8, wValue & 0xFF))
            if raw is None:
                raise usb.core.USBError("Pipe error", -9, errno.EPIPE)   # a stall, as a device gives
            count = min(len(raw), len(data))
            data[:count] = type(data)(data.typecode, raw[:count])
            return count
        if bRequest == _SET_CONFIGURATION and not bmRequestType & 0x80:
            self.set_configuration(dev_handle, wValue)
            return 0
        raise usb.core.USBError("Pipe error", -9, errno.EPIPE)

    def _check_endpoint(self, ep, intf):
        self._check_present()
        if not self.configuration or intf not in self.claimed:
            raise usb.core.USBError("Access denied (insufficient permissions)", -3, errno.EACCES)
        if ep not in {e.bEndpointAddress for e in self.endpoints[intf]}:
            raise usb.core.USBError("Entity not found", -5, errno.ENOENT)

    def bulk_write(self, dev_handle, ep, intf, data, timeout):
        with self.changed:
            self._check_endpoint(ep, intf)
            if self.hung:
                raise self._timeout()
            self.incoming += self.device.feed(bytes(data))
            self.changed.notify_all()
        return len(data)

    def bulk_read(self, dev_handle, ep, intf, buff, timeout):
        with self.changed:
            self._check_endpoint(ep, intf)
            # pyusb's timeout 0 means forever, as in libusb.
            ready = self.changed.wait_for(
                lambda: not self.present or (self.incoming and not self.hung),
                timeout / 1000 if timeout else None)
            self._check_present()
            if not ready:
                raise self._timeout()
            count = min(len(buff), len(self.incoming))
            buff[:count] = type(buff)(buff.typecode, self.incoming[:count])
            del self.incoming[:count]
            self.changed.notify_all()
            return count

    def clear_halt(self, dev_handle, ep):
        self._check_present()

    def reset_device(self, dev_handle):
        self._check_present()
