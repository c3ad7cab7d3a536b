"""How the host reaches and drives the motor board: the ``[serial]`` table of ``params.toml``.

The motor limits are the robot's (they live with the rig's parameters) and are passed in; the
rest (protocol, port, timing, retries, motion settings) is the serial line's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.config.keys import choices, default, keys_of, tables_of
from pipeline.errors import ConfigError
from pipeline.rig.board._cube_firmware import CUBE_ACCEL, CUBE_BAUD, CUBE_SPEED, CUBE_VARIANTS

__all__ = ["BoardConfig", "PROTOCOLS", "PROTOCOL_BAUD", "BACKENDS", "SERIAL_KEYS", "SERIAL_TABLES"]

PROTOCOLS = choices("serial", "protocol")

PROTOCOL_BAUD = {"softik": 115200, "learning-cube": CUBE_BAUD}
"""Each protocol's firmware line speed [bit/s]: the baud when ``[serial]`` gives none."""
BACKENDS = choices("serial", "backend")
SERIAL_TABLES: dict[str, tuple[str, ...]] = {
    name: keys_of(f"serial.{name}") for name in tables_of("serial")
}
"""The backends' own sub-tables of ``[serial]`` and their keys: ``[serial.virtual]`` is the
emulated board's clock (:class:`~pipeline.rig.board.virtual.VirtualBoard`)."""


def _ints(name: str, value: Any, n: int) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim == 0:
        arr = np.full(n, arr)
    if arr.shape != (n,) or not np.all(np.isfinite(arr.astype(float))):
        raise ConfigError(
            f"[serial] {name} must be one number or {n} numbers (one per motor), got {value!r}"
        )
    arr = np.rint(arr.astype(float)).astype(np.int64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class BoardConfig:
    """Everything the host driver needs to talk to a motor board.

    Attributes:
        min_steps: Lower motor limits [steps], shape (P,).
        max_steps: Upper motor limits [steps], shape (P,).
        max_speed: Cruise speed per motor [steps/s], shape (P,). Required for softik; the
            learning-cube firmware fixes it at 300 (None takes that, any other value is refused).
        acceleration: Acceleration per motor [steps/s²], shape (P,). Required for softik; the
            learning-cube firmware fixes it at 150 (as ``max_speed``).
        protocol: ``"softik"`` (binary, COBS + CRC-16) or ``"learning-cube"`` (JSON objects).
        cube_firmware: Which original learning-cube sketch the board runs: ``"2M"`` (NUM_BOARDS
            from the configuration, at most 2 motors), ``"3M"`` or ``"3M_path"`` (3 motors;
            only ``3M_path`` takes paths). Ignored by softik.
        boot_wait: Pause after opening the port before the learning-cube handshake, while the
            board resets [s] (the original host's 2 s).
        backend: ``"virtual"`` (emulated board on a pseudo-terminal) or ``"port"`` (``port``).
        port: Device path of a real board, such as ``/dev/ttyACM0``.
        baud: Line speed [bit/s]; None takes the protocol's (:data:`PROTOCOL_BAUD`: 115200 for
            softik, 9600 for the learning-cube firmware).
        timeout: How long to wait for one reply before retrying [s].
        retries: Retries of one command after a timeout or a bad frame.
        ready_timeout: How long to wait for the board after opening the port (it resets) [s].
        move_timeout: How long a move may take before the board counts as dead [s].
        poll_interval: Pause between ``state`` polls while the motors move [s].
        extra_text: The backends' sub-tables of ``[serial]`` (:data:`SERIAL_TABLES`, such as
            ``[serial.virtual]``) as given, canonical JSON; :attr:`extra` is a fresh copy.
    """

    min_steps: np.ndarray
    max_steps: np.ndarray
    max_speed: np.ndarray | None = default("serial", "max_speed")
    acceleration: np.ndarray | None = default("serial", "acceleration")
    protocol: str = default("serial", "protocol")
    cube_firmware: str = default("serial", "cube_firmware")
    boot_wait: float = default("serial", "boot_wait")
    backend: str = default("serial", "backend")
    port: str = default("serial", "port")
    baud: int | None = default("serial", "baud")
    timeout: float = default("serial", "timeout")
    retries: int = default("serial", "retries")
    ready_timeout: float = default("serial", "ready_timeout")
    move_timeout: float = default("serial", "move_timeout")
    poll_interval: float = default("serial", "poll_interval")
    extra_text: str = field(default="{}", compare=False)

    def __post_init__(self) -> None:
        n = np.asarray(self.min_steps).size
        if self.protocol == "learning-cube":
            self._cube_motion(n)
        missing = [k for k in ("max_speed", "acceleration") if getattr(self, k) is None]
        if missing:
            raise ConfigError(f"[serial] is missing {missing} [steps/s, steps/s²]")
        for name in ("min_steps", "max_steps", "max_speed", "acceleration"):
            object.__setattr__(self, name, _ints(name, getattr(self, name), n))
        if (
            np.any(self.min_steps > self.max_steps)
            or np.any(self.min_steps > 0)
            or np.any(self.max_steps < 0)
        ):
            raise ConfigError(
                f"motor limits must satisfy min <= 0 <= max (the board starts at 0), got min {self.min_steps.tolist()} max {self.max_steps.tolist()}"
            )
        if np.any(self.max_speed <= 0) or np.any(self.acceleration <= 0):
            raise ConfigError(
                "[serial] max_speed and acceleration must be positive [steps/s, steps/s²]"
            )
        if self.protocol not in PROTOCOLS:
            raise ConfigError(
                f"[serial] protocol must be one of {list(PROTOCOLS)}, got {self.protocol!r}"
            )
        if self.baud is None:
            object.__setattr__(self, "baud", PROTOCOL_BAUD[self.protocol])
        if self.backend not in BACKENDS:
            raise ConfigError(
                f"[serial] backend must be one of {list(BACKENDS)}, got {self.backend!r}"
            )
        for name in ("timeout", "ready_timeout", "move_timeout", "poll_interval", "boot_wait"):
            if not getattr(self, name) > 0:
                raise ConfigError(
                    f"[serial] {name} must be positive [s], got {getattr(self, name)}"
                )
        if self.retries < 0 or self.baud <= 0:
            raise ConfigError(
                f"[serial] retries must be >= 0 and baud positive, got {self.retries}, {self.baud}"
            )

    def _cube_motion(self, n: int) -> None:
        """The learning-cube firmware's fixed motion, and the motors its variant drives."""
        if self.cube_firmware not in CUBE_VARIANTS:
            raise ConfigError(
                f"[serial] cube_firmware must be one of {list(CUBE_VARIANTS)}, got {self.cube_firmware!r}"
            )
        for name, fixed, unit in (
            ("max_speed", CUBE_SPEED, "steps/s"),
            ("acceleration", CUBE_ACCEL, "steps/s²"),
        ):
            value = getattr(self, name)
            if value is None:
                object.__setattr__(self, name, fixed)
            elif np.any(np.asarray(value) != fixed):
                raise ConfigError(
                    f"[serial] {name} {np.asarray(value).tolist()} is not the learning-cube firmware's {fixed} {unit} "
                    f"(fixed in its sketch, the host cannot change it); leave {name} out or set it to {fixed}"
                )
        most = 2 if self.cube_firmware == "2M" else 3
        least = 1 if self.cube_firmware == "2M" else 3
        if not least <= n <= most:
            need = "1 or 2" if self.cube_firmware == "2M" else "3"
            raise ConfigError(
                f"[serial] cube_firmware {self.cube_firmware!r} drives {need} motors, the rig has {n}; "
                "use '2M' for one or two motors and '3M' or '3M_path' for three"
            )

    @property
    def extra(self) -> dict[str, Any]:
        """A fresh copy of the backends' sub-tables of ``[serial]``, by name."""
        return json.loads(self.extra_text)

    @property
    def n_motors(self) -> int:
        """Number of motors P."""
        return int(self.min_steps.size)

    def check_limits(self, alpha: np.ndarray) -> np.ndarray:
        """Return ``alpha`` as whole steps, or raise if any lies outside the limits.

        Args:
            alpha: Motor positions [steps], shape (P,).

        Raises:
            MotorLimitError: Wrong length, not whole steps, or outside [min, max].
        """
        from pipeline.errors import MotorLimitError

        a = np.asarray(alpha, dtype=float)
        if a.shape != (self.n_motors,) or not np.all(np.isfinite(a)):
            raise MotorLimitError(
                f"a move needs {self.n_motors} finite motor positions [steps], got {np.asarray(alpha).tolist()}"
            )
        steps = np.rint(a).astype(np.int64)
        if np.any(np.abs(a - steps) > 1e-9):
            raise MotorLimitError(f"motor positions must be whole steps, got {a.tolist()}")
        bad = np.flatnonzero((steps < self.min_steps) | (steps > self.max_steps))
        if bad.size:
            i = int(bad[0])
            raise MotorLimitError(
                f"motor {i} position {int(steps[i])} is outside its limits [{int(self.min_steps[i])}, {int(self.max_steps[i])}] steps; nothing was sent"
            )
        return steps


SERIAL_KEYS = keys_of("serial")
"""The keys of ``[serial]`` (:mod:`pipeline.config.keys`): the fields of :class:`BoardConfig` but
the robot's motor limits (``[rig.motors]``) and the backends' sub-tables."""
