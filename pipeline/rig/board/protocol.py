"""The softik serial protocol: COBS frames with a CRC-16 and a sequence number.

One frame on the wire is ``COBS(seq | kind | payload | crc16) 0x00``:

- ``seq`` (u8): the host numbers each new command; a retry reuses the number, and the board
  answers a repeated number with its cached reply instead of executing the command again, which
  makes retries idempotent (a move is never executed twice).
- ``kind`` (u8): a command code (host to board) or a reply code (board to host).
- ``payload``: little-endian fields (AVR and ARM byte order), laid out per kind below.
- ``crc16`` (u16, big-endian): CRC-16/CCITT-FALSE over ``seq | kind | payload``.

Every command gets exactly one reply with the same ``seq``: ``ACK`` (with the command's result)
or ``NACK`` (with an :class:`ErrorCode`). After a reset the board sends one unsolicited
``READY`` frame (``seq`` 0). Byte layouts: ``docs/serial-protocol.md``.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

import numpy as np

from pipeline.rig.board._cobs import CobsError, cobs_decode, cobs_encode
from pipeline.rig.board._crc import crc16

__all__ = [
    "Kind",
    "ErrorCode",
    "Frame",
    "FrameError",
    "FrameReader",
    "MotorSettings",
    "BoardHello",
    "BoardState",
    "encode_frame",
    "decode_frame",
    "pack_positions",
    "unpack_positions",
    "pack_configure",
    "unpack_configure",
    "pack_hello",
    "unpack_hello",
    "pack_state",
    "unpack_state",
    "MAX_FRAME",
]

MAX_FRAME = 256  # longest encoded frame either side accepts [bytes]
_MOTOR = struct.Struct(
    "<iiIIi"
)  # min, max [steps], max speed [steps/s], acceleration [steps/s²], position [steps]


class Kind(enum.IntEnum):
    """Frame kinds: commands (host to board) below 0x80, replies from 0x80."""

    HELLO = 0x01
    CONFIGURE = 0x02
    MOVE_TO = 0x03
    STATE = 0x04
    STOP = 0x05
    ACK = 0x80
    NACK = 0x81
    READY = 0x82


class ErrorCode(enum.IntEnum):
    """Why the board refused a command (the payload of a NACK)."""

    BAD_CRC = 0x01
    BAD_FRAME = 0x02
    UNKNOWN_COMMAND = 0x03
    BAD_LENGTH = 0x04
    OUT_OF_LIMITS = 0x05
    NOT_CONFIGURED = 0x06
    BUSY = 0x07


class FrameError(ValueError):
    """Bytes between two delimiters are not a valid frame (bad COBS, too short, bad CRC)."""


@dataclass(frozen=True)
class Frame:
    """One decoded frame.

    Attributes:
        seq: Sequence number, 0..255.
        kind: Command or reply code (:class:`Kind` value).
        payload: The kind's fields, not yet unpacked.
    """

    seq: int
    kind: int
    payload: bytes = b""

    def __post_init__(self) -> None:
        if not (0 <= self.seq <= 255 and 0 <= self.kind <= 255):
            raise ValueError(
                f"Frame seq and kind must be bytes, got seq={self.seq} kind={self.kind}"
            )


@dataclass(frozen=True)
class MotorSettings:
    """What ``configure`` sets for one motor.

    Attributes:
        min_steps: Lower position limit [steps].
        max_steps: Upper position limit [steps].
        max_speed: Cruise speed [steps/s].
        acceleration: Acceleration and deceleration [steps/s²].
        position: The position the board's counter is set to [steps] (where the motor is).
    """

    min_steps: int
    max_steps: int
    max_speed: int
    acceleration: int
    position: int

    def __post_init__(self) -> None:
        if not self.min_steps <= self.position <= self.max_steps:
            raise ValueError(
                f"MotorSettings.position {self.position} outside [{self.min_steps}, {self.max_steps}]"
            )
        if self.max_speed <= 0 or self.acceleration <= 0:
            raise ValueError(
                f"MotorSettings speed and acceleration must be positive, got {self.max_speed}, {self.acceleration}"
            )


@dataclass(frozen=True)
class BoardHello:
    """The board's answer to ``hello`` (and the payload of ``READY``)."""

    firmware: tuple[int, int]
    n_motors: int


@dataclass(frozen=True)
class BoardState:
    """The board's answer to ``state``.

    Attributes:
        positions: Current motor positions [steps], shape (P,).
        moving: True while any motor has not reached its target.
    """

    positions: np.ndarray
    moving: bool


def encode_frame(frame: Frame) -> bytes:
    """The bytes on the wire for ``frame``, delimiter included."""
    body = bytes((frame.seq, frame.kind)) + frame.payload
    return cobs_encode(body + crc16(body).to_bytes(2, "big")) + b"\x00"


def decode_frame(raw: bytes) -> Frame:
    """Decode the bytes between two delimiters.

    Raises:
        FrameError: Bad COBS, fewer than 4 bytes, or a CRC mismatch.
    """
    try:
        body = cobs_decode(raw)
    except CobsError as e:
        raise FrameError(str(e)) from e
    if len(body) < 4:
        raise FrameError(f"frame of {len(body)} bytes is shorter than seq, kind and CRC (4)")
    if crc16(body[:-2]) != int.from_bytes(body[-2:], "big"):
        raise FrameError("CRC mismatch")
    return Frame(body[0], body[1], bytes(body[2:-2]))


class FrameReader:
    """Splits a byte stream into frames at 0x00 delimiters (incomplete tails are kept)."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[bytes]:
        """Add received bytes; return the complete raw frames (delimiters removed, empties skipped)."""
        self._buf += data
        *frames, rest = bytes(self._buf).split(b"\x00")
        self._buf = bytearray(rest[-MAX_FRAME:])
        return [f for f in frames if f]

    def clear(self) -> None:
        """Forget a partial frame (after a timeout)."""
        self._buf.clear()


def pack_positions(positions: np.ndarray) -> bytes:
    """``n u8 | n × i32`` for ``move_to``."""
    p = [int(v) for v in positions]
    return struct.pack(f"<B{len(p)}i", len(p), *p)


def unpack_positions(payload: bytes) -> np.ndarray:
    """Inverse of :func:`pack_positions`; raises ValueError on a length mismatch."""
    if not payload or len(payload) != 1 + 4 * payload[0]:
        raise ValueError(f"positions payload of {len(payload)} bytes does not match its count")
    return np.array(struct.unpack(f"<{payload[0]}i", payload[1:]), dtype=np.int64)


def pack_configure(motors: list[MotorSettings]) -> bytes:
    """``n u8 | n × (min i32, max i32, speed u32, accel u32, position i32)``."""
    out = bytes([len(motors)])
    for m in motors:
        out += _MOTOR.pack(m.min_steps, m.max_steps, m.max_speed, m.acceleration, m.position)
    return out


def unpack_configure(payload: bytes) -> list[MotorSettings]:
    """Inverse of :func:`pack_configure`; raises ValueError on a bad length or bad values."""
    if not payload or len(payload) != 1 + _MOTOR.size * payload[0]:
        raise ValueError(f"configure payload of {len(payload)} bytes does not match its count")
    return [
        MotorSettings(*_MOTOR.unpack_from(payload, 1 + _MOTOR.size * i)) for i in range(payload[0])
    ]


def pack_hello(hello: BoardHello) -> bytes:
    """``major u8 | minor u8 | n_motors u8``."""
    return bytes((*hello.firmware, hello.n_motors))


def unpack_hello(payload: bytes) -> BoardHello:
    """Inverse of :func:`pack_hello`; raises ValueError on a bad length."""
    if len(payload) != 3:
        raise ValueError(f"hello payload must be 3 bytes, got {len(payload)}")
    return BoardHello((payload[0], payload[1]), payload[2])


def pack_state(state: BoardState) -> bytes:
    """``flags u8 (bit 0: moving) | n u8 | n × i32``."""
    return bytes([1 if state.moving else 0]) + pack_positions(state.positions)


def unpack_state(payload: bytes) -> BoardState:
    """Inverse of :func:`pack_state`; raises ValueError on a bad length."""
    if len(payload) < 2:
        raise ValueError(f"state payload of {len(payload)} bytes is too short")
    return BoardState(unpack_positions(payload[1:]), bool(payload[0] & 1))
