"""The usb backend through real pyusb, against the simulated device (docs/hardware.md)."""

import json
from importlib.metadata import version

import cv2
import pytest
import usb.control
import usb.core
import usb.util

from lanner.bitstream.boards import TARGETS
from lanner.golden.system import Config, run
from lanner.host import usb as host_usb
from lanner.host.cli import main
from lanner.host.session import ProtocolError, Session
from lanner.host.transport import TransportError
from lanner.host.usb import UsbTransport
from lanner.rtl.usb import EP_IN, EP_OUT, MANUFACTURER, MAX_PACKET, PID, PRODUCT, VID
from lanner.sim.fast import FastModel
from lanner.sim.usb_backend import SimulatedBackend
from synthetic import moving_target

DEVICE_QUALIFIER = 6          # descriptor type (USB 2.0 table 9-5)


class UnplugAfter:
    """The simulated gateware, vanishing from the bus while taking its ``packets``-th packet,
    once the host has read every record sent before it (so that the records the host must keep
    do not depend on when its reader thread runs)."""

    def __init__(self, packets):
        self.device, self.left, self.backend = FastModel(), packets, None

    def feed(self, data):
        self.left -= 1
        if self.left == 0:
            # Called within bulk_write, which holds the backend's condition: waiting releases it.
            assert self.backend.changed.wait_for(lambda: not self.backend.incoming, timeout=30)
            self.backend.unplug()
        return self.device.feed(data)


def unplugging_backend(packets):
    model = UnplugAfter(packets)
    model.backend = SimulatedBackend(model)
    return model.backend


def test_pyusb_enumerates_the_gateware_descriptors():
    device = usb.core.find(idVendor=VID, idProduct=PID, backend=SimulatedBackend())
    assert device is not None and device.speed == usb.util.SPEED_HIGH
    assert (device.manufacturer, device.product) == (MANUFACTURER, PRODUCT)
    assert device.serial_number == version("lanner")
    device.set_configuration()
    interface = device.get_active_configuration()[(0, 0)]
    endpoints = {e.bEndpointAddress: e for e in interface}
    assert sorted(endpoints) == [EP_OUT, EP_IN]
    for endpoint in endpoints.values():
        assert usb.util.endpoint_type(endpoint.bmAttributes) == usb.util.ENDPOINT_TYPE_BULK
        assert endpoint.wMaxPacketSize == MAX_PACKET
    assert usb.util.endpoint_direction(EP_IN) == usb.util.ENDPOINT_IN
    # A high-speed device describes its full-speed self: bcdUSB 2.00, one configuration.
    qualifier = usb.control.get_descriptor(device, 10, DEVICE_QUALIFIER, 0)
    assert bytes(qualifier) == bytes([10, 6, 0x00, 0x02, 0, 0, 0, 64, 1, 0])

def test_session_over_usb_gives_the_golden_records():
    frames, _ = moving_target(frames=9)
    with UsbTransport(SimulatedBackend()) as transport:
        session = Session(transport, in_flight=3)
        session.configure(Config())
        assert list(session.run(frames)) == run(frames)


def test_session_over_usb_of_the_cynthion_build_runs_with_its_defaults():
    """The Cynthion's gateware (its fast model) behind the real pyusb path: the host reads its
    build from INFO and configures it with that build's defaults."""
    cynthion = TARGETS["cynthion"].build
    frames, _ = moving_target(frames=9)
    with UsbTransport(SimulatedBackend(FastModel(cynthion))) as transport:
        session = Session(transport, in_flight=3)
        session.configure()
        assert session.build == cynthion
        records = list(session.run(frames))
    assert records == run(frames, cynthion.config, cynthion.max_roi)
    assert sum(record.detected for record in records) >= 5


def test_no_device_is_one_clear_error():
    with pytest.raises(TransportError, match=r"no lanner device \(1209:0001\) on USB"):
        UsbTransport(SimulatedBackend(present=False))


def test_the_real_libusb_path_finds_no_board_here():
    # This machine has no board: whatever libusb finds (or fails to load), the error is one line.
    with pytest.raises(TransportError, match="no lanner device|no libusb"):
        UsbTransport()


def test_a_vanished_device_stops_the_session():
    frames, _ = moving_target(frames=8)
    expected = run(frames)
    # Packet 1 is the configuration; the device vanishes while taking the 4th frame.
    with UsbTransport(unplugging_backend(5)) as transport:
        session = Session(transport, timeout=5, in_flight=2)
        session.configure(Config())
        got = []
        with pytest.raises(TransportError, match="the USB device disconnected"):
            for record in session.run(frames):
                got.append(record)
    assert got == expected[:len(got)] and len(got) >= 2


def test_a_stuck_device_times_out():
    backend = SimulatedBackend()
    with UsbTransport(backend) as transport:
        session = Session(transport, timeout=0.3)
        session.configure(Config())
        backend.hang()
        with pytest.raises(TransportError, match="took no data"):
            list(session.run(moving_target(frames=2)[0]))

    class Silent:
        def feed(self, data):
            return b""
    with UsbTransport(SimulatedBackend(Silent())) as transport:
        with pytest.raises(ProtocolError, match="no record from the device within 0.3 s"):
            Session(transport, timeout=0.3).configure(Config())


@pytest.fixture
def frame_folder(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for n, frame in enumerate(moving_target(frames=8)[0]):
        cv2.imwrite(str(folder / f"f{n:03d}.png"), frame)
    return folder


def test_lanner_run_usb_equals_golden(frame_folder, tmp_path, monkeypatch):
    monkeypatch.setattr(host_usb, "default_backend", SimulatedBackend)
    for backend in ("golden", "usb"):
        assert main(["run", str(frame_folder), "--backend", backend, "--hfov", "60",
                     "--out", str(tmp_path / f"{backend}.jsonl")]) == 0
    assert (tmp_path / "usb.jsonl").read_text() == (tmp_path / "golden.jsonl").read_text()


@pytest.mark.parametrize("backend, code, message", [
    (lambda: SimulatedBackend(present=False), 2, "no lanner device (1209:0001) on USB"),
    (lambda: unplugging_backend(5), 1, "the USB device disconnected"),
])
def test_lanner_run_usb_errors_are_one_line(frame_folder, tmp_path, monkeypatch, capsys, backend,
                                            code, message):
    monkeypatch.setattr(host_usb, "default_backend", backend)
    out = tmp_path / "r.jsonl"
    assert main(["run", str(frame_folder), "--backend", "usb", "--out", str(out)]) == code
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1].startswith("lanner run: error: ") and message in lines[-1]
    if code == 1:
        # Every record that came back before the device vanished is in the results.
        golden = run(moving_target(frames=8)[0])
        written = [json.loads(line) for line in out.read_text().splitlines()]
        assert 2 <= len(written) < 8
        assert written == [r.as_json() for r in golden[:len(written)]]
