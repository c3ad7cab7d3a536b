"""The softik serial protocol's bytes: COBS, CRC-16, frames, payloads, and the firmware's constants."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.rig.board import protocol as P
from pipeline.rig.board._cobs import CobsError, cobs_decode, cobs_encode
from pipeline.rig.board._crc import CRC16_INIT, CRC16_POLY, crc16
from pipeline.rig.board._firmware import SOFTIK_ACCEL, SOFTIK_SPEED
from pipeline.rig.board.motion import move_duration, positions_at

SKETCH = Path(__file__).resolve().parent.parent / "firmware" / "softik_board" / "softik_board.ino"


def _crc16_bitwise(data: bytes, poly: int, init: int) -> int:
    crc = init
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ poly) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def test_crc16_matches_the_catalogue_check_value():
    """CRC-16/CCITT-FALSE of '123456789' is 0x29B1."""
    assert crc16(b"123456789") == 0x29B1


@given(st.binary(max_size=300))
@settings(max_examples=200, deadline=None)
def test_crc16_equals_the_bitwise_reference(data):
    """The table-driven CRC equals the firmware's bit-by-bit loop."""
    assert crc16(data) == _crc16_bitwise(data, CRC16_POLY, CRC16_INIT)


@given(st.binary(max_size=700))
@settings(max_examples=300, deadline=None)
def test_cobs_round_trips_without_zero_bytes(data):
    """COBS output holds no zero byte and decodes back to the input."""
    enc = cobs_encode(data)
    assert 0 not in enc
    assert cobs_decode(enc) == data


def test_cobs_rejects_a_block_running_past_the_end():
    """A code byte pointing beyond the frame is an error."""
    with pytest.raises(CobsError):
        cobs_decode(b"\x05ab")


@given(st.integers(0, 255), st.sampled_from(list(P.Kind)), st.binary(max_size=60))
@settings(max_examples=100, deadline=None)
def test_frames_round_trip(seq, kind, payload):
    """A frame decodes to itself, and its wire bytes end in the single delimiter."""
    wire = P.encode_frame(P.Frame(seq, kind, payload))
    assert wire.endswith(b"\x00") and wire.count(0) == 1
    assert P.decode_frame(wire[:-1]) == P.Frame(seq, kind, payload)


def test_any_flipped_bit_is_detected():
    """Flipping any single bit of a frame makes it fail to decode."""
    wire = P.encode_frame(P.Frame(7, P.Kind.MOVE_TO, P.pack_positions(np.array([1200, -5]))))[:-1]
    for i in range(len(wire)):
        for bit in range(8):
            bad = bytearray(wire)
            bad[i] ^= 1 << bit
            if 0 in bad:
                continue  # a zero would split the frame at the reader, which is also caught
            with pytest.raises(P.FrameError):
                P.decode_frame(bytes(bad))


def test_payloads_round_trip():
    """configure, move_to, hello and state payloads unpack to what was packed."""
    motors = [P.MotorSettings(-100, 2000, 800, 4000, 5), P.MotorSettings(0, 10, 1, 1, 0)]
    assert P.unpack_configure(P.pack_configure(motors)) == motors
    assert P.unpack_positions(P.pack_positions(np.array([-(2**31), 2**31 - 1]))).tolist() == [
        -(2**31),
        2**31 - 1,
    ]
    assert P.unpack_hello(P.pack_hello(P.BoardHello((1, 2), 3))) == P.BoardHello((1, 2), 3)
    state = P.unpack_state(P.pack_state(P.BoardState(np.array([3, 4]), True)))
    assert state.moving and state.positions.tolist() == [3, 4]


def test_reader_splits_a_stream_at_delimiters():
    """Frames split across reads are reassembled; empty frames are skipped."""
    a = P.encode_frame(P.Frame(1, P.Kind.STATE))
    b = P.encode_frame(P.Frame(2, P.Kind.STOP))
    stream = b"\x00" + a + b
    reader = P.FrameReader()
    got = reader.feed(stream[:5]) + reader.feed(stream[5:])
    assert [P.decode_frame(r).seq for r in got] == [1, 2]


def _sketch_defines() -> dict[str, int]:
    text = SKETCH.read_text()
    return {
        m[1]: int(m[2], 0) for m in re.finditer(r"#define\s+(\w+)\s+(0x[0-9A-Fa-f]+|\d+)", text)
    }


def test_firmware_constants_match_the_python_protocol():
    """The sketch's CRC polynomial, initial value, frame kinds and error codes equal the Python ones."""
    d = _sketch_defines()
    assert d["CRC16_POLY"] == CRC16_POLY and d["CRC16_INIT"] == CRC16_INIT
    for kind in P.Kind:
        assert d[f"KIND_{kind.name}"] == kind.value, kind
    for code in P.ErrorCode:
        assert d[f"ERR_{code.name}"] == code.value, code
    assert (
        "crc ^= (uint16_t)data[i] << 8" in SKETCH.read_text()
    )  # MSB-first, unreflected, like crc_hqx
    assert (d["DEFAULT_SPEED"], d["DEFAULT_ACCEL"]) == (SOFTIK_SPEED, SOFTIK_ACCEL)


def test_trapezoid_reaches_target_in_the_analytic_time():
    """A long move takes d/v + v/a, a short one 2·sqrt(d/a), and ends exactly on the target."""
    v, a = np.array([800.0]), np.array([4000.0])
    assert move_duration(np.array([0]), np.array([1000]), v, a) == pytest.approx(
        1000 / 800 + 800 / 4000
    )
    assert move_duration(np.array([0]), np.array([-100]), v, a) == pytest.approx(
        2 * np.sqrt(100 / 4000)
    )
    t = move_duration(np.array([0]), np.array([1000]), v, a)
    assert positions_at(t, np.array([0]), np.array([1000]), v, a).tolist() == [1000]
    assert positions_at(0.5 * t, np.array([0]), np.array([1000]), v, a).tolist() == [
        500
    ]  # symmetric profile
