"""Every board's build as the host meets it: the golden device and the gateware top (fast model)
of each build say what they are (INFO), take the build's default configuration, refuse nothing a
user sends that the host has not checked first, and run a rendered encounter equal to the golden
system of that build."""

import cv2
import pytest

from lanner.bitstream.boards import TARGETS
from lanner.golden.protocol import VERSION, decode_info, info_packet, split_records
from lanner.golden.system import Config, run
from lanner.golden.top import Device
from lanner.golden.threshold import Polarity
from lanner.host.scene import ENCOUNTERS, Camera, render_sequence
from lanner.host.session import ConfigError, Session
from lanner.host.transport import open_transport
from lanner.sim.fast import FastModel

BOARDS = sorted(TARGETS)


@pytest.fixture(scope="module")
def encounter():
    """An overtaking intruder in low clouds, small frames every board takes, with the horizon
    rows the INS reports: without them the sky limit would stop at this narrow camera's haze,
    which brightens by more than ``sky_step`` / 8 gray levels a row above the horizon
    (``docs/system.md`` step 3)."""
    rendered = list(render_sequence(ENCOUNTERS["overtaking"], Camera(320, 160, 30.0), frames=16,
                                    fps=1.0, clouds="low", seed=4))
    return ([cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) for frame, _ in rendered],
            [truth["horizon_row"] for _, truth in rendered])


@pytest.mark.parametrize("backend", ["golden", "sim"])
@pytest.mark.parametrize("board", BOARDS)
def test_a_board_build_runs_with_its_defaults(board, backend, encounter):
    frames, horizons = encounter
    build = TARGETS[board].build
    with open_transport(backend, build) as transport:
        session = Session(transport)
        assert session.info() == build
        session.configure()
        records = list(session.run(frames, horizons))
    assert records == run(frames, build.config, build.max_roi, horizons)
    assert sum(record.detected for record in records) >= 4


@pytest.mark.parametrize("board", BOARDS)
def test_info_is_the_same_bytes_from_golden_and_gateware(board):
    build = TARGETS[board].build
    data = info_packet(7)
    model = FastModel(build)
    got = model.feed(data)
    model.close()
    assert got == Device(build).feed(data)
    [(_, seq, payload)], _ = split_records(got)
    assert seq == 7 and decode_info(payload) == (VERSION, build)


def test_a_configuration_beyond_the_build_is_refused_by_the_host():
    cynthion = TARGETS["cynthion"].build
    sent = []

    with open_transport("golden", cynthion) as transport:
        write = transport.write
        transport.write = lambda data: sent.append(data) or write(data)
        session = Session(transport)
        with pytest.raises(ConfigError, match=r"^the configuration does not fit the device's "
                           r"build: k_g must be an odd integer from 3 to 7 \(max_window 7\), "
                           r"not 15$"):
            session.configure(Config())
        assert len(sent) == 1               # the INFO request, no configuration
        session.configure(Config(k_g=5, k_r=7, polarity_l=Polarity(0), weighted=0))
