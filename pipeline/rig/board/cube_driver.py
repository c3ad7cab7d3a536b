"""Host driver for boards running the original learning-cube firmware (JSON lines, 9600 baud).

The exchange, as that firmware implements it:

1. host ``5``, board ``Connected!\\r\\n`` (the host repeats ``5`` until the board, which resets
   when the port opens, has booted);
2. host ``{"num_boards": N}\\n``, board ``Received!\\r\\n`` then a sanity line, ``0\\r\\n`` when
   the motor configuration failed;
3. host ``{"position": [p1, ..., pN]}\\n``, board ``1\\r\\n`` once every motor has arrived, or
   ``0\\r\\n`` when it could not parse the line.

The protocol has no sequence numbers and no checksum, so a move is re-sent only after a ``0``
(the board executed nothing); a missing ``1`` is a :class:`BoardTimeoutError`, never a resend.
"""

from __future__ import annotations

import json
import time

import numpy as np

from pipeline.errors import BoardTimeoutError, ProtocolError, SerialError
from pipeline.rig.board._link import Link
from pipeline.rig.board.config import BoardConfig
from pipeline.rig.board.protocol import BoardHello

__all__ = ["CubeBoard", "HANDSHAKE", "CONNECTED", "RECEIVED"]

HANDSHAKE = b"5"
CONNECTED = "Connected!"
RECEIVED = "Received!"


class CubeBoard:
    """A motor board speaking the learning-cube JSON protocol over ``link``."""

    def __init__(self, config: BoardConfig, link: Link) -> None:
        self.config = config
        self.link = link
        self.info: BoardHello | None = None
        self.retried = 0
        self.resets = 0
        self._buf = bytearray()
        self._positions = np.zeros(config.n_motors, dtype=np.int64)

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

    def connect(self) -> BoardHello:
        """Handshake and configure ``P`` boards.

        Raises:
            BoardTimeoutError: No ``Connected!`` within ``ready_timeout``.
            SerialError: The board answered ``0``: its motor configuration failed.
        """
        deadline = time.monotonic() + self.config.ready_timeout
        while True:
            if time.monotonic() > deadline:
                raise BoardTimeoutError(
                    f"learning-cube board on {self.link.path} did not answer the '5' handshake within "
                    f"{self.config.ready_timeout} s; check the port, the baud rate (9600) and the firmware"
                )
            self.link.write(HANDSHAKE)
            line = self._line(min(deadline, time.monotonic() + self.config.timeout))
            if line == CONNECTED:
                break
        n = self.config.n_motors
        self.link.write(json.dumps({"num_boards": n}).encode() + b"\n")
        deadline = time.monotonic() + self.config.ready_timeout
        if (line := self._line(deadline)) != RECEIVED:
            raise ProtocolError(
                f"learning-cube board answered {line!r} to num_boards, expected {RECEIVED!r}"
            )
        sanity = self._line(deadline)
        if sanity is None:
            raise BoardTimeoutError(
                f"learning-cube board on {self.link.path} sent no sanity line after {RECEIVED!r}"
            )
        if sanity == "0":
            raise SerialError(
                f"learning-cube board reports that configuring {n} motor boards failed (sanity line 0); check the drivers' wiring and power"
            )
        self.info = BoardHello((0, 0), n)
        return self.info

    def move_to(self, alpha: np.ndarray) -> None:
        """Move to absolute positions and wait until the board reports arrival.

        Args:
            alpha: Target motor positions [steps], shape (P,).

        Raises:
            MotorLimitError: A position is outside the limits (nothing was sent).
            BoardTimeoutError: No ``1`` within ``move_timeout``.
            ProtocolError: The board kept answering ``0`` (could not parse), or something else.
        """
        steps = self.config.check_limits(alpha)
        line_out = json.dumps({"position": [int(v) for v in steps]}).encode() + b"\n"
        for attempt in range(self.config.retries + 1):
            if attempt:
                self.retried += 1
            self.link.write(line_out)
            line = self._line(time.monotonic() + self.config.move_timeout)
            if line == "1":
                self._positions = steps
                return
            if line is None:
                raise BoardTimeoutError(
                    f"learning-cube board on {self.link.path} did not report arrival within {self.config.move_timeout} s; "
                    "check the board and raise [serial] move_timeout for long moves"
                )
            if line != "0":
                raise ProtocolError(
                    f"learning-cube board answered {line!r} to a position, expected '1' or '0'"
                )
        raise ProtocolError(
            f"learning-cube board could not parse {line_out!r} ({self.config.retries + 1} attempts)"
        )

    def wait_settled(self) -> np.ndarray:
        """The positions reached by the last move [steps], shape (P,) (``move_to`` already waited)."""
        return self._positions.copy()

    def stop(self) -> None:
        """The learning-cube protocol has no stop command; moves end on arrival."""

    def close(self) -> None:
        """Close the serial port."""
        self.link.close()
