"""The oracle: IK solved directly on the simulated robot, the accuracy limit of the robot.

The robot takes whole steps, so the oracle minimises f(α) = ½‖s(α) − g‖² over integer α within
the motor limits, s being the *simulator's* true shape (as :func:`shape_vector` defines it):

1. **Gauss–Newton** from a warm start (the bundle's answer): a central finite-difference
   Jacobian with a step of ``step`` motor steps (2P simulations), then at most ``iterations``
   steps α ← round(clip(α + δ)), δ the least-squares step (halved until f decreases), with a
   Broyden rank-one update of the Jacobian after each accepted step (Nocedal & Wright,
   *Numerical Optimization*, 2nd ed., §11.1);
2. **integer polish**: a compass search over the 3^P − 1 neighbours at ±1 step, moving to the
   best one while f decreases (at most ``polish`` rounds), which makes the result a local
   minimum on the integer lattice.

Every simulation is memoised. The result is as good as the simulator allows at whole steps,
which on reachable targets is usually the target's own command.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.errors import NonConvergenceError
from pipeline.evaluate.targets import shape_vector
from pipeline.rig.finger import VirtualFinger

__all__ = ["OracleResult", "solve_oracle"]


@dataclass(frozen=True, eq=False)
class OracleResult:
    """An oracle solve.

    Attributes:
        alpha: Motor positions [steps], shape (P,), whole steps.
        objective: ½‖s(α) − g‖² on the simulator [m²].
        simulations: Simulator solves it took (memoised ones counted once).
    """

    alpha: np.ndarray
    objective: float
    simulations: int


class _Objective:
    """f(α) = ½‖s(α) − g‖² on the simulator, memoised; ∞ where the simulator fails."""

    def __init__(self, finger: VirtualFinger, marker_ids: Sequence[int], goal: np.ndarray) -> None:
        self.finger, self.ids, self.goal = finger, list(marker_ids), goal
        self.cache: dict[tuple[int, ...], tuple[np.ndarray | None, float]] = {}

    def __call__(self, alpha: np.ndarray) -> tuple[np.ndarray | None, float]:
        key = tuple(int(v) for v in alpha)
        hit = self.cache.get(key)
        if hit is None:
            try:
                r = (
                    shape_vector(self.finger.solve(np.array(key, dtype=float)), self.ids)
                    - self.goal
                )
                hit = (r, 0.5 * float(r @ r))
            except NonConvergenceError:
                hit = (None, np.inf)
            self.cache[key] = hit
        return hit


def _jacobian(
    f: _Objective, alpha: np.ndarray, h: int, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray | None:
    """Central (one-sided at a limit) differences of the residual [m/step], shape (N, P)."""
    cols = []
    for i in range(alpha.size):
        up, down = alpha.copy(), alpha.copy()
        up[i], down[i] = min(alpha[i] + h, hi[i]), max(alpha[i] - h, lo[i])
        (ru, _), (rd, _) = f(up), f(down)
        if ru is None or rd is None or up[i] == down[i]:
            return None
        cols.append((ru - rd) / (up[i] - down[i]))
    return np.stack(cols, axis=1)


def solve_oracle(
    finger: VirtualFinger,
    marker_ids: Sequence[int],
    goal: np.ndarray,
    start: np.ndarray,
    *,
    step: int = 8,
    iterations: int = 6,
    polish: int = 20,
    box: tuple[np.ndarray, np.ndarray] | None = None,
) -> OracleResult:
    """Solve IK for ``goal`` on the simulator (see the module docstring).

    Args:
        finger: The simulated robot.
        marker_ids: Marker ids of the goal's shape vector, in order.
        goal: Goal shape [m], shape (3M,).
        start: Warm start [steps], shape (P,).
        step: Finite-difference step [steps].
        iterations: Gauss–Newton iterations at most.
        polish: Rounds of the ±1-step neighbour search at most.
        box: Motor range to search [steps], (lower (P,), upper (P,)); default the motor limits.
    """
    lo = np.array(finger.motors.min_steps, dtype=float)
    hi = np.array(finger.motors.max_steps, dtype=float)
    if box is not None:
        lo, hi = np.maximum(lo, np.ceil(box[0])), np.minimum(hi, np.floor(box[1]))
    f = _Objective(finger, marker_ids, np.asarray(goal, dtype=float))
    alpha = np.clip(np.rint(np.asarray(start, dtype=float)), lo, hi)
    r, best = f(alpha)
    jac = _jacobian(f, alpha, step, lo, hi) if r is not None and iterations else None
    for _ in range(iterations if jac is not None else 0):
        delta = np.linalg.lstsq(jac, -r, rcond=None)[0]
        moved = False
        for _ in range(6):  # halve the step until the objective decreases
            trial = np.clip(np.rint(alpha + delta), lo, hi)
            if np.array_equal(trial, alpha):
                break
            rt, ft = f(trial)
            if ft < best:
                s, y = trial - alpha, rt - r
                jac = jac + np.outer(y - jac @ s, s) / float(s @ s)  # Broyden update
                alpha, r, best, moved = trial, rt, ft, True
                break
            delta = 0.5 * delta
        if not moved:
            break
    moves = [
        np.array(m, dtype=float) for m in itertools.product((-1, 0, 1), repeat=alpha.size) if any(m)
    ]
    for _ in range(polish):
        trials = [np.clip(alpha + m, lo, hi) for m in moves]
        values = [f(t)[1] for t in trials]
        k = int(np.argmin(values))
        if not values[k] < best:
            break
        alpha, best = trials[k], values[k]
    return OracleResult(alpha, best, len(f.cache))
