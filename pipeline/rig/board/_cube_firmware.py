"""The original learning-cube firmware, emulated: the three Redboard sketches of ``erleben/pySoRo``.

``RedboardProgram2M``, ``RedboardProgram3M`` and ``RedboardProgram3M_path`` (SparkFun
Redboard, ATmega328P, L6470 AutoDriver boards on SPI) run one blocking program: wait for a
byte, read it, answer ``Connected!``; parse the configuration with ArduinoJson, answer
``Received!`` or ``Could not read json!``; configure the drivers and answer the sanity line
(``1``, or ``0`` when a driver's CONFIG register is not 11912); then loop: wait for a byte,
parse one value, move, answer. :class:`CubeFirmware` runs that program as a generator on the
virtual board's simulated clock, reading bytes through :mod:`._arduinojson` with the stream's
1 s per-byte timeout, so it consumes, waits and answers as the sketch does.

Variants (:data:`CUBE_VARIANTS`):

- ``2M`` sets NUM_BOARDS from the configuration's ``num_boards`` (0 when missing) and parses
  each command with ``parse`` into a 100-byte buffer; any object answers ``1`` after driving
  motor ``bd`` to ``root["position"][bd]`` (0 when missing), anything else ``0``.
- ``3M`` is the same with NUM_BOARDS fixed at 3 (``num_boards`` is ignored).
- ``3M_path`` (NUM_BOARDS 3) parses with ``parseObject`` into a 15000-byte buffer, moves on
  ``position``, visits each waypoint of ``path`` in turn (one ``1`` at the end), and answers
  ``0`` to an object with neither key.

Emulated, not modelled: the line's byte time (bytes arrive together), the time the sketch
spends printing and configuring the drivers (a few ms), and the L6470's register rounding of
speed and acceleration. Motors beyond the virtual board's ``n_motors`` count as absent
drivers: their CONFIG reads wrong (sanity ``0``) and they do not move. Bytes that arrive while
the board boots are lost (the bootloader has the line); the serial receive buffer holds 63
bytes (``SERIAL_RX_BUFFER_SIZE`` 64 less one), and bytes beyond it are dropped, as
``HardwareSerial::_rx_complete_irq`` does while the sketch waits for a move.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Generator
from typing import Any

import numpy as np

from pipeline.rig.board._arduinojson import JsonBuffer, as_int, parse, parse_object
from pipeline.rig.board._firmware import Firmware
from pipeline.rig.board.motion import move_duration

__all__ = ["CubeFirmware", "CUBE_VARIANTS", "CUBE_SPEED", "CUBE_ACCEL", "CUBE_BAUD"]

CUBE_VARIANTS = ("2M", "3M", "3M_path")
CUBE_SPEED = 300  # setMaxSpeed(300) in dSPINConfig [steps/s]
CUBE_ACCEL = 150  # setAcc(150), setDec(150) [steps/s²]
CUBE_BAUD = 9600  # Serial.begin(9600)
RX_BUFFER = 63  # bytes HardwareSerial holds unread
CONFIG_OK = 11912  # the L6470 CONFIG register the sanity check expects
_CAPACITY = {"2M": 100, "3M": 100, "3M_path": 15000}  # StaticJsonBuffer<N> in loop()
_CONFIG_CAPACITY = 100  # StaticJsonBuffer<100> in establishConnection()
_FIXED_BOARDS = {"3M": 3, "3M_path": 3}  # #define NUM_BOARDS 3

_AVAILABLE = "available"  # while (Serial.available() == 0) {}
Program = Generator[Any, int, None]


def _entry(array: Any, i: int) -> Any:
    """``array[i]`` as ArduinoJson reads it: None when not an array or past its end."""
    return array[i] if isinstance(array, list) and i < len(array) else None


class CubeFirmware(Firmware):
    """A learning-cube sketch (:data:`CUBE_VARIANTS`) on the virtual board's simulated clock.

    Args:
        n_motors: L6470 boards present on the virtual board.
        speed: Cruise speed [steps/s], shape (P,) (the sketch's 300).
        accel: Acceleration and deceleration [steps/s²], shape (P,) (the sketch's 150).
        boot_delay: Simulated time from reset to ``Serial.begin`` [s].
        variant: Which sketch: ``"2M"``, ``"3M"`` or ``"3M_path"``.
    """

    def __init__(
        self,
        n_motors: int,
        speed: np.ndarray,
        accel: np.ndarray,
        boot_delay: float,
        variant: str = "2M",
    ) -> None:
        if variant not in CUBE_VARIANTS:
            raise ValueError(f"cube firmware must be one of {list(CUBE_VARIANTS)}, got {variant!r}")
        super().__init__(n_motors, speed, accel, boot_delay)
        self.variant = variant
        self.received = bytearray()  # every byte the sketch has read (tests count them)
        self._on_reset(0.0)

    def _on_reset(self, now: float) -> None:
        self._clock = now + self.boot_delay  # where the program is in simulated time [s]
        self._rx: deque[tuple[float, int]] = deque()  # (arrival [s], byte) not yet read
        self._boards = _FIXED_BOARDS.get(self.variant, 0)
        self._program = self._run()
        self._request = next(self._program)

    # -- the sketch --------------------------------------------------------------------------

    def _say(self, text: str) -> None:
        self._emit(text.encode() + b"\r\n", self._clock)  # Serial.println

    def _run(self) -> Program:
        yield _AVAILABLE  # establishConnection(): any byte
        yield 1.0  # Serial.read()
        self._say("Connected!")
        yield _AVAILABLE
        root = yield from parse(JsonBuffer(_CONFIG_CAPACITY))
        if isinstance(root, dict):
            if self.variant == "2M":
                self._boards = as_int(root.get("num_boards"))
            self._say("Received!")
        else:
            self._say("Could not read json!")
        # dSPINConfig() reads each board's CONFIG; sanityCheck() compares it with 11912
        config = [CONFIG_OK if bd < self.n else 0 for bd in range(self._boards)]
        self._say("1" if all(c == CONFIG_OK for c in config) else "0")
        while True:  # loop()
            yield _AVAILABLE
            buf = JsonBuffer(_CAPACITY[self.variant])
            if self.variant == "3M_path":
                root = yield from parse_object(buf)
            else:
                root = yield from parse(buf)
            if not isinstance(root, dict):
                self._say("0")
            elif self.variant != "3M_path" or "position" in root:
                yield from self._go(root.get("position"))
                self._say("1")
            elif "path" in root:
                path = root["path"]
                size = len(path) if isinstance(path, list | dict) else 0  # .size()
                for i in range(size):
                    yield from self._go(_entry(path, i))
                self._say("1")
            else:
                self._say("0")

    def _go(self, position: Any) -> Program:
        """goTo(root[...][bd]) on every board, then wait while any is busy."""
        target = self.counter(self._clock)
        for bd in range(min(self._boards, self.n)):
            target[bd] = as_int(_entry(position, bd))
        self.start_move(target, self._clock)
        yield ("sleep", move_duration(self._start, self._target, self._speed, self._accel))

    # -- the clock ---------------------------------------------------------------------------

    def _advance(self, now: float) -> None:
        """Run the program up to simulated time ``now``, as far as its input allows."""
        while True:
            req = self._request
            if req == _AVAILABLE:
                if not self._rx:
                    return
                self._clock = max(self._clock, self._rx[0][0])
                reply = None
            elif isinstance(req, tuple):  # ("sleep", seconds)
                if self._clock + req[1] > now:
                    return
                self._clock += req[1]
                reply = None
            else:  # a timed read: Stream::timedRead with timeout req [s]
                if self._rx and self._rx[0][0] < self._clock + req:
                    arrival, reply = self._rx.popleft()
                    self._clock = max(self._clock, arrival)
                    self.received.append(reply)
                elif self._clock + req <= now:
                    self._clock += req
                    reply = -1
                else:
                    return
            self._request = self._program.send(reply)

    def _wake(self) -> float | None:
        """When the program next moves on without new input (a timeout or a move's end)."""
        req = self._request
        if req == _AVAILABLE:
            return None
        if isinstance(req, tuple):
            return self._clock + req[1]
        return None if self._rx else self._clock + req

    def _receive(self, data: bytes, now: float) -> None:
        self._advance(now)
        if now < self._clock:
            return  # still booting: the bootloader has the line
        for (
            byte
        ) in data:  # one by one: a parse takes each byte as it comes, a move lets them pile up
            if len(self._rx) < RX_BUFFER:
                self._rx.append((now, byte))
            self._advance(now)

    def due(self, now: float) -> list[bytes]:
        """Replies whose time has come, after running the program up to ``now``."""
        with self._lock:
            self._advance(now)
        return super().due(now)

    def next_due(self) -> float | None:
        """The next reply or program wake-up, if any."""
        with self._lock:
            wake = self._wake()
        nxt = super().next_due()
        return wake if nxt is None else (nxt if wake is None else min(nxt, wake))

    def physical_positions(self, now: float) -> np.ndarray:
        """Where the motors physically are [steps], shape (P,), waypoints of a path included."""
        with self._lock:
            self._advance(now)
        return super().physical_positions(now)
