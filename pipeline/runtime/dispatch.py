"""The one place that picks a kernel: build a first-order IK problem, then solve goals with it.

:func:`build_problem` computes the QP terms of :mod:`pipeline.runtime.problem` and chooses the
kernel from their structure, in this order:

====================  =========================================================================
``polytope``          regions are polytopes (k-means cells): branch and bound over the cells,
                      the box kernel below solving their bounding boxes
``plane``             P = 2 and every H positive definite: the closed form
``screen``            every H positive definite: bound every region, enumerate faces only in
                      the regions that can win
``faces``             P ≤ 5 with a singular H (fewer observed coordinates than motors):
                      enumerate every face of every region, affine in the goal
``active_set``        P > 5 with a singular H: the polytope active-set kernel, region by region
====================  =========================================================================

Every kernel is exact. :func:`solve_one` and :func:`solve` look the kernel up in
:data:`pipeline.runtime.first_order.SOLVERS`; nothing else chooses an algorithm.

numpy and the standard library only.
"""

from __future__ import annotations

import numpy as np

from pipeline.runtime.first_order import SOLVERS, face_terms, plane_data, screen_terms
from pipeline.runtime.kernels import ENUMERATE_MAX_P
from pipeline.runtime.problem import IKProblem, quadratic_terms
from pipeline.runtime.result import Solution

__all__ = ["KERNELS", "build_problem", "solve", "solve_one"]

KERNELS = tuple(SOLVERS)
"""Every kernel name a problem can carry."""


def build_problem(
    J: np.ndarray,
    c: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    weights: np.ndarray | None = None,
    polytope: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> IKProblem:
    """Precompute a first-order IK problem over R regions and pick its kernel.

    Args:
        J: Region Jacobians [m/step], shape (R, N, P).
        c: Region offsets [m], shape (R, N).
        lo: Lower region bounds (bounding boxes for polytopes) [steps], shape (R, P) or (P,).
        hi: Upper region bounds [steps], shape (R, P) or (P,).
        weights: Coordinate weights ≥ 0, shape (N,); default all ones.
        polytope: (A (R, m, P), b (R, m), interior (R, P)): region r is A_r α ≤ b_r, with a
            point inside it; None for box regions.

    Raises:
        ValueError: Shapes disagree, a bound is not finite, lo > hi, or a weight is negative.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 3:
        raise ValueError(f"J must have shape (R, N, P), got {J.shape}")
    r, n, p = J.shape
    c = np.asarray(c, dtype=float)
    lo = np.ascontiguousarray(np.broadcast_to(np.asarray(lo, dtype=float), (r, p)))
    hi = np.ascontiguousarray(np.broadcast_to(np.asarray(hi, dtype=float), (r, p)))
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    if c.shape != (r, n) or w.shape != (n,):
        raise ValueError(
            f"c must have shape {(r, n)} and weights {(n,)}; got {c.shape} and {w.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
        raise ValueError("region bounds must be finite with lo ≤ hi")
    if np.any(~np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative")
    H, M, k, cwc, wc = quadratic_terms(J, c, w)
    terms = (H, M, k, cwc, wc, lo, hi)
    kernel, data = "active_set", None
    if p == 2:
        data = plane_data(*terms, lsq=(J, c, w))
        kernel = "plane" if data is not None else kernel
    if data is None:
        data = screen_terms(*terms, lsq=(J, c, w))
        kernel = "screen" if data is not None else kernel
    if data is None and p <= ENUMERATE_MAX_P:
        kernel, data = "faces", face_terms(J, c, w, lo, hi)
    box = IKProblem(J, c, lo, hi, w, H, M, k, cwc, wc, kernel, data, None, bool(np.all(w == 1)))
    if polytope is None:
        return box
    A, b, interior = (np.asarray(a, dtype=float) for a in polytope)
    for a in (A, b, interior):
        a.setflags(write=False)
    return IKProblem(
        *(
            getattr(box, f)
            for f in ("J", "c", "lo", "hi", "weights", "H", "M", "k", "cwc", "wc", "kernel", "data")
        ),
        (A, b, interior),
        box.unit_weights,
    )


def solve_one(
    problem: IKProblem, goal: np.ndarray
) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    """One goal: (α (P,), region, residual J α + c − g (N,), objective, converged).

    Args:
        problem: From :func:`build_problem`.
        goal: Goal shape [m], shape (N,), zero (or any finite value) where the weight is zero.
    """
    if goal.__class__ is not np.ndarray:  # cheaper than np.asarray on the common array
        goal = np.asarray(goal, dtype=float)
    if not problem.unit_weights:
        goal = np.where(problem.weights > 0, goal, 0.0)
    return SOLVERS["polytope" if problem.polytope is not None else problem.kernel][0](problem, goal)


def solve(problem: IKProblem, goals: np.ndarray) -> Solution:
    """One goal (N,) or a batch (B, N); the best region wins for each.

    Args:
        problem: From :func:`build_problem`.
        goals: Goal shapes [m], finite wherever the weight is non-zero.
    """
    g = np.atleast_2d(np.asarray(goals, dtype=float))
    if not problem.unit_weights:
        g = np.where(problem.weights > 0, g, 0.0)
    return SOLVERS[_name(problem)][1](problem, g)


def _name(problem: IKProblem) -> str:
    return "polytope" if problem.polytope is not None else problem.kernel
