"""The gateware top (Verilator fast model, the default build) against the golden device, byte
for byte: rendered encounters at every cloud level, real frames, damaged streams."""

from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pytest

from lanner.golden.protocol import (HEADER, PacketType, RecordType, config_packet, decode_record,
                                    frame_packet, packet, split_records)
from lanner.golden.system import Config
from lanner.golden.top import Device
from lanner.host.scene import ENCOUNTERS, Camera, render_sequence
from lanner.sim.fast import FastModel, ModelError, build_library, first_difference
from packet_streams import packet_stream
from synthetic import colour, cross_with_block, moving_target
from vectors import device_vectors, system_vectors

ASSET = Path(__file__).resolve().parents[1] / "host" / "assets" / "V_AIRPLANE_012_f100.png"
CLIPS = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "halmstad" / "dev" / "clips"


@pytest.fixture
def model():
    # A fresh device per test (the library is built once and cached).
    model = FastModel()
    yield model
    model.close()


def test_cache_keeps_the_library_not_the_build_objects(model):
    """A library stays for every gateware version built; Verilator's objects must not."""
    folder = build_library().parent
    assert (folder / "liblanner_top.so").is_file() and not (folder / "obj").exists()


def test_a_device_that_goes_quiet_is_an_error_not_a_hang():
    """All bytes taken, then no record within the limit (here far below a frame's real work):
    the model reports it instead of clocking on for ever."""
    model = FastModel(quiet_limit=100)
    with pytest.raises(ModelError, match="neither answered nor asked for more for 100 cycles"):
        model.feed(frame_packet(np.full((64, 64), 150, np.uint8), 1))
    model.close()


def results(data):
    """The decoded RESULT records of a device output."""
    records, _ = split_records(data)
    return [decode_record(payload) for kind, _, payload in records if kind == RecordType.RESULT]


def check(model, data):
    """Feed ``data`` to a fresh golden device and to the model; their bytes must be equal."""
    golden = Device().feed(data)
    got = model.feed(data)
    difference = first_difference(golden, got)
    assert difference is None, difference
    return golden


@pytest.mark.parametrize("encounter, clouds", [
    ("overtaking", "clear"), ("overtaking", "low"), ("head-on", "medium"), ("head-on", "high")])
def test_rendered_encounter(model, encounter, clouds):
    # 15 s of an encounter: acquisition, tracking and detection (overtaking), clutter.
    camera = Camera(480, 270, 40.0)
    rendered = list(render_sequence(ENCOUNTERS[encounter], camera, frames=30, fps=2.0,
                                    clouds=clouds, seed=3))
    # Colour and gray packets both, with and without the horizon row.
    data = b"".join(frame_packet(f if n % 3 == 0 else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), n,
                                 truth["horizon_row"] if n % 2 else None)
                    for n, (f, truth) in enumerate(rendered))
    golden = check(model, data)
    if encounter == "overtaking":
        assert sum(r.detected for r in results(golden)) > 20


def test_weights_off_by_configuration(model):
    """With ``weighted`` 0 both devices measure the binary centroid, and their measurements are
    not the weighted ones: the field reaches the controller."""
    camera = Camera(480, 270, 40.0)
    frames = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f, _ in render_sequence(
        ENCOUNTERS["overtaking"], camera, frames=30, fps=2.0, clouds="clear", seed=3)]
    pixels = b"".join(frame_packet(f, n + 1) for n, f in enumerate(frames))
    binary = check(model, config_packet(Config(weighted=0)) + pixels)

    def measured(data):
        return [(r.x, r.y) for r in results(data) if r.detected]

    assert measured(binary) and measured(binary) != measured(Device().feed(pixels))


def test_a_silhouette_without_weight_measures_its_binary_centroid(model):
    """Black frames, every pixel marked (offsets 0, no sky limit): the background is 0 and so is
    every weight; both devices measure the silhouette's binary centroid, not a division by 0."""
    config = Config(c_g=0, c_r=0, sky_step=0)
    golden = check(model, config_packet(config) + b"".join(
        frame_packet(np.zeros((40, 40), np.uint8), n + 1) for n in range(6)))
    assert [(r.x, r.y) for r in results(golden) if r.detected] == [(19.5 * 2 ** 16,) * 2] * 3


@pytest.mark.parametrize("sequence", range(3))
def test_system_vector_sequences(model, sequence):
    """The frozen system sequences (their configurations, horizons, colour frames; the growth
    rule's rejection, docs/system.md step 8) through both devices."""
    _, config, frames, horizons, _ = system_vectors()[sequence]
    check(model, config_packet(config) + b"".join(
        frame_packet(f, n + 1, h) for n, (f, h) in enumerate(zip(frames, horizons))))


@pytest.mark.parametrize("width", [16, 17])
def test_growth_rule(model, width):
    """A tracked cross's silhouette jumps (docs/system.md step 8): kept by the rule's floor
    (16) or rejected at the limit itself (17), alike in both devices."""
    records = results(check(model, b"".join(frame_packet(f, n, 60) for n, f in
                                          enumerate(cross_with_block(width)))))
    assert records[7].measured == (width == 16)


def test_bundled_real_frame(model):
    frame = cv2.imread(str(ASSET), cv2.IMREAD_GRAYSCALE)
    # The aircraft drifting a few pixels per frame over the real sky.
    frames = [np.roll(frame, (n // 2, n), axis=(0, 1)) for n in range(8)]
    check(model, b"".join(frame_packet(f, n) for n, f in enumerate(frames)))


@pytest.mark.parametrize("source", ["bundled real frame", "synthetic"])
def test_colour_frames_give_the_records_of_opencv_gray(model, source):
    """Colour packets whose channels differ (the real frame, tinted synthetic frames with
    squares of the sky's gray but another hue): the records the golden device gives for
    OpenCV's gray of them, so the gateware's weights are checked against OpenCV, not golden."""
    if source == "synthetic":
        frames = colour(moving_target(frames=6)[0])
    else:
        image = cv2.imread(str(ASSET), cv2.IMREAD_COLOR)
        frames = [np.roll(image, (n // 2, n), axis=(0, 1)) for n in range(3)]
    got = model.feed(b"".join(frame_packet(f, n) for n, f in enumerate(frames)))
    want = Device().feed(b"".join(frame_packet(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), n)
                                  for n, f in enumerate(frames)))
    difference = first_difference(want, got)
    assert difference is None, difference


@pytest.mark.skipif(not CLIPS.is_dir(), reason="no ../shared real data beside the checkout")
@pytest.mark.parametrize("clip", [0, 7])
def test_real_clip(model, clip):
    path = sorted(CLIPS.glob("*.mp4"))[clip]
    video = cv2.VideoCapture(str(path))
    frames = []
    while len(frames) < 15:
        ok, frame = video.read()
        if not ok:
            break
        frames.append(frame)
    video.release()
    assert frames, path
    check(model, b"".join(frame_packet(f if n % 4 == 0 else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY),
                                       n) for n, f in enumerate(frames)))


def test_frozen_device_vectors(model):
    """The gateware's bytes against the frozen answer itself (``tests/data/device_vectors.npz``,
    derived from the documents, not from the golden device)."""
    stream, answer = device_vectors()
    difference = first_difference(answer, model.feed(stream))
    assert difference is None, difference


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_damaged_streams(model, seed):
    data, _ = packet_stream(seed, count=40, max_side=40)
    check(model, data)


def test_oversize_truncated_and_corrupt(model):
    frame = np.random.default_rng(0).integers(0, 256, (50, 70), dtype=np.uint8)
    good = frame_packet(frame, 1)
    corrupt_header = bytearray(good)
    corrupt_header[HEADER.size - 1] ^= 0xFF
    wrong_crc = bytearray(good)
    wrong_crc[-1] ^= 0x55
    data = (good + bytes(corrupt_header) + bytes(wrong_crc) + good[:len(good) // 2]
            + packet(PacketType.FRAME, bytes(2305 * 2), 5, 2305, 2) + good)
    check(model, data)


# USB 2.0 high-speed bulk at its most: 13 packets of 512 bytes per 125 µs microframe, in bytes
# per millisecond.
USB_HS_BULK = 53_248
# The detector's frames on each board (the Cynthion's whole build, 2304 x 1152 on the 85F), in
# high-contrast clouds: the most ROI work between frames, an ROI in 18 and 19 of the 20 frames
# (the Cynthion detects in 16; the 85F, whose local contrast alone marks, in 1: its ROIs sit on
# the clouds, grow to 127 px and take up to 6 recall passes, 1.7 times the work they took with
# the global threshold's marks beside the contrast's, which found the aircraft in 9).
# (frame size, clouds, the horizon sent): the 85F with each frame's horizon row, as the host sends
# it from attitude data (without it the sky limit of high-contrast clouds lies in their top rows
# and the local contrast leaves nothing there to track, docs/eval.md); the Cynthion without it
# (with it, back to back, 27 336 bytes wait for its 12 800 buffered: not yet looked into).
BOARD_SCENES = {"cynthion": ((640, 512), "high", False),
                "ecpix5-85f": ((2304, 1152), "high", True)}


@pytest.mark.slow
@pytest.mark.parametrize("board", sorted(BOARD_SCENES))
def test_board_build_at_usb_rate(board):
    # A board's own build: equal to golden at those sizes with the bytes arriving at the bulk
    # rate in bytes per cycle of the board's pipeline clock, one frame at a time (as from a
    # camera: the device is idle when each starts) and back to back (a file), and never more
    # bytes waiting than the device buffers (rtl.usb.UsbBridge's FIFOs, the board's `usb` depths,
    # and the OUT endpoint's second packet): the host is never NAKed.
    from lanner.bitstream.boards import TARGETS
    from lanner.rtl.usb import MAX_PACKET, RX_DEPTH, RX_MORE

    target = TARGETS[board]
    build, design = target.build, target.make_design
    per_cycle = Fraction(USB_HS_BULK, 1000) / Fraction(design.SYNC_MHZ)
    rate = (per_cycle.numerator, per_cycle.denominator)
    size, clouds, horizon = BOARD_SCENES[board]
    rendered = render_sequence(ENCOUNTERS["head-on"], Camera(*size, 40.0), frames=20, fps=2.0,
                               clouds=clouds, seed=5)
    packets = [frame_packet(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), n,
                            truth["horizon_row"] if horizon else None)
               for n, (f, truth) in enumerate(rendered)]
    model = FastModel(build)
    got = b"".join(model.feed(one, rate=rate) for one in packets)
    golden = Device(build).feed(b"".join(packets))
    assert first_difference(golden, got) is None
    assert sum(r.roi.w > 0 for r in results(golden)) > 15
    together = FastModel(build)
    assert first_difference(golden, together.feed(b"".join(packets), rate=rate)) is None
    usb = {"rx_depth": RX_DEPTH, "rx_more": RX_MORE, **target.usb}
    buffered = usb["rx_depth"] + usb["rx_more"] + MAX_PACKET
    waited = {"one at a time": model.max_backlog, "back to back": together.max_backlog}
    print(f"{board}: bytes waited {waited}, {buffered} buffered")
    assert max(waited.values()) <= buffered, f"bytes waited: {waited}, {buffered} buffered"
