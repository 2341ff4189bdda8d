"""Transports: where the device runs (``docs/protocol.md``). All of them move the same bytes.

A :class:`Transport` is a byte pipe to a device: :meth:`~Transport.write` host packets,
:meth:`~Transport.read` whatever record bytes have arrived. ``golden`` runs the golden device
(:class:`lanner.golden.top.Device`) in-process; ``sim`` runs the gateware top compiled by
Verilator (:class:`lanner.sim.fast.FastModel`) in-process; ``usb`` is a board over pyusb
(:mod:`lanner.host.usb`). ``sim`` and ``usb`` exchange the same bytes as ``golden``. ``golden`` and
``sim`` run the :class:`~lanner.golden.build.Build` they are given; a board brings its own.
"""

import abc

from ..golden.build import DEFAULT_BUILD
from ..golden.top import Device

__all__ = ["Transport", "DeviceTransport", "GoldenTransport", "SimTransport", "TransportError",
           "open_transport", "BACKENDS"]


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


class DeviceTransport(Transport):
    """A device model in-process (anything with ``feed(bytes) -> bytes``): no waiting."""

    def __init__(self, device):
        self.device = device
        self.pending = bytearray()

    def write(self, data):
        self.pending += self.device.feed(data)

    def read(self, timeout):
        data = bytes(self.pending)
        self.pending.clear()
        return data


class GoldenTransport(DeviceTransport):
    """The golden device of a :class:`~lanner.golden.build.Build`."""

    def __init__(self, build=DEFAULT_BUILD):
        super().__init__(Device(build))


class SimTransport(DeviceTransport):
    """The gateware top of a :class:`~lanner.golden.build.Build` in Verilator; the first use of
    a build compiles it (a minute or two)."""

    def __init__(self, build=DEFAULT_BUILD):
        from ..sim.fast import FastModel, ModelError
        try:
            super().__init__(FastModel(build))
        except ModelError as error:
            raise TransportError(str(error)) from None

    def write(self, data):
        from ..sim.fast import ModelError
        try:
            super().write(data)
        except ModelError as error:
            raise TransportError(str(error)) from None

    def close(self):
        self.device.close()


def _usb(build):
    # The board's bitstream fixes its build; the session reads it from the device.
    from .usb import UsbTransport
    return UsbTransport()


BACKENDS = {"golden": GoldenTransport, "sim": SimTransport, "usb": _usb}


def open_transport(backend, build=DEFAULT_BUILD):
    """The transport of a ``--backend`` name; ``golden`` and ``sim`` run ``build``."""
    if backend not in BACKENDS:
        raise TransportError(f"no {backend} backend; use one of {', '.join(BACKENDS)}")
    return BACKENDS[backend](build)
