"""Fault injection for the virtual motor board: what a bad cable or a flaky board does.

Faults are drawn from a seeded generator, one draw per message (a frame or a line), so a test
sees the same kinds of trouble on every run. Counting is by commands received (1-based).
"""

from __future__ import annotations

import random
from dataclasses import dataclass

__all__ = ["Faults", "FaultInjector"]


@dataclass(frozen=True)
class Faults:
    """Probabilities and schedules of faults (all off by default).

    Attributes:
        drop_reply: Probability that a reply is lost entirely.
        drop_byte: Probability that one byte of a reply is lost.
        corrupt_reply: Probability that one byte of a reply is flipped.
        corrupt_command: Probability that one byte of a command is flipped on its way in.
        delay_reply: Probability that a reply is held back by ``delay`` [s, real time].
        delay: How long a delayed reply waits [s, real time].
        reset_at: Commands (1-based count) on whose arrival the board resets instead.
        die_at: From this command on the board answers nothing (a dead board); 0: never.
        seed: Seed of the fault generator.
    """

    drop_reply: float = 0.0
    drop_byte: float = 0.0
    corrupt_reply: float = 0.0
    corrupt_command: float = 0.0
    delay_reply: float = 0.0
    delay: float = 0.0
    reset_at: tuple[int, ...] = ()
    die_at: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_reply", "drop_byte", "corrupt_reply", "corrupt_command", "delay_reply"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(
                    f"Faults.{name} is a probability in [0, 1], got {getattr(self, name)}"
                )
        if self.delay < 0 or self.die_at < 0:
            raise ValueError("Faults.delay and Faults.die_at must be >= 0")
        object.__setattr__(self, "reset_at", tuple(int(c) for c in self.reset_at))


class FaultInjector:
    """Applies :class:`Faults` to the messages crossing the virtual board's line."""

    def __init__(self, faults: Faults) -> None:
        self.faults = faults
        self._rng = random.Random(faults.seed)
        self.commands = 0
        self.injected: dict[str, int] = {}

    def _hit(self, name: str, p: float) -> bool:
        if p > 0 and self._rng.random() < p:
            self.injected[name] = self.injected.get(name, 0) + 1
            return True
        return False

    def _flip(self, data: bytes) -> bytes:
        i = self._rng.randrange(len(data))
        b = bytearray(data)
        b[i] ^= 1 << self._rng.randrange(8)
        return bytes(b)

    def command(self, data: bytes) -> tuple[bytes, str]:
        """Filter a command; returns (bytes to deliver, action) with action ``""``, ``"reset"`` or ``"dead"``."""
        self.commands += 1
        if self.faults.die_at and self.commands >= self.faults.die_at:
            return b"", "dead"
        if self.commands in self.faults.reset_at:
            return b"", "reset"
        if len(data) > 2 and self._hit("corrupt_command", self.faults.corrupt_command):
            data = self._flip(data[:-1]) + data[-1:]  # keep the delimiter, so the board answers
        return data, ""

    def reply(self, data: bytes) -> tuple[bytes, float]:
        """Filter a reply; returns (bytes to send, extra delay [s])."""
        f = self.faults
        if self._hit("drop_reply", f.drop_reply):
            return b"", 0.0
        if len(data) > 1 and self._hit("drop_byte", f.drop_byte):
            i = self._rng.randrange(len(data))
            data = data[:i] + data[i + 1 :]
        if data and self._hit("corrupt_reply", f.corrupt_reply):
            data = self._flip(data)
        return data, (f.delay if self._hit("delay_reply", f.delay_reply) else 0.0)
