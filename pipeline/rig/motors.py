"""The stepper motors of the learning cube: integer step commands, limits, and tendon pull.

Each motor winds its tendon on a pulley. One full turn takes ``steps_per_rev × microsteps``
commanded steps and winds in ``2π × pulley_radius`` of tendon, so a command of α steps pulls
the tendon in by δ = 2π r α / (steps_per_rev · microsteps) from its home position (α = 0, tendon
just taut on the stress-free finger); a negative command pays the tendon out. Limits are
absolute positions in steps, checked before anything moves, as the firmware would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import ConfigError, MotorLimitError

__all__ = ["MotorSpec"]


@dataclass(frozen=True)
class MotorSpec:
    """The P tendon motors.

    Attributes:
        steps_per_rev: Full steps per revolution of the stepper (200 for a 1.8° motor).
        microsteps: Microsteps per full step set on the driver; α counts microsteps.
        pulley_radius: Radius of the tendon pulley [m].
        min_steps: Lowest allowed position of each motor [steps], shape (P,).
        max_steps: Highest allowed position of each motor [steps], shape (P,).
    """

    steps_per_rev: int
    microsteps: int
    pulley_radius: float
    min_steps: tuple[int, ...]
    max_steps: tuple[int, ...]

    def __post_init__(self) -> None:
        if self.steps_per_rev <= 0 or self.microsteps <= 0 or not self.pulley_radius > 0:
            raise ConfigError(
                f"[rig.motors] steps_per_rev, microsteps and pulley_radius must be positive; got "
                f"{self.steps_per_rev}, {self.microsteps}, {self.pulley_radius}"
            )
        lo, hi = tuple(int(v) for v in self.min_steps), tuple(int(v) for v in self.max_steps)
        if len(lo) != len(hi) or not lo or any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise ConfigError(
                f"[rig.motors] min_steps and max_steps need one value per motor with min < max; got {lo}, {hi}"
            )
        object.__setattr__(self, "min_steps", lo)
        object.__setattr__(self, "max_steps", hi)

    @property
    def count(self) -> int:
        """Number of motors P."""
        return len(self.min_steps)

    @property
    def metres_per_step(self) -> float:
        """Tendon length wound in per step [m]."""
        return 2.0 * np.pi * self.pulley_radius / (self.steps_per_rev * self.microsteps)

    def check(self, alpha: object) -> np.ndarray:
        """Validate a motor command and return it as integers.

        Args:
            alpha: Motor positions [steps], shape (P,).

        Returns:
            The positions as an int64 array, shape (P,).

        Raises:
            ConfigError: Wrong number of values, or values that are not whole steps.
            MotorLimitError: A position outside [min_steps, max_steps].
        """
        arr = np.asarray(alpha, dtype=float).reshape(-1)
        if arr.size != self.count:
            raise ConfigError(
                f"alpha needs {self.count} motor positions (one per motor), got {arr.size}: {arr.tolist()}"
            )
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ConfigError(
                f"alpha must be whole steps (stepper motors take integer commands), got {arr.tolist()}"
            )
        steps = arr.astype(np.int64)
        lo, hi = np.array(self.min_steps), np.array(self.max_steps)
        bad = np.flatnonzero((steps < lo) | (steps > hi))
        if bad.size:
            i = int(bad[0])
            raise MotorLimitError(
                f"motor {i} position {int(steps[i])} steps is outside its limits [{lo[i]}, {hi[i]}]; "
                f"limits are min_steps={list(self.min_steps)}, max_steps={list(self.max_steps)} in [rig.motors]"
            )
        return steps

    def pull(self, alpha: np.ndarray) -> np.ndarray:
        """Tendon length wound in from home [m], shape (P,), for positions ``alpha`` [steps] (P,)."""
        return np.asarray(alpha, dtype=float) * self.metres_per_step
