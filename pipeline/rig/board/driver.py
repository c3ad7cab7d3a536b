"""Host driver for boards running the softik binary protocol (``firmware/softik_board.ino``).

Every command waits ``timeout`` for its reply and is retried with the same sequence number up
to ``retries`` times after a timeout or a corrupted frame; the board answers a repeated number
from its cache, so a retried ``move_to`` is never executed twice. Positions are checked against
the limits before anything is sent. If the board resets (it announces ``READY``) while the
motors are known to stand still, the driver restores its configuration and step counters and
carries on; a reset during a move loses the stepper positions and is an error. After a reset
the board repeats ``READY`` until it receives a valid frame (so a host that opens the port late
still sees it); until the first ACK the driver takes further ``READY`` frames for those beacons.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from pipeline.errors import BoardTimeoutError, MotorLimitError, ProtocolError, SerialError
from pipeline.rig.board import protocol as P
from pipeline.rig.board._link import Link
from pipeline.rig.board.config import BoardConfig

__all__ = ["SoftikBoard"]

_RETRY_CODES = (P.ErrorCode.BAD_CRC, P.ErrorCode.BAD_FRAME)


class _BoardReset(Exception):
    """Internal: the board announced a reset (or forgot its configuration)."""


class SoftikBoard:
    """A motor board speaking the softik protocol over ``link``.

    Attributes:
        info: The board's ``hello`` (firmware version, motors), set by :meth:`connect`.
        retried: Commands re-sent after a timeout or a bad frame (a health figure).
        resets: Board resets survived.
        bad_frames: Damaged frames received and dropped.
    """

    def __init__(self, config: BoardConfig, link: Link) -> None:
        self.config = config
        self.link = link
        self.info: P.BoardHello | None = None
        self.retried = 0
        self.resets = 0
        self._reader = P.FrameReader()
        self._queue: deque[bytes] = deque()
        self.bad_frames = 0
        self._seq = 0
        self._known = np.zeros(config.n_motors, dtype=np.int64)  # last settled positions [steps]
        self._moving = False
        self._target = self._known
        self._booting = True  # READY frames are boot beacons until the first ACK

    def connect(self) -> P.BoardHello:
        """Wait for the board to boot, check it, and configure limits, speed and acceleration.

        Raises:
            BoardTimeoutError: No answer within ``ready_timeout`` and the retries.
            ProtocolError: The board has a different number of motors.
        """
        deadline = time.monotonic() + self.config.ready_timeout
        while (frame := self._read_frame(deadline)) is not None and frame.kind != P.Kind.READY:
            pass  # noise before the boot banner
        hello = P.unpack_hello(self._call(P.Kind.HELLO))
        if hello.n_motors != self.config.n_motors:
            raise ProtocolError(
                f"board on {self.link.path} has {hello.n_motors} motors, the rig needs {self.config.n_motors}; check the firmware's NUM_MOTORS"
            )
        self.info = hello
        self._known = self.state().positions
        self._configure()
        return hello

    def _configure(self) -> None:
        c = self.config
        motors = [
            P.MotorSettings(
                int(c.min_steps[i]),
                int(c.max_steps[i]),
                int(c.max_speed[i]),
                int(c.acceleration[i]),
                int(self._known[i]),
            )
            for i in range(c.n_motors)
        ]
        self._call(P.Kind.CONFIGURE, P.pack_configure(motors))

    def move_to(self, alpha: np.ndarray) -> None:
        """Start a move to absolute positions; returns once the board accepted it.

        Args:
            alpha: Target motor positions [steps], shape (P,).

        Raises:
            MotorLimitError: A position is outside the limits (nothing was sent).
        """
        steps = self.config.check_limits(alpha)
        self._moving = True
        self._call(P.Kind.MOVE_TO, P.pack_positions(steps))
        self._target = steps

    def set_zero(self) -> None:
        """Make the motors' current positions read 0 (homing); nothing moves.

        ``configure`` sets the board's counters to its ``position`` fields
        (docs/serial-protocol.md; the sketch sets each axis's ``pos`` from it), so
        this re-sends the configuration with every position 0.
        """
        self._known = np.zeros(self.config.n_motors, dtype=np.int64)
        self._target = self._known
        self._configure()

    def state(self) -> P.BoardState:
        """Current positions [steps] and whether the motors are moving."""
        return P.unpack_state(self._call(P.Kind.STATE))

    def wait_settled(self) -> np.ndarray:
        """Poll until every motor stands still; returns the positions [steps], shape (P,).

        Raises:
            BoardTimeoutError: Still moving after ``move_timeout``, or the board stopped answering.
            ProtocolError: The motors stopped somewhere other than the target.
        """
        deadline = time.monotonic() + self.config.move_timeout
        while True:
            st = self.state()
            if not st.moving:
                break
            if time.monotonic() > deadline:
                raise BoardTimeoutError(
                    f"motors still moving after {self.config.move_timeout} s; raise [serial] move_timeout or check the drivers"
                )
            time.sleep(self.config.poll_interval)
        if self._moving and not np.array_equal(st.positions, self._target):
            raise ProtocolError(
                f"motors settled at {st.positions.tolist()}, commanded {self._target.tolist()} (a stalled motor?)"
            )
        self._moving = False
        self._known = st.positions
        return st.positions

    def stop(self) -> None:
        """Stop every motor where it is."""
        self._call(P.Kind.STOP)

    def close(self) -> None:
        """Close the serial port."""
        self.link.close()

    def _call(self, kind: P.Kind, payload: bytes = b"") -> bytes:
        """Send a command and return its ACK payload, recovering from a reset when that is safe."""
        for _ in range(3):
            try:
                return self._transact(kind, payload)
            except _BoardReset:
                if self._moving:
                    raise SerialError(
                        f"motor board on {self.link.path} reset during a move: the stepper positions are lost; "
                        "home the motors to 0 and run the same command again (the recording resumes)"
                    ) from None
                self.resets += 1
                self._booting = True
                if kind != P.Kind.CONFIGURE:
                    self._configure()  # restore limits and counters, then send the command again
        raise SerialError(
            f"motor board on {self.link.path} keeps resetting; check its power supply"
        )

    def _transact(self, kind: P.Kind, payload: bytes) -> bytes:
        self._seq = (self._seq + 1) % 256
        seq, wire = self._seq, P.encode_frame(P.Frame(self._seq, kind, payload))
        attempts = self.config.retries + 1
        for attempt in range(attempts):
            if attempt:
                self.retried += 1
            self.link.write(wire)
            deadline = time.monotonic() + self.config.timeout
            while (frame := self._read_frame(deadline)) is not None:
                if frame.kind == P.Kind.READY:
                    if self._booting:
                        continue  # the board announces itself until it hears from us
                    raise _BoardReset
                if frame.seq != seq:
                    continue  # a late reply to an earlier attempt or command
                if frame.kind == P.Kind.ACK:
                    self._booting = False
                    return frame.payload
                code = frame.payload[0] if frame.kind == P.Kind.NACK and frame.payload else -1
                if code in _RETRY_CODES:
                    break  # the board saw a damaged frame and executed nothing: send again
                if code == P.ErrorCode.NOT_CONFIGURED:
                    raise _BoardReset
                if code == P.ErrorCode.OUT_OF_LIMITS:
                    raise MotorLimitError(
                        f"board refused positions outside its limits: {payload[1:].hex()}; check [serial] limits"
                    )
                name = (
                    P.ErrorCode(code).name
                    if code in set(P.ErrorCode)
                    else f"kind 0x{frame.kind:02x} code {code}"
                )
                raise ProtocolError(f"board refused {kind.name}: {name}")
        raise BoardTimeoutError(
            f"motor board on {self.link.path} did not answer {kind.name} ({attempts} attempts, {self.config.timeout} s each); "
            "check the cable, the port and the board's power"
        )

    def _read_frame(self, deadline: float) -> P.Frame | None:
        """The next valid frame before ``deadline``, skipping damaged ones; None on timeout."""
        while True:
            while self._queue:
                try:
                    return P.decode_frame(self._queue.popleft())
                except P.FrameError:
                    self.bad_frames += 1
            data = self.link.read(deadline)
            if not data:
                return None
            self._queue.extend(self._reader.feed(data))
