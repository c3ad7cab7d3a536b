"""The sampling plan: which motor positions a recording visits, in which order, and when.

Three plans (``[record] plan``, :data:`PLANS`) choose the design samples (split ``"grid"``):

- ``"grid"``: a full grid of ``grid`` levels per motor across the sweep range (whole steps, ends
included), visited in serpentine (boustrophedon) order so that consecutive samples differ by
one level of one motor;
- ``"sobol"``: the first ``budget`` points of a scrambled Sobol sequence
  (:class:`scipy.stats.qmc.Sobol`, seeded by the plan seed) over the same range, each mapped to
  a whole step, visited in the sequence's order;
- ``"adaptive"``: ``first_batch`` Sobol points as above, then the rest of the ``budget`` in
  ``rounds`` placements, each computed from the camera data of the samples before it
  (:func:`next_plan`, :mod:`pipeline.record.adaptive`): the plan grows while it is recorded.

All are followed by ``random`` validation samples drawn uniformly from the same range with a
seeded generator (the same ones for either plan) and marked ``split = "random"``.

:func:`schedule` turns a plan into simulation-clock times from the trapezoidal motion model,
so a virtual recording's timestamps depend on the plan alone: a resumed recording stamps
sample k exactly as an uninterrupted one does.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import qmc

from pipeline.config.keys import choices
from pipeline.errors import ConfigError, MotorLimitError
from pipeline.rig.board.motion import move_duration

if TYPE_CHECKING:
    from pipeline.models.fit import FitData

__all__ = [
    "PLANS",
    "Plan",
    "build_plan",
    "next_plan",
    "random_points",
    "round_sizes",
    "serpentine",
    "sobol_points",
    "Schedule",
    "schedule",
    "SPLITS",
]

SPLITS = ("grid", "random")
PLANS: tuple[str, ...] = choices("record", "plan")
"""The plan kinds ``[record] plan`` accepts (declared in :mod:`pipeline.config.keys`)."""


@dataclass(frozen=True)
class Plan:
    """Motor positions to visit, in order.

    Attributes:
        alpha: Motor positions [steps], int64, shape (S, P).
        split: ``"grid"`` or ``"random"`` per sample, length S.
        grid: Levels per motor of the grid part (0 for a Sobol or adaptive plan).
        random: Number of random samples (the last ones).
        seed: Seed of the random part (and of the Sobol scramble).
        kind: How the design samples were chosen, one of :data:`PLANS`.
        budget: Design samples of a Sobol or adaptive plan; None for a grid.
        first_batch: Samples of an adaptive plan's first batch; None for the others.
    """

    alpha: np.ndarray
    split: tuple[str, ...]
    grid: int
    random: int
    seed: int
    kind: str = "grid"
    budget: int | None = None
    first_batch: int | None = None

    def __post_init__(self) -> None:
        a = np.asarray(self.alpha, dtype=np.int64)
        if a.ndim != 2 or a.shape[0] != len(self.split) or a.shape[0] == 0:
            raise ValueError(
                f"Plan.alpha must be (S, P) with S = len(split) > 0, got {a.shape} and {len(self.split)}"
            )
        if any(s not in SPLITS for s in self.split):
            raise ValueError(f"Plan.split entries must be in {SPLITS}")
        if self.kind not in PLANS:
            raise ValueError(f"Plan.kind must be one of {PLANS}, got {self.kind!r}")
        a.setflags(write=False)
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "split", tuple(self.split))

    def __len__(self) -> int:
        return int(self.alpha.shape[0])

    @property
    def motors(self) -> int:
        """Number of motors P."""
        return int(self.alpha.shape[1])

    @property
    def design(self) -> int:
        """Number of design samples (split ``"grid"``) so far."""
        return len(self) - self.random

    def extended(self, alpha: np.ndarray, split: str) -> Plan:
        """This plan with the samples ``alpha`` [steps], shape (n, P), of one split appended."""
        return Plan(
            np.concatenate([self.alpha, np.asarray(alpha, np.int64).reshape(-1, self.motors)]),
            self.split + (split,) * len(alpha),
            self.grid,
            self.random + (len(alpha) if split == "random" else 0),
            self.seed,
            self.kind,
            self.budget,
            self.first_batch,
        )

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


def sobol_points(lo: np.ndarray, hi: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The first ``n`` points of a scrambled Sobol sequence over the box, in whole steps.

    The unit-cube point u maps to ``lo + floor(u * (hi - lo + 1))``, so each whole step of a
    motor's range gets an equal share of [0, 1). ``n`` need not be a power of two: scipy then
    warns that the balance properties need one; this is taken knowingly (the budget is what the
    user pays for in recording time, so it is never exceeded), and the warning is silenced here.
    A prefix of a Sobol sequence still fills the box more evenly than uniform random points.

    Args:
        lo: Lowest position per motor [steps], shape (P,).
        hi: Highest position per motor [steps], shape (P,).
        n: Number of points (>= 1).
        seed: Seed of the scramble.

    Returns:
        Positions [steps], int64, shape (n, P), in the sequence's order.
    """
    sampler = qmc.Sobol(d=lo.size, scramble=True, rng=np.random.default_rng([seed, 0x50B0]))
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="The balance properties of Sobol", category=UserWarning
        )
        u = sampler.random(n)
    span = (hi - lo + 1).astype(np.float64)
    return np.minimum(lo + np.floor(u * span).astype(np.int64), hi)


def build_plan(
    sweep_min: np.ndarray,
    sweep_max: np.ndarray,
    grid: int,
    random: int,
    seed: int,
    kind: str = "grid",
    budget: int | None = None,
    first_batch: int | None = None,
) -> Plan:
    """The design-plus-random plan over ``[sweep_min, sweep_max]``.

    Args:
        sweep_min: Lowest position per motor [steps], shape (P,).
        sweep_max: Highest position per motor [steps], shape (P,).
        grid: Levels per motor (>= 2, or 1 for the midpoint only; 0 for no grid); grid plans.
        random: Uniform random samples appended after the design samples.
        seed: Seed of the random samples and of the Sobol scramble.
        kind: ``"grid"`` or ``"sobol"`` (:data:`PLANS`).
        budget: Sobol points (>= 1) of a Sobol plan; the design samples of an adaptive one.
        first_batch: Sobol points of an adaptive plan's first batch; adaptive plans only,
            which return that batch alone (:func:`next_plan` grows it).

    Raises:
        ConfigError: No samples, an unknown kind, a Sobol or adaptive plan without a budget
            >= 1, an adaptive first batch outside 1..budget or too small to cross-validate, or
            a sweep range with min > max.
    """
    lo = np.asarray(sweep_min, dtype=np.int64)
    hi = np.asarray(sweep_max, dtype=np.int64)
    if lo.shape != hi.shape or lo.ndim != 1 or np.any(lo > hi):
        raise ConfigError(
            f"sweep range must be min <= max per motor, got {lo.tolist()} .. {hi.tolist()}"
        )
    if kind not in PLANS:
        raise ConfigError(f"[record] plan must be one of {list(PLANS)}, got {kind!r}")
    parts, split = [], []
    if kind == "adaptive":
        from pipeline.record.adaptive import FOLDS, min_first_batch

        need = min_first_batch(lo.size)
        if budget is None or first_batch is None or not 1 <= first_batch <= budget:
            raise ConfigError(
                f"[record] budget = {budget} is smaller than its first_batch = {first_batch}: "
                "the first batch is part of the budget; raise budget or lower first_batch"
            )
        if first_batch < need or random < 0:
            raise ConfigError(
                f"an adaptive plan on {lo.size} motors needs [record] first_batch >= {need} "
                f"(its {FOLDS}-fold cross-validation) and random >= 0; got {first_batch}, {random}"
            )
        alpha = sobol_points(lo, hi, first_batch, seed)
        return Plan(alpha, ("grid",) * first_batch, 0, 0, seed, kind, budget, first_batch)
    if kind == "sobol":
        if budget is None or budget < 1 or random < 0:
            raise ConfigError(
                f"a sobol plan needs [record] budget >= 1 and random >= 0; got {budget}, {random}"
            )
        parts.append(sobol_points(lo, hi, budget, seed))
        split += ["grid"] * budget
        grid = 0
    elif grid < 0 or random < 0 or grid + random == 0:
        raise ConfigError(
            f"a plan needs --grid >= 0 and --random >= 0, not both 0; got {grid}, {random}"
        )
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
        parts.append(random_points(lo, hi, random, seed))
        split += ["random"] * random
    return Plan(
        np.concatenate(parts),
        tuple(split),
        grid,
        random,
        seed,
        kind,
        budget if kind == "sobol" else None,
    )


def random_points(lo: np.ndarray, hi: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The ``n`` uniform random validation samples of every plan of ``seed`` [steps], (n, P)."""
    rng = np.random.default_rng([seed, 0x5A3D])  # own stream: independent of the rig's seeds
    return rng.integers(lo, hi + 1, size=(n, lo.size), dtype=np.int64)


def round_sizes(budget: int, first_batch: int, rounds: int) -> tuple[int, ...]:
    """Samples each placement of an adaptive plan adds: the rest of the budget, shared evenly.

    Earlier rounds take the remainder, one sample each; rounds beyond the rest add nothing.
    """
    rest = budget - first_batch
    r = min(rounds, rest)
    return tuple(rest // r + (i < rest % r) for i in range(r)) if r > 0 else ()


def next_plan(
    plan: Plan,
    sweep_min: np.ndarray,
    sweep_max: np.ndarray,
    random: int,
    rounds: int,
    design_data: Callable[[int], FitData],
) -> Plan | None:
    """The adaptive plan grown by one step, once every sample of ``plan`` is recorded.

    A step is the next placement (:func:`pipeline.record.adaptive.place`) while design samples
    remain in the budget, then the ``random`` validation samples; None when the plan is
    complete (and always for a grid or Sobol plan, which are complete from the start).

    Args:
        plan: The plan so far, recorded.
        sweep_min: Lowest position per motor [steps], shape (P,).
        sweep_max: Highest position per motor [steps], shape (P,).
        random: Validation samples after the design samples.
        rounds: ``[record] rounds``.
        design_data: The camera data (extracted shapes) of the first n samples, given n.
    """
    if plan.kind != "adaptive" or plan.random:
        return None
    lo, hi = np.asarray(sweep_min, np.int64), np.asarray(sweep_max, np.int64)
    budget, first = int(plan.budget or 0), int(plan.first_batch or 0)
    sizes = round_sizes(budget, first, rounds)
    if plan.design < budget:
        from pipeline.record.adaptive import place

        r = [first + sum(sizes[:i]) for i in range(len(sizes))].index(plan.design)

        points = place(design_data(plan.design), lo, hi, sizes[r], plan.seed, r + 1)
        return plan.extended(points, "grid")
    return plan.extended(random_points(lo, hi, random, plan.seed), "random") if random else None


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
