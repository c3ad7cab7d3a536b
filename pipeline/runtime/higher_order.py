"""Higher-order IK inside one region: projected Levenberg–Marquardt from a first-order start.

For a polynomial model of order k > 1 the objective ½‖W^½(s_r(α) − g)‖² is not quadratic.
:func:`refine` minimises it over one region (a box lo ≤ α ≤ hi, or a polytope A α ≤ b) by
Levenberg–Marquardt (Moré, "The Levenberg–Marquardt algorithm: implementation and theory",
1978): each step solves the damped Gauss–Newton model exactly *with the region's
constraints* (a box QP by :mod:`pipeline.runtime.boxqp`, a polytope QP by
:mod:`pipeline.runtime.polytope`), so every iterate stays in the region whose polynomial is
being used. The damping is raised after a rejected step and lowered after an accepted one.

:func:`solve_higher_order` chooses the region(s): the one a stored decision tree picks from the
goal shape (O(depth)), the region of the first-order solution (each region's model linearised
at its centre), or the best ``k`` regions of the first-order solution refined in turn, keeping
the best.

numpy and the standard library only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.errors import IKError
from pipeline.runtime.boxqp import solve_box_qp_pd
from pipeline.runtime.polytope import solve_polytope_qp

__all__ = ["Refinement", "refine", "POLICIES"]

POLICIES = ("tree", "first_order", "best")
"""Region choices for higher-order IK: the selector tree's pick, the first-order solution's
region, or the best few regions of the first-order solution."""


@dataclass(frozen=True, eq=False)
class Refinement:
    """Result of :func:`refine`.

    Attributes:
        alpha: Motor positions [steps], shape (P,).
        objective: ½‖W^½(s(α) − g)‖² [m²].
        residual: s(α) − g [m], shape (N,).
        iterations: Accepted plus rejected steps.
        converged: False when the iteration limit stopped it.
    """

    alpha: np.ndarray
    objective: float
    residual: np.ndarray
    iterations: int
    converged: bool


def _step(H: np.ndarray, grad: np.ndarray, alpha: np.ndarray, box, poly) -> np.ndarray:
    if poly is not None:
        A, b = poly
        return solve_polytope_qp(H, grad, A, b - A @ alpha, x0=np.zeros_like(alpha)).x
    lo, hi = box
    return solve_box_qp_pd(H, grad, lo - alpha, hi - alpha)


def refine(
    predict: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], np.ndarray],
    goal: np.ndarray,
    alpha0: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    box: tuple[np.ndarray, np.ndarray] | None = None,
    polytope: tuple[np.ndarray, np.ndarray] | None = None,
    max_iter: int = 50,
    xtol: float = 1e-10,
    ftol: float = 1e-15,
) -> Refinement:
    """Projected Levenberg–Marquardt for one goal inside one region.

    Args:
        predict: α [steps] (P,) → shape [m] (N,), the region's polynomial.
        jacobian: α (P,) → ds/dα [m/step] (N, P), analytic.
        goal: Goal shape [m], shape (N,), finite where the weight is non-zero.
        alpha0: Start [steps], shape (P,), inside the region (the first-order solution).
        weights: Coordinate weights ≥ 0, shape (N,); default ones.
        box: The region as bounds (lo, hi) [steps], shapes (P,), or
        polytope: the region as (A (m, P), b (m,)) with A α ≤ b. Exactly one of the two.
        max_iter: Limit on steps tried.
        xtol: Stop when the step is below xtol · (‖α‖ + xtol) [steps].
        ftol: Stop when the relative decrease of the objective falls below ftol.
    """
    if (box is None) == (polytope is None):
        raise IKError("refine needs the region as exactly one of box=(lo, hi) or polytope=(A, b)")
    g = np.asarray(goal, dtype=float)
    w = np.ones(g.shape[0]) if weights is None else np.asarray(weights, dtype=float)
    g = np.where(w > 0, g, 0.0)
    alpha = np.asarray(alpha0, dtype=float).copy()
    if box is not None:
        alpha = np.clip(alpha, box[0], box[1])
    e = predict(alpha) - g
    f = 0.5 * float(e @ (w * e))
    mu = None
    it = 0
    while it < max_iter:
        jac = jacobian(alpha)  # (N, P)
        jw = jac.T * w  # (P, N)
        H = jw @ jac
        grad = jw @ e
        d = np.diag(H).copy()
        d = np.where(d > 0, d, max(float(d.max(initial=0.0)), 1e-300))
        mu = 1e-3 if mu is None else mu
        accepted = False
        while it < max_iter:
            it += 1
            delta = _step(H + mu * np.diag(d), grad, alpha, box, polytope)
            trial = alpha + delta
            if box is not None:
                trial = np.clip(trial, box[0], box[1])
            e_new = predict(trial) - g
            f_new = 0.5 * float(e_new @ (w * e_new))
            if f_new <= f:
                small = np.linalg.norm(delta) <= xtol * (np.linalg.norm(alpha) + xtol)
                flat = f - f_new <= ftol * max(f, 1e-300)
                alpha, e, f, accepted = trial, e_new, f_new, True
                mu = max(mu / 3.0, 1e-12)
                if small or flat:
                    return Refinement(alpha, f, e, it, True)
                break
            mu *= 4.0
            if mu > 1e16:
                return Refinement(alpha, f, e, it, True)  # no descent left: a constrained minimum
        if not accepted:
            break
    return Refinement(alpha, f, e, it, False)
