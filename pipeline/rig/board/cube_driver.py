"""Host driver for boards running the original learning-cube firmware (ArduinoJson at 9600 baud).

It speaks as the original host (``MotorControl`` in ``erleben/pySoRo``) does, and no further:
after opening the port it waits ``boot_wait`` (the board resets on open), sends the byte ``5``
once and reads ``Connected!``; if that does not come it re-opens the port, which resets the
board, rather than sending a second ``5`` (which the sketch would parse as its configuration).
It writes each JSON object with no line end (a byte after the closing brace would start the
sketch's next parse, which fails with a spurious ``0`` when the next command comes late), and
drains stale input before each command. The firmware fixes speed and acceleration (300 steps/s,
150 steps/s²), so a move's reply is awaited for the move's length at those speeds
(:func:`reply_timeout`). Variants and bytes: ``docs/serial-protocol.md``.
"""

from __future__ import annotations

import json
import time

import numpy as np

from pipeline.errors import BoardTimeoutError, ConfigError, ProtocolError, SerialError
from pipeline.rig.board._arduinojson import TIMEOUT as STREAM_TIMEOUT
from pipeline.rig.board._link import Link
from pipeline.rig.board.config import BoardConfig
from pipeline.rig.board.motion import move_duration
from pipeline.rig.board.protocol import BoardHello

__all__ = ["CubeBoard", "HANDSHAKE", "CONNECTED", "RECEIVED", "reply_timeout"]

HANDSHAKE = b"5"
CONNECTED = "Connected!"
RECEIVED = "Received!"


def reply_timeout(config: BoardConfig, moves: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """How long to wait for the ``1`` after ``moves`` (start, target) pairs [s].

    The moves' length at the firmware's speed and acceleration, a quarter more for the L6470's
    rounding of both, and the reply timeout plus one stream timeout for parsing and the line.
    """
    busy = sum(move_duration(a, b, config.max_speed, config.acceleration) for a, b in moves)
    return 1.25 * busy + config.timeout + STREAM_TIMEOUT


class CubeBoard:
    """A motor board running a learning-cube sketch (``[serial] cube_firmware``) over ``link``."""

    def __init__(self, config: BoardConfig, link: Link) -> None:
        self.config = config
        self.link = link
        self.info: BoardHello | None = None
        self.retried = 0
        self.resets = 0
        self._buf = bytearray()
        self._positions = np.zeros(config.n_motors, dtype=np.int64)
        self._zero = np.zeros(config.n_motors, dtype=np.int64)  # board position of our 0 [steps]

    def _line(self, deadline: float) -> str | None:
        """The next non-empty line before ``deadline``, without its line end; None on timeout."""
        while True:
            if b"\n" in self._buf:
                raw, _, rest = bytes(self._buf).partition(b"\n")
                self._buf = bytearray(rest)
                line = raw.decode("ascii", errors="replace").strip()
                if line:
                    return line
                continue
            data = self.link.read(deadline)
            if not data:
                return None
            self._buf += data

    def _send(self, payload: bytes) -> None:
        """Drain stale input, then write ``payload`` as it is (no line end)."""
        self.link.discard_input()
        self._buf.clear()
        self.link.write(payload)

    def connect(self) -> BoardHello:
        """Handshake, send ``num_boards``, and check the sanity line.

        Raises:
            BoardTimeoutError: No ``Connected!`` after two opens of the port.
            ProtocolError: An answer that is not the one the firmware gives.
            SerialError: The sanity line is ``0``: a driver's configuration failed.
        """
        c = self.config
        for attempt in range(2):
            if attempt:
                self.link.reopen()  # resets the board; a second '5' would be read as the config
                self.resets += 1
            time.sleep(c.boot_wait)
            self._send(HANDSHAKE)
            line = self._line(time.monotonic() + c.ready_timeout)
            if line == CONNECTED:
                break
            if line is not None:
                raise ProtocolError(
                    f"learning-cube board on {self.link.path} answered {line!r} to the handshake b'5', expected {CONNECTED!r}"
                )
        else:
            raise BoardTimeoutError(
                f"learning-cube board on {self.link.path} did not answer the handshake b'5' within {c.ready_timeout} s, "
                f"twice (the port was re-opened once); check the port, the baud rate ({c.baud}) and the firmware"
            )
        config = json.dumps({"num_boards": c.n_motors}).encode()
        self._send(config)
        deadline = time.monotonic() + c.ready_timeout
        if (line := self._line(deadline)) != RECEIVED:
            raise ProtocolError(
                f"learning-cube board answered {line!r} to {config.decode()!r}, expected {RECEIVED!r}"
            )
        sanity = self._line(deadline)
        if sanity == "0":
            raise SerialError(
                f"learning-cube board reports that configuring {c.n_motors} motor boards failed (sanity line 0); "
                "check the drivers' wiring and power"
            )
        if sanity != "1":
            raise ProtocolError(
                f"learning-cube board sent {sanity!r} after {RECEIVED!r}, expected the sanity line '1' or '0'"
            )
        self.info = BoardHello((0, 0), c.n_motors)
        return self.info

    def move_to(self, alpha: np.ndarray) -> None:
        """Move to absolute positions and wait until the board reports arrival.

        Args:
            alpha: Target motor positions [steps], shape (P,).

        Raises:
            MotorLimitError: A position is outside the limits (nothing was sent).
            BoardTimeoutError: No answer within the move's time (:func:`reply_timeout`).
            ProtocolError: The board kept answering ``0`` (could not parse), or something else.
        """
        steps = self.config.check_limits(alpha)
        self._command({"position": [int(v) for v in steps + self._zero]}, [steps])

    def move_path(self, waypoints: np.ndarray) -> None:
        """Visit waypoints in turn, stopping at each, in one command (``3M_path`` only).

        Args:
            waypoints: Motor positions [steps], shape (K, P).

        Raises:
            ConfigError: The board's firmware is not ``3M_path`` (nothing was sent).
            MotorLimitError: A waypoint is outside the limits (nothing was sent).
        """
        variant = self.config.cube_firmware
        if variant != "3M_path":
            raise ConfigError(
                f'move_path needs the learning-cube firmware 3M_path ([serial] cube_firmware = "3M_path"); '
                f"{variant} has no path command and would drive every motor to 0"
            )
        steps = [self.config.check_limits(w) for w in np.atleast_2d(waypoints)]
        self._command({"path": [[int(v) for v in s + self._zero] for s in steps]}, steps)

    def _command(self, message: dict, targets: list[np.ndarray]) -> None:
        """Send a move and wait for its ``1``; re-send after a ``0`` (nothing was executed)."""
        wire = json.dumps(message).encode()
        starts = [self._positions, *targets[:-1]]
        wait = reply_timeout(self.config, list(zip(starts, targets, strict=True)))
        for attempt in range(self.config.retries + 1):
            if attempt:
                self.retried += 1
            self._send(wire)
            line = self._line(time.monotonic() + wait)
            if line == "1":
                self._positions = targets[-1]
                return
            if line is None:
                raise BoardTimeoutError(
                    f"learning-cube board on {self.link.path} sent no answer to {wire.decode()!r} within {wait:.1f} s "
                    f"(the move takes {(wait - self.config.timeout - STREAM_TIMEOUT) / 1.25:.1f} s at 300 steps/s, 150 steps/s²); "
                    "check the board's power and the cable"
                )
            if line != "0":
                raise ProtocolError(
                    f"learning-cube board answered {line!r} to {wire.decode()!r}, expected '1' (arrived) or '0' (could not parse)"
                )
            self._quiet()  # a damaged command fails in pieces: let every piece's 0 arrive
        raise ProtocolError(
            f"learning-cube board answered '0' (could not parse) to {wire.decode()!r}, {self.config.retries + 1} times"
        )

    def _quiet(self) -> None:
        """Read and drop input until the line has been silent for ``timeout``."""
        while self.link.read(time.monotonic() + self.config.timeout):
            pass
        self._buf.clear()

    def wait_settled(self) -> np.ndarray:
        """The positions reached by the last move [steps], shape (P,) (``move_to`` already waited)."""
        return self._positions.copy()

    def set_zero(self) -> None:
        """Make the motors' current positions read 0 (homing); nothing moves.

        The learning-cube protocol has no command to set the board's counters, so the host
        keeps the offset and adds it to every position it sends, as the seed system's host did.
        """
        self._zero = self._zero + self._positions
        self._positions = np.zeros_like(self._positions)

    def stop(self) -> None:
        """The learning-cube protocol has no stop command; moves end on arrival."""

    def close(self) -> None:
        """Close the serial port."""
        self.link.close()
