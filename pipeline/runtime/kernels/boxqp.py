"""Exact box-constrained convex QPs by face enumeration, stacked along a leading axis.

Each problem is  min ½ xᵀHx + fᵀx  s.t.  lo ≤ x ≤ hi  with H symmetric positive
semi-definite. The optimum of a convex QP lies in the relative interior of one face of the box
(each variable free, at ``lo`` or at ``hi``: 3^P faces), where it minimises the quadratic over
that face's affine hull. With S the fixed variables of a face, v their values (zero on the free
ones) and X = H_FF⁺ embedded in a P×P matrix (zeros outside the free set F), the face's
minimiser is

    x = v − X (f + H v).

The feasible candidate with the lowest objective is the optimum. Singular reduced Hessians use
the pseudo-inverse, which stays exact: the linear system is consistent when f lies in the
range of H (as for least squares, H = JᵀWJ, f ∈ range Jᵀ), and a minimiser set leaving the
box meets a lower face, whose candidate is then optimal.

Two forms of the same candidates serve solvers that see many right-hand sides:

* :func:`face_operators` gives every face's (X, v), so a family of problems sharing H and the
  box evaluates candidates without factorising again;
* :func:`unconstrained_faces` (H positive definite) writes each candidate as an affine map of
  the unconstrained minimiser u = −H⁻¹f, x = Π u + β with Π = XH, β = (I − XH) v, together
  with the scaled excess Lᵀ(x − u)/√2 (H = LLᵀ), whose squares sum to the candidate's value
  above the unconstrained minimum: P numbers in, no products with long vectors.

:func:`solve_box_qp` solves a stack directly. Enumeration costs 3^P candidates; beyond
:data:`ENUMERATE_MAX_P` each problem goes to the active-set method of
:mod:`pipeline.runtime.kernels.polytope` instead.

numpy and the standard library only; nothing here knows about IK.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pipeline.runtime.kernels.polytope import solve_polytope_qp

__all__ = [
    "BoxQPSolution",
    "ENUMERATE_MAX_P",
    "face_operators",
    "faces",
    "solve_box_qp",
    "unconstrained_faces",
]

ENUMERATE_MAX_P = 5
"""Largest P whose faces are enumerated (3^5 = 243 candidates per problem)."""


@dataclass(frozen=True, eq=False)
class BoxQPSolution:
    """Solutions of a stack of M box QPs.

    Attributes:
        x: Minimisers, shape (M, P).
        value: ½ xᵀHx + fᵀx at x, shape (M,).
        converged: False where the active-set method hit its iteration limit, shape (M,).
    """

    x: np.ndarray
    value: np.ndarray
    converged: np.ndarray


@lru_cache(maxsize=8)
def faces(p: int) -> np.ndarray:
    """All faces of a P-box: entry −1 (at lo), 0 (free) or +1 (at hi), shape (3^P, P), int8.

    Row 0 is the interior (every variable free).
    """
    out = np.array(list(itertools.product((0, -1, 1), repeat=p)), dtype=np.int8).reshape(-1, p)
    out.setflags(write=False)
    return out


def face_operators(H: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every face's pseudo-inverse and fixed values, for stacks sharing H and the box.

    Args:
        H: Hessians, symmetric PSD, shape (M, P, P).
        lo, hi: Bounds, shape (M, P).

    Returns:
        X = H_FF⁺ embedded, shape (M, K, P, P), and v (bounds on the fixed variables, zero on
        the free ones), shape (M, K, P), K = 3^P in the order of :func:`faces`; face k's
        minimiser is v_k − X_k (f + H v_k).
    """
    m, p = lo.shape
    fc = faces(p)
    X = np.empty((m, len(fc), p, p))
    free = fc == 0  # (K, P)
    for mask in np.unique(free, axis=0):
        both = mask[:, None] & mask[None, :]
        pinv = np.linalg.pinv(np.where(both, H, 0.0), hermitian=True)  # (M, P, P)
        X[:, np.all(free == mask, axis=1)] = pinv[:, None]
    v = np.where(fc < 0, lo[:, None, :], np.where(fc > 0, hi[:, None, :], 0.0))
    return X, v


def unconstrained_faces(
    H: np.ndarray, lo: np.ndarray, hi: np.ndarray, a: np.ndarray | None = None
) -> np.ndarray:
    """Each face's minimiser and scaled excess as affine maps of the unconstrained minimiser.

    Args:
        H: Positive-definite Hessians, shape (M, P, P).
        lo, hi: Bounds, shape (M, P).
        a: Least-squares factors with H = aᵀa, shape (M, N, P), or None. Given, the maps come
            from the pseudo-inverses of a's columns (Π's free rows a_F⁺a) and its QR (Lᵀ = R)
            rather than from H, whose condition number is a's squared.

    Returns:
        Maps, shape (M, K, 2P, P + 1): for u the unconstrained minimiser and u1 = (u, 1),
        ``maps @ u1`` stacks face k's minimiser x (first P rows) and Lᵀ(x − u)/√2 (last P
        rows), so ½(x − u)ᵀH(x − u) is the sum of squares of the last P entries.
    """
    m, p = lo.shape
    if a is None:
        X, v = face_operators(H, lo, hi)
        pi = X @ H[:, None]  # (M, K, P, P)
        upper = np.swapaxes(np.linalg.cholesky(H), 1, 2)
    else:
        fc = faces(p)
        v = np.where(fc < 0, lo[:, None, :], np.where(fc > 0, hi[:, None, :], 0.0))
        pi = np.zeros((m, len(fc), p, p))
        free = fc == 0  # (K, P)
        for mask in np.unique(free, axis=0):
            if mask.any():
                rows = np.zeros((m, p, p))
                rows[:, mask] = np.linalg.pinv(a[:, :, mask]) @ a  # (M, |F|, P)
                pi[:, np.all(free == mask, axis=1)] = rows[:, None]
        upper = np.linalg.qr(a, mode="r")  # (M, P, P)
    beta = v - np.einsum("mkpq,mkq->mkp", pi, v)
    lt = upper[:, None] / np.sqrt(2.0)  # (M, 1, P, P)
    eye = np.eye(p)
    excess = lt @ (pi - eye)  # x − u = (Π − I) u + β
    out = np.empty((m, pi.shape[1], 2 * p, p + 1))
    out[:, :, :p, :p], out[:, :, :p, p] = pi, beta
    out[:, :, p:, :p], out[:, :, p:, p] = excess, np.einsum("mkpq,mkq->mkp", lt, beta)
    return out


def _tolerance(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return 1e-9 * np.maximum(hi - lo, 1e-300)


def solve_box_qp(H: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> BoxQPSolution:
    """Solve M box-constrained convex QPs at once, exactly.

    Args:
        H: Hessians, symmetric PSD, shape (M, P, P).
        f: Linear terms, shape (M, P) (in the range of H where H is singular).
        lo: Lower bounds, shape (M, P) or (P,).
        hi: Upper bounds, shape (M, P) or (P,); lo ≤ hi.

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
    m, p = f.shape
    if p > ENUMERATE_MAX_P:
        return _one_by_one(H, f, lo, hi)
    X, v = face_operators(H, lo, hi)
    x = v - np.einsum("mkpq,mkq->mkp", X, f[:, None] + np.einsum("mpq,mkq->mkp", H, v))
    tol = _tolerance(lo, hi)[:, None]
    ok = np.all((x >= lo[:, None] - tol) & (x <= hi[:, None] + tol), axis=2)  # (M, K)
    x = np.clip(x, lo[:, None], hi[:, None])
    val = 0.5 * np.einsum("mkp,mpq,mkq->mk", x, H, x) + np.einsum("mp,mkp->mk", f, x)
    best = np.argmin(np.where(ok, val, np.inf), axis=1)
    rows = np.arange(m)
    return BoxQPSolution(x[rows, best], val[rows, best], np.ones(m, dtype=bool))


def _one_by_one(H: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> BoxQPSolution:
    """Large P: each problem by the polytope active-set method, the box as 2P rows."""
    m, p = f.shape
    eye = np.eye(p)
    A = np.vstack([eye, -eye])
    x, value, ok = np.empty((m, p)), np.empty(m), np.empty(m, dtype=bool)
    for i in range(m):
        start = np.clip(np.zeros(p), lo[i], hi[i])
        sol = solve_polytope_qp(H[i], f[i], A, np.concatenate([hi[i], -lo[i]]), x0=start)
        x[i], value[i], ok[i] = np.clip(sol.x, lo[i], hi[i]), sol.value, sol.converged
    return BoxQPSolution(x, value, ok)
