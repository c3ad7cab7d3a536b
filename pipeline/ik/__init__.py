"""IK solver backends for fit-time work (validate, export, benchmarks): pick one by name.

``exact`` is the numpy runtime's solver (closed form / face enumeration for boxes, the exact
active-set method for polytopes and coupling constraints); ``osqp`` solves each region's QP
with OSQP, the original work's route. Both take a :class:`RegionIK` and a goal and return a
:class:`RegionIKSolution`; the tests check them against each other. This package may import
scipy and osqp; the runtime (``pipeline.runtime``) never imports it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.errors import IKError
from pipeline.ik.problem import RegionIK, RegionIKSolution

__all__ = ["RegionIK", "RegionIKSolution", "BACKENDS", "register_backend", "solve_region_ik"]

Backend = Callable[[RegionIK, np.ndarray, np.ndarray], RegionIKSolution]
BACKENDS: dict[str, Backend] = {}


def register_backend(name: str, backend: Backend) -> None:
    """Make ``backend`` available as ``solve_region_ik(..., backend=name)``."""
    BACKENDS[name] = backend


def _pick(problem: RegionIK, x: np.ndarray, obj: np.ndarray) -> RegionIKSolution:
    r = int(np.argmin(obj))
    if not np.isfinite(obj[r]):
        raise IKError("no region admits a feasible α: every region's constraints are empty")
    return RegionIKSolution(x[r].copy(), float(obj[r]), r, x, obj)


def _objectives(problem: RegionIK, x: np.ndarray, goal: np.ndarray, w: np.ndarray) -> np.ndarray:
    e = np.einsum("rnp,rp->rn", problem.J, x) + problem.c - np.where(w > 0, goal, 0.0)
    return 0.5 * np.einsum("rn,n,rn->r", e, w, e)


def _exact(problem: RegionIK, goal: np.ndarray, w: np.ndarray) -> RegionIKSolution:
    from pipeline.runtime.first_order import build_first_order, solve_regions
    from pipeline.runtime.polytope import solve_polytope_qp

    if problem.boxes_only:
        x, _ = solve_regions(
            build_first_order(problem.J, problem.c, problem.lo, problem.hi, w), goal
        )
    else:
        r, _, p = problem.J.shape
        x = np.full((r, p), np.nan)
        eye = np.eye(p)
        for k in range(r):
            G, h = problem.inequalities(k)
            H, f, _ = problem.qp(k, goal, w)
            A = np.vstack([G, eye, -eye])
            b = np.concatenate([h, problem.hi[k], -problem.lo[k]])
            try:
                x[k] = solve_polytope_qp(H, f, A, b).x
            except IKError:
                continue  # an empty region: stays NaN / inf
    obj = np.where(
        np.all(np.isfinite(x), axis=1), _objectives(problem, np.nan_to_num(x), goal, w), np.inf
    )
    return _pick(problem, x, obj)


def _osqp(problem: RegionIK, goal: np.ndarray, w: np.ndarray) -> RegionIKSolution:
    from pipeline.ik.osqp_backend import solve_qp_osqp

    r, _, p = problem.J.shape
    x = np.full((r, p), np.nan)
    for k in range(r):
        H, f, _ = problem.qp(k, goal, w)
        extra = problem.inequalities(k)
        try:
            x[k], _ = solve_qp_osqp(H, f, problem.lo[k], problem.hi[k], *(extra or (None, None)))
        except IKError:
            continue
    obj = np.where(
        np.all(np.isfinite(x), axis=1), _objectives(problem, np.nan_to_num(x), goal, w), np.inf
    )
    return _pick(problem, x, obj)


register_backend("exact", _exact)
register_backend("osqp", _osqp)


def solve_region_ik(
    problem: RegionIK,
    goal: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    backend: str = "exact",
) -> RegionIKSolution:
    """Solve first-order IK for one goal with the named backend; the best region wins.

    Args:
        problem: The regions and their models.
        goal: Goal shape [m], shape (N,); NaN entries are ignored.
        weights: Coordinate weights ≥ 0, shape (N,); default ones.
        backend: A name in :data:`BACKENDS` (``"exact"`` or ``"osqp"``).

    Raises:
        BadGoalError: Wrong length, no finite entry, infinite entries or bad weights.
        IKError: Unknown backend, or no region is feasible.
    """
    from pipeline.runtime.goal import check_goal

    if backend not in BACKENDS:
        raise IKError(f"unknown IK backend {backend!r}; use one of {sorted(BACKENDS)}")
    n = problem.J.shape[1]
    g, w = check_goal(goal, n, weights)
    return BACKENDS[backend](problem, g, np.ones(n) if w is None else w)
