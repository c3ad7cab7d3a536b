"""Exact solvers for stacks of box-constrained convex quadratic programs.

Each problem is  min ½ xᵀHx + fᵀx  s.t.  lo ≤ x ≤ hi  with H symmetric positive
semi-definite (H = JᵀWJ in IK), stacked along a leading axis of size M. Two exact methods:

* ``enumerate``: the optimum of a convex QP lies in the relative interior of one face of the
  box, where it minimises the quadratic over that face's affine hull. Every face (each variable
  free, at ``lo`` or at ``hi``: 3^P faces) gives one candidate; the feasible candidate with the
  lowest objective is the optimum. Singular reduced Hessians use the pseudo-inverse, which is
  still exact: the linear system is consistent for H = JᵀWJ, and a minimiser set leaving the
  box meets a lower face, whose candidate is then optimal. Cost grows as 3^P; use it for P ≤ 4.
* ``active_set``: the primal active-set method (Nocedal & Wright, *Numerical Optimization*,
  2nd ed., Alg. 16.3) run in lock-step over the stack. It adds one blocking bound per step and
  releases the bound with the most negative multiplier, so it terminates after finitely many
  steps on non-degenerate problems; a problem still running at ``max_iter`` is flagged.

numpy and the standard library only.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = [
    "BoxQPSolution",
    "faces",
    "free_sets",
    "solve_box_qp",
    "solve_box_qp_pd",
    "ENUMERATE_MAX_P",
]

ENUMERATE_MAX_P = 4
"""Largest P for which ``method="auto"`` enumerates faces."""


@dataclass(frozen=True, eq=False)
class BoxQPSolution:
    """Solutions of a stack of box QPs.

    Attributes:
        x: Minimisers, shape (M, P).
        value: ½ xᵀHx + fᵀx at x, shape (M,).
        converged: False where an iterative method hit its iteration limit, shape (M,).
    """

    x: np.ndarray
    value: np.ndarray
    converged: np.ndarray


@lru_cache(maxsize=8)
def faces(p: int) -> np.ndarray:
    """All faces of a P-box: entry −1 (at lo), 0 (free) or +1 (at hi), shape (3^P, P), int8."""
    out = np.array(list(itertools.product((0, -1, 1), repeat=p)), dtype=np.int8).reshape(-1, p)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def free_sets(p: int) -> np.ndarray:
    """All subsets of free variables, shape (2^P, P), bool; row 0 is all free."""
    out = np.array(list(itertools.product((True, False), repeat=p)), dtype=bool).reshape(-1, p)
    out.setflags(write=False)
    return out


def _quad(H: np.ndarray, f: np.ndarray, x: np.ndarray) -> np.ndarray:
    return 0.5 * np.einsum("...p,...pq,...q->...", x, H, x) + np.einsum("...p,...p->...", f, x)


def _masked_pinv(H: np.ndarray, free: np.ndarray) -> np.ndarray:
    """H_SS⁺ embedded in a P×P matrix (zeros outside the free set S), batched. H (M,P,P), free (M,P)."""
    both = free[..., :, None] & free[..., None, :]
    return np.linalg.pinv(np.where(both, H, 0.0), hermitian=True)


def _tolerance(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return 1e-9 * np.maximum(hi - lo, 1e-300)


def _enumerate(H: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> BoxQPSolution:
    m, p = f.shape
    fc = faces(p)  # (K, P)
    tol = _tolerance(lo, hi)
    best_x = np.empty((m, p))
    best_v = np.full(m, np.inf)
    for free in free_sets(p):
        pinv = _masked_pinv(H, np.broadcast_to(free, (m, p)))  # (M, P, P)
        for face in fc[np.all((fc == 0) == free, axis=1)]:
            v = np.where(face < 0, lo, hi) * ~free  # fixed values, zero on free: (M, P)
            x = v - np.einsum("mpq,mq->mp", pinv, f + np.einsum("mpq,mq->mp", H, v))
            ok = np.all((x >= lo - tol) & (x <= hi + tol), axis=1)
            x = np.clip(x, lo, hi)
            val = np.where(ok, _quad(H, f, x), np.inf)
            better = val < best_v
            best_v = np.where(better, val, best_v)
            best_x[better] = x[better]
    return BoxQPSolution(best_x, best_v, np.ones(m, dtype=bool))


def _active_set(
    H: np.ndarray,
    f: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    x0: np.ndarray | None,
    max_iter: int,
) -> BoxQPSolution:
    m, p = f.shape
    x = np.clip(0.5 * (lo + hi) if x0 is None else np.asarray(x0, dtype=float), lo, hi)
    x = np.array(np.broadcast_to(x, (m, p)))
    at_lo = np.zeros((m, p), dtype=bool)
    at_hi = np.zeros((m, p), dtype=bool)
    done = np.zeros(m, dtype=bool)
    rows = np.arange(m)
    for _ in range(max_iter):
        run = ~done
        if not run.any():
            break
        g = np.einsum("mpq,mq->mp", H, x) + f
        free = ~(at_lo | at_hi)
        pinv = _masked_pinv(H, free)
        gf = np.where(free, g, 0.0)
        d = -np.einsum("mpq,mq->mp", pinv, gf)
        # Zero curvature with a gradient outside range(H_FF): descend along the null space.
        hd = np.einsum("mpq,mq->mp", H, d)
        resid = np.where(free, hd + gf, 0.0)
        scale = np.abs(np.einsum("mpq,mq->mp", np.abs(H), np.abs(x))) + np.abs(f) + 1e-300
        newton = np.all(np.abs(resid) <= 1e-9 * scale, axis=1)
        d = np.where(newton[:, None], d, -resid)
        d = np.where(free, d, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(d < 0, (lo - x) / d, np.where(d > 0, (hi - x) / d, np.inf))
        ratio = np.where(free, np.maximum(ratio, 0.0), np.inf)
        block = np.argmin(ratio, axis=1)
        t_block = ratio[rows, block]
        t = np.where(newton, np.minimum(1.0, t_block), t_block)
        t = np.where(run & np.isfinite(t), t, 0.0)
        x = np.clip(x + t[:, None] * d, lo, hi)
        blocked = run & (t_block <= t) & np.isfinite(t_block) & (np.abs(d[rows, block]) > 0)
        neg = d[rows, block] < 0
        at_lo[rows[blocked & neg], block[blocked & neg]] = True
        at_hi[rows[blocked & ~neg], block[blocked & ~neg]] = True
        x = np.where(at_lo, lo, np.where(at_hi, hi, x))
        # At a face minimiser: check the multipliers of the bounds held.
        stat = run & ~blocked
        if stat.any():
            g = np.einsum("mpq,mq->mp", H, x) + f
            lam = np.where(at_lo, g, np.where(at_hi, -g, np.inf))  # must be ≥ 0
            lam = np.where(lam < -1e-12 * scale, lam, np.inf)
            worst = np.argmin(lam, axis=1)
            release = stat & np.isfinite(lam[rows, worst])
            done |= stat & ~release
            at_lo[rows[release], worst[release]] = False
            at_hi[rows[release], worst[release]] = False
    return BoxQPSolution(x, _quad(H, f, x), done)


def solve_box_qp(
    H: np.ndarray,
    f: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    method: str = "auto",
    x0: np.ndarray | None = None,
    max_iter: int | None = None,
) -> BoxQPSolution:
    """Solve M box-constrained convex QPs at once.

    Args:
        H: Hessians, symmetric PSD, shape (M, P, P).
        f: Linear terms, shape (M, P).
        lo: Lower bounds, shape (M, P) or (P,).
        hi: Upper bounds, shape (M, P) or (P,); lo ≤ hi.
        method: ``"enumerate"``, ``"active_set"`` or ``"auto"`` (enumerate for P ≤ 4).
        x0: Starting points for ``active_set`` (clipped into the box), shape (M, P) or (P,).
        max_iter: Iteration limit for ``active_set`` (default 10 P + 20).

    Returns:
        The minimisers, their objective values and a convergence flag per problem.
    """
    H = np.asarray(H, dtype=float)
    f = np.asarray(f, dtype=float)
    if f.ndim != 2 or H.shape != f.shape + (f.shape[1],):
        raise ValueError(f"H must have shape (M, P, P) and f (M, P); got {H.shape} and {f.shape}")
    lo = np.broadcast_to(np.asarray(lo, dtype=float), f.shape)
    hi = np.broadcast_to(np.asarray(hi, dtype=float), f.shape)
    if np.any(lo > hi):
        raise ValueError("every lower bound must be at most its upper bound")
    p = f.shape[1]
    if method == "auto":
        method = "enumerate" if p <= ENUMERATE_MAX_P else "active_set"
    if method == "enumerate":
        return _enumerate(H, f, lo, hi)
    if method == "active_set":
        return _active_set(H, f, lo, hi, x0, 10 * p + 20 if max_iter is None else max_iter)
    raise ValueError(f"unknown method {method!r}; use 'auto', 'enumerate' or 'active_set'")


def solve_box_qp_pd(
    H: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iter: int | None = None
) -> np.ndarray:
    """One box QP with H positive definite (a damped Gauss–Newton step), by primal active set.

    The latency path for Levenberg–Marquardt: plain ``np.linalg.solve`` on the free block,
    no stacking. Falls back to the stacked solver if H is singular or the limit is hit.

    Args:
        H: Positive-definite Hessian, shape (P, P).
        f: Linear term, shape (P,).
        lo, hi: Bounds, shape (P,), lo ≤ hi.
        max_iter: Iteration limit (default 10 P + 20).

    Returns:
        The minimiser, shape (P,).
    """
    p = f.shape[0]
    try:
        x = np.linalg.solve(H, -f)  # the common case: the unconstrained minimiser is inside
        if np.all((x >= lo) & (x <= hi)):
            return x
    except np.linalg.LinAlgError:
        pass
    x = np.clip(np.zeros(p), lo, hi)
    fixed = np.zeros(p, dtype=np.int8)  # −1 at lo, +1 at hi, 0 free
    try:
        for _ in range(10 * p + 20 if max_iter is None else max_iter):
            free = fixed == 0
            target = x.copy()
            if free.any():
                hf = H[np.ix_(free, free)]
                target[free] = np.linalg.solve(hf, -(f[free] + H[np.ix_(free, ~free)] @ x[~free]))
            d = target - x
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(d < 0, (lo - x) / d, np.where(d > 0, (hi - x) / d, np.inf))
            ratio = np.where(free, np.maximum(ratio, 0.0), np.inf)
            j = int(np.argmin(ratio))
            if ratio[j] < 1.0:
                x = x + ratio[j] * d
                fixed[j] = -1 if d[j] < 0 else 1
                x[j] = lo[j] if d[j] < 0 else hi[j]
                continue
            x = target
            g = H @ x + f
            lam = np.where(fixed < 0, g, np.where(fixed > 0, -g, np.inf))
            k = int(np.argmin(lam))
            if not lam[k] < -1e-12 * (np.abs(H[k]) @ np.abs(x) + abs(f[k]) + 1e-300):
                return np.clip(x, lo, hi)
            fixed[k] = 0
    except np.linalg.LinAlgError:
        pass
    return solve_box_qp(H[None], f[None], lo[None], hi[None], method="active_set").x[0]
