"""The motor-board firmware, emulated: motion shared by both protocols, and the softik protocol.

:class:`VirtualBoard` feeds these machines the bytes that arrive on its pseudo-terminal and
writes back what they emit (the learning-cube sketches are in :mod:`._cube_firmware`). Motion
follows :mod:`pipeline.rig.board.motion`. Positions are kept twice, as on real hardware: the firmware's step counter (what it reports) and where the motor
physically is (what drives the simulated finger); a reset zeroes the counter but leaves the
motor where it stood, until the host restores the counter with ``configure``.
"""

from __future__ import annotations

import threading

import numpy as np

from pipeline.rig.board import protocol as P
from pipeline.rig.board._cobs import cobs_decode
from pipeline.rig.board.motion import move_duration, positions_at

__all__ = ["Firmware", "SoftikFirmware", "FIRMWARE_VERSION", "SOFTIK_SPEED", "SOFTIK_ACCEL"]

FIRMWARE_VERSION = (1, 0)
BEACON_PERIOD = 0.25  # READY is repeated this often until the host's first valid frame [s]
SOFTIK_SPEED = 800  # the sketch's power-on cruise speed, DEFAULT_SPEED [steps/s]
SOFTIK_ACCEL = 4000  # and acceleration, DEFAULT_ACCEL [steps/s²]


class Firmware:
    """Motion state shared by both protocols; subclasses parse bytes and emit replies.

    Args:
        n_motors: Motors on the board.
        speed: Default cruise speed [steps/s], shape (P,).
        accel: Default acceleration [steps/s²], shape (P,).
        boot_delay: Simulated time from reset to ready [s].
    """

    def __init__(
        self, n_motors: int, speed: np.ndarray, accel: np.ndarray, boot_delay: float
    ) -> None:
        self.n = n_motors
        self.boot_delay = boot_delay
        self._lock = threading.Lock()
        self._speed = np.asarray(speed, float).copy()
        self._accel = np.asarray(accel, float).copy()
        self._offset = np.zeros(n_motors, dtype=np.int64)  # physical minus counter [steps]
        self._start = np.zeros(n_motors, dtype=np.int64)
        self._target = np.zeros(n_motors, dtype=np.int64)
        self._t0 = 0.0
        self._outbox: list[tuple[float, bytes]] = []
        self.moves = 0  # moves started since power-on (tests count them)

    def counter(self, now: float) -> np.ndarray:
        """The firmware's step counters at simulated time ``now`` [steps], shape (P,)."""
        return positions_at(now - self._t0, self._start, self._target, self._speed, self._accel)

    def moving(self, now: float) -> bool:
        """True until every motor has reached its target."""
        return now - self._t0 < move_duration(self._start, self._target, self._speed, self._accel)

    def physical_positions(self, now: float) -> np.ndarray:
        """Where the motors physically are [steps], shape (P,)."""
        with self._lock:
            return self.counter(now) + self._offset

    def start_move(self, target: np.ndarray, now: float) -> None:
        """Begin a move from the current positions to ``target`` [steps]."""
        self._start = self.counter(now)
        self._target = np.asarray(target, dtype=np.int64)
        self._t0 = now
        self.moves += 1

    def stop(self, now: float) -> None:
        """Stop where the motors are (abruptly: the emulation has no stopping ramp)."""
        here = self.counter(now)
        self._start = self._target = here
        self._t0 = now

    def reset(self, now: float) -> None:
        """Power-cycle: the counter restarts at 0, the motors stay where they are."""
        with self._lock:
            self._offset = self.counter(now) + self._offset
            self._start = self._target = np.zeros(self.n, dtype=np.int64)
            self._t0 = now
            self._outbox.clear()
            self._on_reset(now)

    def _on_reset(self, now: float) -> None:
        """Protocol-specific boot behaviour."""

    def _emit(self, data: bytes, at: float) -> None:
        self._outbox.append((at, data))

    def receive(self, data: bytes, now: float) -> None:
        """Handle bytes from the host."""
        with self._lock:
            self._receive(data, now)

    def _receive(self, data: bytes, now: float) -> None:
        raise NotImplementedError

    def due(self, now: float) -> list[bytes]:
        """Replies whose time has come, in order; each is one frame or line."""
        with self._lock:
            ready = [d for t, d in self._outbox if t <= now]
            self._outbox = [(t, d) for t, d in self._outbox if t > now]
            return ready

    def next_due(self) -> float | None:
        """Simulated time of the next pending reply, if any."""
        with self._lock:
            return min((t for t, _ in self._outbox), default=None)


class SoftikFirmware(Firmware):
    """The binary protocol of :mod:`pipeline.rig.board.protocol`, as ``firmware/softik_board.ino`` runs it."""

    def __init__(
        self, n_motors: int, speed: np.ndarray, accel: np.ndarray, boot_delay: float
    ) -> None:
        super().__init__(n_motors, speed, accel, boot_delay)
        self._reader = P.FrameReader()
        self._limits: tuple[np.ndarray, np.ndarray] | None = None
        self._last: tuple[int, bytes] | None = None  # (seq, encoded reply) of the last command
        self._on_reset(0.0)

    def _on_reset(self, now: float) -> None:
        self._reader.clear()
        self._limits = None
        self._last = None
        self._beacon: float | None = now + self.boot_delay  # next READY, until contacted

    def due(self, now: float) -> list[bytes]:
        """Replies whose time has come, preceded by the READY beacons due."""
        beacons = []
        with self._lock:
            while self._beacon is not None and self._beacon <= now:
                hello = P.pack_hello(P.BoardHello(FIRMWARE_VERSION, self.n))
                beacons.append(P.encode_frame(P.Frame(0, P.Kind.READY, hello)))
                self._beacon += BEACON_PERIOD
        return beacons + super().due(now)

    def next_due(self) -> float | None:
        """Simulated time of the next reply or beacon, if any."""
        nxt = super().next_due()
        beacon = self._beacon
        return beacon if nxt is None else (nxt if beacon is None else min(nxt, beacon))

    def _receive(self, data: bytes, now: float) -> None:
        for raw in self._reader.feed(data):
            try:
                frame = P.decode_frame(raw)
            except P.FrameError as e:
                code = P.ErrorCode.BAD_CRC if "CRC" in str(e) else P.ErrorCode.BAD_FRAME
                seq = cobs_decode(raw)[0] if code == P.ErrorCode.BAD_CRC else 0
                self._emit(P.encode_frame(P.Frame(seq, P.Kind.NACK, bytes([code]))), now)
                continue
            self._beacon = None  # contacted: stop announcing
            if self._last is not None and self._last[0] == frame.seq:
                self._emit(self._last[1], now)  # a retry: answer again, execute nothing
                continue
            reply = P.encode_frame(self._execute(frame, now))
            self._last = (frame.seq, reply)
            self._emit(reply, now)

    def _execute(self, frame: P.Frame, now: float) -> P.Frame:
        def nack(code: P.ErrorCode) -> P.Frame:
            return P.Frame(frame.seq, P.Kind.NACK, bytes([code]))

        ack = P.Frame(frame.seq, P.Kind.ACK)
        kind, payload = frame.kind, frame.payload
        if kind == P.Kind.HELLO:
            return P.Frame(
                frame.seq, P.Kind.ACK, P.pack_hello(P.BoardHello(FIRMWARE_VERSION, self.n))
            )
        if kind == P.Kind.STATE:
            state = P.BoardState(self.counter(now), self.moving(now))
            return P.Frame(frame.seq, P.Kind.ACK, P.pack_state(state))
        if kind == P.Kind.STOP:
            self.stop(now)
            return ack
        if kind == P.Kind.CONFIGURE:
            try:
                motors = P.unpack_configure(payload)
            except ValueError:
                return nack(P.ErrorCode.BAD_LENGTH)
            if len(motors) != self.n:
                return nack(P.ErrorCode.BAD_LENGTH)
            if self.moving(now):
                return nack(P.ErrorCode.BUSY)
            here = self.counter(now)
            self._offset = here + self._offset - np.array([m.position for m in motors])
            self._start = self._target = np.array([m.position for m in motors], dtype=np.int64)
            self._speed = np.array([m.max_speed for m in motors], float)
            self._accel = np.array([m.acceleration for m in motors], float)
            self._limits = (
                np.array([m.min_steps for m in motors]),
                np.array([m.max_steps for m in motors]),
            )
            return ack
        if kind == P.Kind.MOVE_TO:
            try:
                target = P.unpack_positions(payload)
            except ValueError:
                return nack(P.ErrorCode.BAD_LENGTH)
            if target.size != self.n:
                return nack(P.ErrorCode.BAD_LENGTH)
            if self._limits is None:
                return nack(P.ErrorCode.NOT_CONFIGURED)
            if np.any(target < self._limits[0]) or np.any(target > self._limits[1]):
                return nack(P.ErrorCode.OUT_OF_LIMITS)
            self.start_move(target, now)
            return ack
        return nack(P.ErrorCode.UNKNOWN_COMMAND)
