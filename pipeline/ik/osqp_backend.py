"""The OSQP backend: one convex QP per region, as the original work solved IK.

OSQP (Stellato et al., "OSQP: an operator splitting solver for quadratic programs", Math.
Prog. Comp. 2020) solves  min ½ xᵀPx + qᵀx  s.t.  l ≤ A x ≤ u  by ADMM; with polishing on it
returns the exact active-set solution when it identifies the active constraints. It takes
general linear constraints, so this backend handles box regions, polytope regions (k-means
cells) and extra coupling constraints such as coupled tendon limits, C α ≤ d.

Each problem is scaled before OSQP sees it, because IK in steps and metres is badly scaled
(H ~ 1e-8): α = m + h·z maps the region's bounding box onto [−1, 1]ᴾ, the objective is divided
by the largest entry of the scaled Hessian and each constraint row by its norm. Uses the
osqp ≥ 1.0 API. Fit time / optional: the numpy-only runtime never imports this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import IKError

__all__ = ["OSQPSettings", "solve_qp_osqp"]


@dataclass(frozen=True)
class OSQPSettings:
    """OSQP settings for exact answers: tight tolerances, polishing on."""

    eps_abs: float = 1e-11
    eps_rel: float = 1e-11
    max_iter: int = 200_000
    polishing: bool = True
    polish_refine_iter: int = 20

    def __post_init__(self) -> None:
        if self.eps_abs <= 0 or self.eps_rel <= 0 or self.max_iter < 1:
            raise ValueError("OSQP tolerances must be > 0 and max_iter ≥ 1")


def solve_qp_osqp(
    H: np.ndarray,
    f: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    C: np.ndarray | None = None,
    d: np.ndarray | None = None,
    settings: OSQPSettings | None = None,
) -> tuple[np.ndarray, float]:
    """Solve min ½ xᵀHx + fᵀx s.t. lo ≤ x ≤ hi and C x ≤ d with OSQP.

    Args:
        H: Symmetric PSD Hessian, shape (P, P).
        f: Linear term, shape (P,).
        lo: Lower bounds (finite), shape (P,).
        hi: Upper bounds (finite), shape (P,).
        C: Extra inequality rows, shape (m, P), or None.
        d: Their bounds, shape (m,).
        settings: Solver settings; default :class:`OSQPSettings`.

    Returns:
        The minimiser, shape (P,), and ½ xᵀHx + fᵀx there.

    Raises:
        IKError: OSQP did not report a solution (infeasible constraints, iteration limit).
    """
    import osqp
    from scipy import sparse

    s = settings or OSQPSettings()
    H, f, lo, hi = (np.asarray(v, dtype=float) for v in (H, f, lo, hi))
    p = f.shape[0]
    mid = 0.5 * (lo + hi)
    half = np.where(hi > lo, 0.5 * (hi - lo), 1.0)
    Hz = H * half[:, None] * half[None, :]
    fz = half * (H @ mid + f)
    scale = max(float(np.abs(Hz).max()), float(np.abs(fz).max()), 1e-300)
    rows = [np.eye(p)]
    lower = [(lo - mid) / half]
    upper = [(hi - mid) / half]
    if C is not None:
        C, d = np.atleast_2d(np.asarray(C, dtype=float)), np.asarray(d, dtype=float)
        Cz = C * half
        norm = np.linalg.norm(Cz, axis=1)
        norm = np.where(norm > 0, norm, 1.0)
        rows.append(Cz / norm[:, None])
        lower.append(np.full(C.shape[0], -np.inf))
        upper.append((d - C @ mid) / norm)
    prob = osqp.OSQP()
    try:
        prob.setup(
            P=sparse.triu(sparse.csc_matrix(Hz / scale), format="csc"),
            q=fz / scale,
            A=sparse.csc_matrix(np.vstack(rows)),
            l=np.concatenate(lower),
            u=np.concatenate(upper),
            eps_abs=s.eps_abs,
            eps_rel=s.eps_rel,
            max_iter=s.max_iter,
            polishing=s.polishing,
            polish_refine_iter=s.polish_refine_iter,
            verbose=False,
        )
        res = prob.solve(raise_error=False)
    except ValueError as e:
        raise IKError(f"OSQP rejected the problem ({e}); check the constraint shapes") from e
    if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
        raise IKError(
            f"OSQP did not solve the problem: status {res.info.status!r}; check that the constraints are feasible"
        )
    x = mid + half * np.asarray(res.x, dtype=float)
    x = np.clip(x, lo, hi)
    return x, float(0.5 * x @ H @ x + f @ x)
