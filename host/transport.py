"""Transports: where the device runs (DESIGN §7). All of them move the same bytes.

A :class:`Transport` is a byte pipe to a device: :meth:`~Transport.write` host packets,
:meth:`~Transport.read` whatever record bytes have arrived. ``golden`` runs the golden device
(:class:`lanner.golden.top.Device`) in-process; ``usb`` is a board over pyusb
(:mod:`lanner.host.usb`); ``sim`` (the Verilator model of the gateware top) is not built yet.
"""

import abc

from ..golden.top import Device

__all__ = ["Transport", "GoldenTransport", "TransportError", "open_transport", "BACKENDS"]


class TransportError(Exception):
    """The device cannot be reached or stopped answering; one line for the user."""


class Transport(abc.ABC):
    """A byte pipe to a device."""

    @abc.abstractmethod
    def write(self, data):
        """Send host bytes."""

    @abc.abstractmethod
    def read(self, timeout):
        """Record bytes that have arrived, waiting up to ``timeout`` s for some; ``b""`` if none."""

    def close(self):
        """Release the device."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class GoldenTransport(Transport):
    """The golden device in-process: bytes in, bytes out, no waiting."""

    def __init__(self, **build):
        self.device = Device(**build)
        self.pending = bytearray()

    def write(self, data):
        self.pending += self.device.feed(data)

    def read(self, timeout):
        data = bytes(self.pending)
        self.pending.clear()
        return data


def _usb():
    from .usb import UsbTransport
    return UsbTransport()


BACKENDS = {"golden": GoldenTransport, "usb": _usb}


def open_transport(backend):
    """The transport of a ``--backend`` name, with the build's default parameters."""
    if backend not in BACKENDS:
        raise TransportError(f"the {backend} backend is not built yet; use --backend golden or usb")
    return BACKENDS[backend]()
