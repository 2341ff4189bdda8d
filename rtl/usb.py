"""The device's USB identity: one function builds its descriptors (DESIGN §7).

The gateware's control endpoint serves :func:`descriptors` (LUNA's
``USBDevice.add_standard_control_endpoint``), and the pyusb simulation backend
(:mod:`lanner.sim.usb_backend`) answers the host with the very same bytes, so what the host
enumerates in tests is what the board enumerates.

One vendor-specific interface with two bulk endpoints of :data:`MAX_PACKET` bytes (USB 2.0 high
speed): :data:`EP_OUT` takes host packets, :data:`EP_IN` sends records
(``docs/protocol.md``). The IDs are pid.codes' test VID and PID until a PID is allocated.
"""

from importlib.metadata import version

from usb_protocol.emitters import DeviceDescriptorCollection
from usb_protocol.types import USBTransferType

__all__ = ["VID", "PID", "EP_OUT", "EP_IN", "INTERFACE", "MAX_PACKET", "MANUFACTURER", "PRODUCT",
           "descriptors"]

VID = 0x1209            # pid.codes
PID = 0x0001            # pid.codes test PID
INTERFACE = 0
EP_OUT = 0x01
EP_IN = 0x81
MAX_PACKET = 512        # bulk, high speed
MANUFACTURER = "lanner"
PRODUCT = "lanner sense-and-avoid front end"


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
