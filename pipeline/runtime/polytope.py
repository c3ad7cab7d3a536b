"""Exact convex QPs over small polytopes, and first-order IK over polytope regions.

:func:`solve_polytope_qp` solves  min ½ xᵀHx + fᵀx  s.t.  A x ≤ b  (H symmetric PSD, the
polytope bounded) by the primal active-set method (Nocedal & Wright, *Numerical
Optimization*, 2nd ed., Alg. 16.3) in a null-space form: steps are taken in the null space of
the working constraints; where the reduced Hessian has zero curvature along the descent
direction, the step runs to the nearest blocking constraint, so linear programs are handled
too. A feasible start is found by the same method on the phase-one problem
min t s.t. A x − t ≤ b, t ≥ 0. Ties in the ratio test go to the lowest index (Bland's rule)
against cycling at degenerate vertices, which Voronoi cells have.

:func:`solve_polytope_regions` is first-order IK over regions given as polytopes (k-means
Voronoi cells intersected with the motor box). It is exact by branch and bound: the box
relaxation of every region (a box containing it) is solved vectorised by
:mod:`pipeline.runtime.first_order`, which bounds each region's objective from below; regions
are then solved exactly in order of that bound until the bound exceeds the best found.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import IKError
from pipeline.runtime.first_order import FirstOrderProblem, build_first_order, solve_regions

__all__ = [
    "PolytopeQPSolution",
    "solve_polytope_qp",
    "PolytopeRegions",
    "PolytopeIKSolution",
    "solve_polytope_regions",
]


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


def _active_set(
    H: np.ndarray, f: np.ndarray, A: np.ndarray, b: np.ndarray, x: np.ndarray, max_iter: int
) -> tuple[np.ndarray, list[int], int, bool]:
    """Primal active-set from a feasible x; returns (x, working set, iterations, converged)."""
    m, p = A.shape
    work: list[int] = []
    row_scale = np.linalg.norm(A, axis=1) + 1e-300
    for it in range(1, max_iter + 1):
        g = H @ x + f
        Z = _null_space(A[work], p)
        gz = Z.T @ g
        hz = Z.T @ H @ Z
        scale = np.abs(H) @ np.abs(x) + np.abs(f) + 1e-300
        if Z.shape[1]:
            dz = -np.linalg.pinv(hz, hermitian=True) @ gz
            resid = hz @ dz + gz
            newton = np.linalg.norm(resid) <= 1e-10 * (np.linalg.norm(Z.T @ scale) + 1e-300)
            if not newton:
                dz = -resid  # zero curvature along the gradient: descend to a blocking constraint
            d = Z @ dz
        else:
            d, newton = np.zeros(p), True
        if np.linalg.norm(d) <= 1e-14 * (np.linalg.norm(x) + 1.0):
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


@dataclass(frozen=True, eq=False)
class PolytopeRegions:
    """First-order models over R polytope regions, with box relaxations for bounding.

    Attributes:
        J: Region Jacobians [m/step], shape (R, N, P).
        c: Region offsets [m], shape (R, N).
        A: Region constraints, shape (R, m, P): region r is {α : A_r α ≤ b_r}.
        b: Region bounds, shape (R, m).
        lo: Lower corner of a box containing region r [steps], shape (R, P).
        hi: Upper corner of that box [steps], shape (R, P).
        interior: A point inside each region (its k-means centre) [steps], shape (R, P).
    """

    J: np.ndarray
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    interior: np.ndarray

    def __post_init__(self) -> None:
        r, n, p = self.J.shape
        m = self.A.shape[1]
        want = {
            "c": (r, n),
            "A": (r, m, p),
            "b": (r, m),
            "lo": (r, p),
            "hi": (r, p),
            "interior": (r, p),
        }
        for name, shape in want.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {getattr(self, name).shape}")


@dataclass(frozen=True, eq=False)
class PolytopeIKSolution:
    """Solution for one goal over polytope regions.

    Attributes:
        alpha: Optimal motor positions [steps], shape (P,).
        objective: ½‖W^½(J α + c − g)‖² [m²].
        region: Winning region.
        solved: How many regions needed an exact polytope solve (the rest were pruned).
        converged: False if some exact solve hit its iteration limit.
    """

    alpha: np.ndarray
    objective: float
    region: int
    solved: int
    converged: bool


def solve_polytope_regions(
    regions: PolytopeRegions,
    goal: np.ndarray,
    weights: np.ndarray | None = None,
    relaxation: FirstOrderProblem | None = None,
) -> PolytopeIKSolution:
    """First-order IK over polytope regions for one goal, exact by branch and bound.

    Args:
        regions: The models and their regions.
        goal: Goal shape [m], shape (N,), finite where the weight is non-zero.
        weights: Coordinate weights ≥ 0, shape (N,); default ones.
        relaxation: The same models over the regions' bounding boxes with these weights,
            from :func:`~pipeline.runtime.first_order.build_first_order` (built here if None;
            pass it to keep repeated solves fast).
    """
    r, n, p = regions.J.shape
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    g = np.where(w > 0, np.asarray(goal, dtype=float), 0.0)
    relax = relaxation or build_first_order(regions.J, regions.c, regions.lo, regions.hi, w)
    _, lower = solve_regions(relax, g)  # (R,): each region's box relaxation bounds it below
    best, best_r, best_x, solved, ok = np.inf, -1, np.full(p, np.nan), 0, True
    for k in np.argsort(lower, kind="stable"):
        if lower[k] >= best:
            break
        H, M = relax.H[k], relax.M[k]
        f = relax.k[k] - M @ g
        sol = solve_polytope_qp(H, f, regions.A[k], regions.b[k], x0=regions.interior[k])
        solved += 1
        ok &= sol.converged
        e = regions.J[k] @ sol.x + regions.c[k] - g
        obj = 0.5 * float(e @ (w * e))
        if obj < best:
            best, best_r, best_x = obj, int(k), sol.x
    return PolytopeIKSolution(best_x, best, best_r, solved, ok)
