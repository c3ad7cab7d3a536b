"""First-order IK over regions as a problem object, for any backend to solve.

:class:`RegionIK` holds per-region affine models s(α) = J_r α + c_r, each region's box
(lo_r, hi_r), optional polytope constraints A_r α ≤ b_r (k-means cells) and optional coupling
constraints C α ≤ d shared by all regions (coupled tendon limits). :meth:`RegionIK.qp` gives
the region's QP for a goal, ½ αᵀHα + fᵀα + const with H = JᵀWJ, f = JᵀW(c − g), so tests can
check the matrices without solving.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RegionIK", "RegionIKSolution"]


@dataclass(frozen=True, eq=False)
class RegionIK:
    """First-order IK over R regions.

    Attributes:
        J: Region Jacobians [m/step], shape (R, N, P).
        c: Region offsets [m], shape (R, N).
        lo: Lower region bounds [steps], shape (R, P).
        hi: Upper region bounds [steps], shape (R, P).
        A: Region polytopes A_r α ≤ b_r, shape (R, m, P), or None.
        b: Their bounds, shape (R, m), or None.
        C: Coupling constraints C α ≤ d for every region, shape (q, P), or None.
        d: Their bounds, shape (q,), or None.
    """

    J: np.ndarray
    c: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    A: np.ndarray | None = None
    b: np.ndarray | None = None
    C: np.ndarray | None = None
    d: np.ndarray | None = None

    def __post_init__(self) -> None:
        J = np.asarray(self.J, dtype=float)
        if J.ndim != 3:
            raise ValueError(f"J must have shape (R, N, P), got {J.shape}")
        r, n, p = J.shape
        object.__setattr__(self, "J", J)
        object.__setattr__(self, "c", np.asarray(self.c, dtype=float))
        for name in ("lo", "hi"):
            object.__setattr__(
                self, name, np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (r, p))
            )
        if self.c.shape != (r, n):
            raise ValueError(f"c must have shape {(r, n)}, got {self.c.shape}")
        if np.any(self.lo > self.hi):
            raise ValueError("every region needs lo ≤ hi")
        if (self.A is None) != (self.b is None) or (self.C is None) != (self.d is None):
            raise ValueError("give A with b, and C with d")
        if self.A is not None and (
            np.shape(self.A)[::2] != (r, p) or np.shape(self.b) != np.shape(self.A)[:2]
        ):
            raise ValueError(f"A must have shape (R={r}, m, P={p}) and b (R, m)")
        if self.C is not None and (
            np.shape(self.C)[1] != p or np.shape(self.d) != (np.shape(self.C)[0],)
        ):
            raise ValueError(f"C must have shape (q, P={p}) and d (q,)")

    @property
    def boxes_only(self) -> bool:
        """True when every region is just its box."""
        return self.A is None and self.C is None

    def qp(
        self, r: int, goal: np.ndarray, weights: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Region r's objective as (H (P, P), f (P,), const): ½ αᵀHα + fᵀα + const."""
        w = np.ones(self.J.shape[1]) if weights is None else np.asarray(weights, dtype=float)
        e = self.c[r] - np.where(w > 0, goal, 0.0)
        jw = self.J[r].T * w
        return jw @ self.J[r], jw @ e, 0.5 * float(e @ (w * e))

    def inequalities(self, r: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Region r's constraints beyond its box, stacked as (G, h) with G α ≤ h, or None."""
        parts = [(np.asarray(self.A[r]), np.asarray(self.b[r]))] if self.A is not None else []
        if self.C is not None:
            parts.append((np.asarray(self.C), np.asarray(self.d)))
        if not parts:
            return None
        return np.vstack([g for g, _ in parts]), np.concatenate([h for _, h in parts])


@dataclass(frozen=True, eq=False)
class RegionIKSolution:
    """One goal's solution over all regions.

    Attributes:
        alpha: Best motor positions [steps], shape (P,).
        objective: ½‖W^½(J α + c − g)‖² at alpha [m²].
        region: Winning region.
        region_alpha: Each region's own optimum [steps], shape (R, P) (NaN if infeasible).
        region_objective: Each region's optimal objective [m²], shape (R,) (inf if infeasible).
    """

    alpha: np.ndarray
    objective: float
    region: int
    region_alpha: np.ndarray
    region_objective: np.ndarray
