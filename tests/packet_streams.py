"""Host byte streams mixing good packets with every kind of damage, for device tests.

:func:`packet_stream` returns the bytes and the frames it sent by sequence number, so a test
can check both the records of a device and the pixels it took.
"""

import numpy as np

from lanner.golden.kalman import Params
from lanner.golden.protocol import (HEADER, MAGIC, PacketType, config_packet, frame_packet,
                                    info_packet, packet, reset_packet)
from lanner.golden.system import Config

CONFIGS = [Config(), Config(k_g=5, c_g=-3, polarity=1, blob_min=1, confirm_n=1, confirm_m=2),
           Config(k_g=9, k_r=5, c_r=12, polarity=2, max_passes=3)]
BAD_CONFIGS = [Config(k_g=4), Config(k_g=17), Config(polarity=0), Config(confirm_n=5, confirm_m=4),
               Config(kalman=Params(r=1 << 24)), Config(c_g=300)]


def _frame(rng, max_side):
    h, w = (int(v) for v in rng.integers(1, max_side + 1, 2))
    if rng.random() < 0.3:
        return rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    return rng.integers(0, 256, (h, w), dtype=np.uint8)


def packet_stream(seed, count=30, max_side=9, max_width=2304):
    """(bytes, {seq: frame}) of ``count`` packets, good and damaged, from ``seed``; some with an
    INFO request or a packet of another protocol version before them."""
    rng = np.random.default_rng(seed)
    # Drawn apart, so that the other packets are those of the streams before INFO existed.
    extra = np.random.default_rng([seed, 1])
    out, frames = bytearray(), {}
    for seq in range(count):
        chance = extra.random()
        if chance < 0.06:
            out += info_packet(seq)
        elif chance < 0.1:
            other = bytearray(reset_packet(seq) if chance < 0.08 else info_packet(seq))
            other[len(MAGIC) - 1] = int(extra.choice([0, 1, 3, ord("L")]))
            out += other
        choice = rng.random()
        if choice < 0.45:
            frame = _frame(rng, max_side)
            frames[seq] = frame
            data = bytearray(frame_packet(frame, seq, horizon=int(rng.integers(-40, 40))
                                          if rng.random() < 0.5 else None))
            damage = rng.random()
            if damage < 0.1:
                data[HEADER.size + int(rng.integers(0, len(data) - HEADER.size - 6))] ^= 0x10
            elif damage < 0.15:
                data[-1 - int(rng.integers(0, 6))] ^= 0x01          # trailer
            elif damage < 0.2:
                data[int(rng.integers(0, HEADER.size))] ^= 0x04     # header (CRC or magic)
            elif damage < 0.25:
                data = data[:int(rng.integers(1, len(data)))]       # truncated
            out += data
        elif choice < 0.55:
            out += config_packet(CONFIGS[int(rng.integers(len(CONFIGS)))], seq)
        elif choice < 0.6:
            out += config_packet(BAD_CONFIGS[int(rng.integers(len(BAD_CONFIGS)))], seq)
        elif choice < 0.65:
            out += reset_packet(seq)
        elif choice < 0.72:
            # Garbage, sometimes with partial magics in it.
            junk = bytearray(rng.integers(0, 256, int(rng.integers(1, 12)), dtype=np.uint8))
            if rng.random() < 0.5:
                junk[int(rng.integers(len(junk))):] = MAGIC[:int(rng.integers(1, 4))]
            out += junk
        elif choice < 0.8:
            width, height = int(rng.integers(1, 4)), int(rng.integers(1, 4))
            cases = [
                packet(PacketType.FRAME, bytes(width * height), seq, max_width + 1, height),
                packet(PacketType.FRAME, b"", seq, 0, height),
                packet(PacketType.FRAME, bytes(width * height + 1), seq, width, height),
                packet(PacketType.FRAME, bytes(width * height), seq, width, height,
                       pixel_format=5),
                packet(9, b"abc", seq),
                packet(PacketType.CONFIG, b"\x00" * 3, seq),
                packet(PacketType.RESET, b"\x01", seq),
            ]
            out += cases[int(rng.integers(len(cases)))]
        else:
            frame = _frame(rng, max_side)
            frames[seq] = frame
            out += frame_packet(frame, seq)
    return bytes(out), frames
