"""Exact convex QPs over small polytopes by the primal active-set method.

:func:`solve_polytope_qp` solves  min ½ xᵀHx + fᵀx  s.t.  A x ≤ b  (H symmetric PSD, the
polytope bounded) by the primal active-set method (Nocedal & Wright, *Numerical
Optimization*, 2nd ed., Alg. 16.3) in a null-space form: steps are taken in the null space of
the working constraints; where the reduced Hessian has zero curvature along the descent
direction, the step runs to the nearest blocking constraint, so linear programs are handled
too. A feasible start is found by the same method on the phase-one problem
min t s.t. A x − t ≤ b, t ≥ 0. Ties in the ratio test go to the lowest index (Bland's rule)
against cycling at degenerate vertices, which Voronoi cells have.

This is the runtime's one active-set method. numpy and the standard library only; nothing
here knows about IK.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import IKError

__all__ = ["PolytopeQPSolution", "solve_polytope_qp"]


@dataclass(frozen=True, eq=False)
class PolytopeQPSolution:
    """Solution of one polytope QP.

    Attributes:
        x: Minimiser, shape (P,).
        value: ½ xᵀHx + fᵀx at x.
        active: Indices of the constraints in the final working set.
        iterations: Active-set iterations (both phases).
        converged: False when the iteration limit stopped the method.
    """

    x: np.ndarray
    value: float
    active: tuple[int, ...]
    iterations: int
    converged: bool


def _null_space(a: np.ndarray, p: int) -> np.ndarray:
    if a.shape[0] == 0:
        return np.eye(p)
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > 1e-12 * max(s[0], 1e-300)))
    return vt[rank:].T


_FLAT = 1e-12
"""A reduced Hessian's eigenvalue at most this fraction of its largest is zero curvature. Least
squares Hessians H = JᵀWJ square J's condition number, so this keeps κ(J) up to 10⁶ as
curvature; rounding leaves a singular H's null eigenvalues near 10⁻¹⁶ of the largest."""


def _reduced_step(hz: np.ndarray, gz: np.ndarray, size: float) -> tuple[np.ndarray, bool]:
    """The step in the working set's null space: (dz, newton).

    Newton (True): dz minimises ½ dzᵀ hz dz + gzᵀ dz over the directions of positive curvature,
    when the gradient has no part (above rounding, ``1e-10 * size``) along zero curvature.
    Otherwise (False) dz is minus that part: a descent direction of zero curvature, run to the
    nearest blocking constraint. The split is by hz's eigenvalues, not by the Newton residual,
    which on an ill-conditioned hz is rounding noise a fixed threshold cannot tell from a
    flat direction.
    """
    lam, v = np.linalg.eigh(hz)
    curved = lam > _FLAT * max(float(lam[-1]), 1e-300)
    gv = v.T @ gz
    flat = v[:, ~curved] @ gv[~curved]
    if np.linalg.norm(flat) > 1e-10 * (size + 1e-300):
        return -flat, False
    return -(v[:, curved] @ (gv[curved] / lam[curved])), True


def _active_set(
    H: np.ndarray, f: np.ndarray, A: np.ndarray, b: np.ndarray, x: np.ndarray, max_iter: int
) -> tuple[np.ndarray, list[int], int, bool]:
    """Primal active-set from a feasible x; returns (x, working set, iterations, converged)."""
    m, p = A.shape
    work: list[int] = []
    row_scale = np.linalg.norm(A, axis=1) + 1e-300
    stationary = False  # x minimises the objective on the working set's face
    for it in range(1, max_iter + 1):
        g = H @ x + f
        scale = np.abs(H) @ np.abs(x) + np.abs(f) + 1e-300
        if not stationary:
            Z = _null_space(A[work], p)
            gz = Z.T @ g
            if Z.shape[1]:
                dz, newton = _reduced_step(Z.T @ H @ Z, gz, np.linalg.norm(Z.T @ scale))
                d = Z @ dz
            else:
                d, newton = np.zeros(p), True
            stationary = bool(np.linalg.norm(d) <= 1e-14 * (np.linalg.norm(x) + 1.0))
        if stationary:
            stationary = False
            if not work:
                return x, work, it, True
            lam, *_ = np.linalg.lstsq(A[work].T, -g, rcond=None)
            tol = -1e-10 * np.max(scale) * np.max(row_scale) / row_scale[work]
            neg = [k for k in range(len(work)) if lam[k] < tol[k]]
            if not neg:
                return x, work, it, True
            work.pop(min(neg, key=lambda k: (lam[k] * row_scale[work[k]], work[k])))
            continue
        ad = A @ d
        slack = b - A @ x
        ratio = np.full(m, np.inf)
        cand = ad > 1e-14 * row_scale * np.linalg.norm(d)
        cand[work] = False
        ratio[cand] = np.maximum(slack[cand], 0.0) / ad[cand]
        j = int(np.argmin(ratio))
        t_block = ratio[j]
        if not np.isfinite(t_block) and not newton:
            raise IKError(
                "polytope QP is unbounded along a zero-curvature direction; the region must be bounded"
            )
        t = min(1.0, t_block) if newton else t_block
        x = x + t * d
        if t_block <= t:
            work.append(j)
        else:  # a full Newton step ends at the face's minimiser: test the multipliers next,
            stationary = newton  # not another step of rounding noise (ill-conditioned H)
    return x, work, max_iter, False


def solve_polytope_qp(
    H: np.ndarray,
    f: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    *,
    x0: np.ndarray | None = None,
    max_iter: int = 500,
) -> PolytopeQPSolution:
    """Solve min ½ xᵀHx + fᵀx s.t. A x ≤ b exactly.

    Args:
        H: Symmetric PSD Hessian, shape (P, P).
        f: Linear term, shape (P,).
        A: Constraint matrix, shape (m, P); the polytope must be bounded.
        b: Constraint bounds, shape (m,).
        x0: A feasible start, shape (P,); found by phase one when omitted or infeasible.
        max_iter: Iteration limit per phase.

    Raises:
        IKError: The polytope is empty.
    """
    H, f, A, b = (np.asarray(v, dtype=float) for v in (H, f, A, b))
    m, p = A.shape
    if H.shape != (p, p) or f.shape != (p,) or b.shape != (m,):
        raise ValueError(
            f"H must be ({p}, {p}), f ({p},), b ({m},); got {H.shape}, {f.shape}, {b.shape}"
        )
    iters = 0
    feas_tol = 1e-9 * (
        np.abs(b) + np.abs(A) @ np.abs(x0 if x0 is not None else np.zeros(p)) + 1e-12
    )
    if x0 is None or np.any(A @ x0 - b > feas_tol):
        start = np.zeros(p) if x0 is None else np.asarray(x0, dtype=float)
        t0 = max(0.0, float(np.max(A @ start - b))) if m else 0.0
        A1 = np.block([[A, -np.ones((m, 1))], [np.zeros((1, p)), -np.ones((1, 1))]])
        b1 = np.concatenate([b, [0.0]])
        H1 = np.zeros((p + 1, p + 1))
        f1 = np.zeros(p + 1)
        f1[-1] = 1.0
        y, _, iters, _ = _active_set(H1, f1, A1, b1, np.concatenate([start, [t0]]), max_iter)
        scale = np.abs(b) + np.abs(A) @ np.abs(y[:p]) + 1e-12
        if np.any(A @ y[:p] - b > 1e-9 * scale):
            raise IKError(
                f"the polytope A x <= b is empty (phase one stopped at violation {y[-1]:.3g})"
            )
        x0 = y[:p]
    x, work, it2, ok = _active_set(H, f, A, b, np.asarray(x0, dtype=float), max_iter)
    return PolytopeQPSolution(x, float(0.5 * x @ H @ x + f @ x), tuple(work), iters + it2, ok)
