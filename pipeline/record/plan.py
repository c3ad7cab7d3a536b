"""The sampling plan: which motor positions a recording visits, in which order, and when.

A plan is a full grid of ``grid`` levels per motor across the sweep range (whole steps, ends
included), visited in serpentine (boustrophedon) order so that consecutive samples differ by
one level of one motor, followed by ``random`` validation samples drawn uniformly from the same
range with a seeded generator and marked ``split = "random"``.

:func:`schedule` turns a plan into simulation-clock times from the trapezoidal motion model,
so a virtual recording's timestamps depend on the plan alone: a resumed recording stamps
sample k exactly as an uninterrupted one does.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from pipeline.errors import ConfigError, MotorLimitError
from pipeline.rig.board.motion import move_duration

__all__ = ["Plan", "build_plan", "serpentine", "Schedule", "schedule", "SPLITS"]

SPLITS = ("grid", "random")


@dataclass(frozen=True)
class Plan:
    """Motor positions to visit, in order.

    Attributes:
        alpha: Motor positions [steps], int64, shape (S, P).
        split: ``"grid"`` or ``"random"`` per sample, length S.
        grid: Levels per motor of the grid part.
        random: Number of random samples (the last ones).
        seed: Seed of the random part.
    """

    alpha: np.ndarray
    split: tuple[str, ...]
    grid: int
    random: int
    seed: int

    def __post_init__(self) -> None:
        a = np.asarray(self.alpha, dtype=np.int64)
        if a.ndim != 2 or a.shape[0] != len(self.split) or a.shape[0] == 0:
            raise ValueError(
                f"Plan.alpha must be (S, P) with S = len(split) > 0, got {a.shape} and {len(self.split)}"
            )
        if any(s not in SPLITS for s in self.split):
            raise ValueError(f"Plan.split entries must be in {SPLITS}")
        a.setflags(write=False)
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "split", tuple(self.split))

    def __len__(self) -> int:
        return int(self.alpha.shape[0])

    @property
    def motors(self) -> int:
        """Number of motors P."""
        return int(self.alpha.shape[1])

    def sha256(self) -> str:
        """Hash of the positions and splits (identifies the plan)."""
        h = hashlib.sha256(self.alpha.astype("<i8").tobytes())
        h.update(",".join(self.split).encode())
        return h.hexdigest()

    def check_limits(self, min_steps: np.ndarray, max_steps: np.ndarray) -> None:
        """Refuse a plan that leaves the motor limits, before anything moves.

        Raises:
            MotorLimitError: Naming the first offending sample, motor and limit.
        """
        lo, hi = np.asarray(min_steps), np.asarray(max_steps)
        if lo.shape != (self.motors,) or hi.shape != (self.motors,):
            raise MotorLimitError(f"plan has {self.motors} motors, the rig {lo.size}")
        bad = np.argwhere((self.alpha < lo) | (self.alpha > hi))
        if bad.size:
            k, i = (int(v) for v in bad[0])
            raise MotorLimitError(
                f"plan sample {k} puts motor {i} at {int(self.alpha[k, i])} steps, outside its limits "
                f"[{int(lo[i])}, {int(hi[i])}] ({len(bad)} positions out of range); narrow [record] sweep_min/sweep_max. Nothing moved"
            )


def serpentine(levels: list[np.ndarray]) -> np.ndarray:
    """All combinations of per-motor levels, each differing from the previous in one motor by one level.

    Args:
        levels: Per motor, its levels [steps], shapes (N_i,).

    Returns:
        Positions [steps], shape (prod N_i, P); motor 0 changes slowest.
    """
    if len(levels) == 1:
        return np.asarray(levels[0], dtype=np.int64)[:, None]
    inner = serpentine(levels[1:])
    rows = []
    for j, v in enumerate(levels[0]):
        block = inner if j % 2 == 0 else inner[::-1]
        rows.append(np.column_stack([np.full(len(block), v, dtype=np.int64), block]))
    return np.concatenate(rows)


def build_plan(
    sweep_min: np.ndarray, sweep_max: np.ndarray, grid: int, random: int, seed: int
) -> Plan:
    """The grid-plus-random plan over ``[sweep_min, sweep_max]``.

    Args:
        sweep_min: Lowest position per motor [steps], shape (P,).
        sweep_max: Highest position per motor [steps], shape (P,).
        grid: Levels per motor (>= 2, or 1 for the midpoint only; 0 for no grid).
        random: Uniform random samples appended after the grid.
        seed: Seed of the random samples.

    Raises:
        ConfigError: No samples, or a sweep range with min > max.
    """
    lo = np.asarray(sweep_min, dtype=np.int64)
    hi = np.asarray(sweep_max, dtype=np.int64)
    if lo.shape != hi.shape or lo.ndim != 1 or np.any(lo > hi):
        raise ConfigError(
            f"sweep range must be min <= max per motor, got {lo.tolist()} .. {hi.tolist()}"
        )
    if grid < 0 or random < 0 or grid + random == 0:
        raise ConfigError(
            f"a plan needs --grid >= 0 and --random >= 0, not both 0; got {grid}, {random}"
        )
    parts, split = [], []
    if grid:
        if grid == 1:
            levels = [np.array([(a + b) // 2]) for a, b in zip(lo, hi, strict=True)]
        else:
            levels = [
                np.unique(np.rint(np.linspace(a, b, grid)).astype(np.int64))
                for a, b in zip(lo, hi, strict=True)
            ]
        g = serpentine(levels)
        parts.append(g)
        split += ["grid"] * len(g)
    if random:
        rng = np.random.default_rng([seed, 0x5A3D])  # own stream: independent of the rig's seeds
        parts.append(rng.integers(lo, hi + 1, size=(random, lo.size), dtype=np.int64))
        split += ["random"] * random
    return Plan(np.concatenate(parts), tuple(split), grid, random, seed)


@dataclass(frozen=True)
class Schedule:
    """Simulation-clock times of every sample [ns], each shape (S,) (frames: (S, F)).

    Attributes:
        start: Sample start: the move is commanded.
        settled: The motors have arrived.
        frames: Frame f of the sample is captured (after the settle time).
        end: The sample is complete.
    """

    start: np.ndarray
    settled: np.ndarray
    frames: np.ndarray
    end: np.ndarray


def schedule(
    plan: Plan, speed: np.ndarray, accel: np.ndarray, settle_time: float, frames: int, fps: float
) -> Schedule:
    """Times of a recording on the virtual rig, from the plan and the motion model.

    Args:
        plan: The plan; the motors start at 0.
        speed: Cruise speed per motor [steps/s], shape (P,).
        accel: Acceleration per motor [steps/s²], shape (P,).
        settle_time: Wait after arrival before the first frame [s].
        frames: Frames per camera per sample.
        fps: Camera frame rate [1/s].
    """
    s = len(plan)
    start, settled, end = np.zeros(s, np.int64), np.zeros(s, np.int64), np.zeros(s, np.int64)
    shots = np.zeros((s, frames), np.int64)
    period = round(1e9 / fps)
    t, prev = 0, np.zeros(plan.motors, np.int64)
    for k in range(s):
        start[k] = t
        settled[k] = t + round(1e9 * move_duration(prev, plan.alpha[k], speed, accel))
        shots[k] = settled[k] + round(1e9 * settle_time) + period * np.arange(frames)
        end[k] = shots[k, -1] + period
        t, prev = end[k], plan.alpha[k]
    return Schedule(start, settled, shots, end)
