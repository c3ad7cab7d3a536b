"""Independent IK references for the runtime's solvers: OSQP and scipy's BVLS, region by region.

None of this shares code with ``pipeline.runtime``'s kernels. :class:`RegionIK` holds
per-region affine models s(α) = J_r α + c_r, each region's box (lo_r, hi_r), optional polytope
constraints A_r α ≤ b_r (k-means cells) and optional coupling constraints C α ≤ d shared by all
regions (coupled tendon limits). :func:`solve_osqp` solves every region's QP with OSQP (Stellato
et al., "OSQP: an operator splitting solver for quadratic programs", Math. Prog. Comp. 2020;
with polishing on it returns the exact active-set solution once it identifies the active
constraints) and keeps the best; :func:`bvls_regions` does the same for box regions with
``scipy.optimize.lsq_linear(method="bvls")`` (Stark & Parker 1995).

Each OSQP problem is scaled first, because IK in steps and metres is badly scaled (H ~ 1e-8):
α = m + h·z maps the region's bounding box onto [−1, 1]ᴾ, the objective is divided by the
largest entry of the scaled Hessian and each constraint row by its norm (osqp ≥ 1.0 API).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from pipeline.errors import IKError

__all__ = ["RegionIK", "RegionIKSolution", "bvls_regions", "solve_qp_osqp", "solve_osqp"]


@dataclass(frozen=True, eq=False)
class RegionIK:
    """First-order IK over R regions (shapes as in ``pipeline.runtime.problem``)."""

    J: np.ndarray
    c: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    A: np.ndarray | None = None
    b: np.ndarray | None = None
    C: np.ndarray | None = None
    d: np.ndarray | None = None

    def __post_init__(self) -> None:
        r, _, p = np.shape(self.J)
        for name in ("lo", "hi"):
            value = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (r, p))
            object.__setattr__(self, name, value)

    def qp(self, r: int, goal: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Region r's objective as (H (P, P), f (P,)): ½ αᵀHα + fᵀα + const."""
        e = self.c[r] - goal
        jw = self.J[r].T * w
        return jw @ self.J[r], jw @ e

    def inequalities(self, r: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Region r's constraints beyond its box, stacked as (G, h) with G α ≤ h, or None."""
        parts = [(self.A[r], self.b[r])] if self.A is not None else []
        if self.C is not None:
            parts.append((self.C, self.d))
        if not parts:
            return None
        return np.vstack([g for g, _ in parts]), np.concatenate([h for _, h in parts])


@dataclass(frozen=True, eq=False)
class RegionIKSolution:
    """The best region's α and objective, and every region's (NaN / inf where infeasible)."""

    alpha: np.ndarray
    objective: float
    region: int
    region_alpha: np.ndarray
    region_objective: np.ndarray


def solve_qp_osqp(
    H: np.ndarray,
    f: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    C: np.ndarray | None = None,
    d: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """min ½ xᵀHx + fᵀx s.t. lo ≤ x ≤ hi and C x ≤ d by OSQP; (x, value). IKError if unsolved."""
    import osqp
    from scipy import sparse

    p = f.shape[0]
    mid = 0.5 * (lo + hi)
    half = np.where(hi > lo, 0.5 * (hi - lo), 1.0)
    Hz = H * half[:, None] * half[None, :]
    fz = half * (H @ mid + f)
    scale = max(float(np.abs(Hz).max()), float(np.abs(fz).max()), 1e-300)
    rows, lower, upper = [np.eye(p)], [(lo - mid) / half], [(hi - mid) / half]
    if C is not None:
        Cz = C * half
        norm = np.linalg.norm(Cz, axis=1)
        norm = np.where(norm > 0, norm, 1.0)
        rows.append(Cz / norm[:, None])
        lower.append(np.full(C.shape[0], -np.inf))
        upper.append((d - C @ mid) / norm)
    prob = osqp.OSQP()
    prob.setup(
        P=sparse.triu(sparse.csc_matrix(Hz / scale), format="csc"),
        q=fz / scale,
        A=sparse.csc_matrix(np.vstack(rows)),
        l=np.concatenate(lower),
        u=np.concatenate(upper),
        eps_abs=1e-11,
        eps_rel=1e-11,
        max_iter=200_000,
        polishing=True,
        polish_refine_iter=20,
        verbose=False,
    )
    res = prob.solve(raise_error=False)
    if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
        raise IKError(f"OSQP did not solve the problem: status {res.info.status!r}")
    x = np.clip(mid + half * np.asarray(res.x, dtype=float), lo, hi)
    return x, float(0.5 * x @ H @ x + f @ x)


def solve_osqp(
    problem: RegionIK, goal: np.ndarray, weights: np.ndarray | None = None
) -> RegionIKSolution:
    """Every region's QP by OSQP (NaN goal entries ignored); the best region wins."""
    g = np.asarray(goal, dtype=float)
    w = np.ones(g.shape[0]) if weights is None else np.asarray(weights, dtype=float)
    w = np.where(np.isnan(g), 0.0, w)
    g = np.where(np.isnan(g), 0.0, g)
    r, _, p = problem.J.shape
    x = np.full((r, p), np.nan)
    obj = np.full(r, np.inf)
    for k in range(r):
        H, f = problem.qp(k, g, w)
        try:
            x[k], _ = solve_qp_osqp(
                H, f, problem.lo[k], problem.hi[k], *(problem.inequalities(k) or (None, None))
            )
        except IKError:
            continue  # an empty region
        e = problem.J[k] @ x[k] + problem.c[k] - g
        obj[k] = 0.5 * float(e @ (w * e))
    best = int(np.argmin(obj))
    return RegionIKSolution(x[best], float(obj[best]), best, x, obj)


def bvls_regions(
    J: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray, goal: np.ndarray, w=None
) -> tuple[np.ndarray, float, int, np.ndarray]:
    """Every box region by scipy's BVLS: (best α, best objective, best region, objectives (R,))."""
    w = np.ones(J.shape[1]) if w is None else w
    sw = np.sqrt(w)
    xs, objs = [], []
    for r in range(J.shape[0]):
        res = lsq_linear(
            sw[:, None] * J[r], sw * (goal - c[r]), bounds=(lo[r], hi[r]), method="bvls", tol=1e-15
        )
        e = J[r] @ res.x + c[r] - goal
        xs.append(res.x)
        objs.append(0.5 * e @ (w * e))
    k = int(np.argmin(objs))
    return xs[k], objs[k], k, np.array(objs)


class OSQPRegions:
    """OSQP set up once per box region, each goal only updating the linear term: the fastest
    way to run OSQP over the regions, for timing against (the benchmark's baseline)."""

    def __init__(self, J: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        import osqp
        from scipy import sparse

        self.J, self.c = J, c
        r, _, p = J.shape
        self.solvers, self.scales = [], []
        for k in range(r):
            mid, half = 0.5 * (lo[k] + hi[k]), 0.5 * (hi[k] - lo[k])
            Jz = J[k] * half  # α = mid + half z
            H = Jz.T @ Jz
            s = float(np.abs(H).max())
            prob = osqp.OSQP()
            prob.setup(
                P=sparse.triu(sparse.csc_matrix(H / s), format="csc"),
                q=np.zeros(p),
                A=sparse.csc_matrix(np.eye(p)),
                l=-np.ones(p),
                u=np.ones(p),
                eps_abs=1e-10,
                eps_rel=1e-10,
                polishing=True,
                verbose=False,
                max_iter=100_000,
            )
            self.solvers.append(prob)
            self.scales.append((mid, Jz, s))

    def best_objective(self, goal: np.ndarray) -> float:
        """The lowest region objective ½‖J α + c − g‖² [m²] for one goal (N,)."""
        best = np.inf
        for k, (mid, Jz, s) in enumerate(self.scales):
            e0 = self.J[k] @ mid + self.c[k] - goal
            self.solvers[k].update(q=Jz.T @ e0 / s)
            res = self.solvers[k].solve(raise_error=False)
            e = Jz @ res.x + e0
            best = min(best, 0.5 * float(e @ e))
        return best
