"""The first-order IK problem: everything that does not depend on the goal, built once.

For every region r the model is s(α) = J_r α + c_r, and IK is

    min_α ½ ‖W^½ (J_r α + c_r − g)‖²  s.t.  α in region r,

with W = diag(w) the coordinate weights (zero for coordinates a goal leaves out); the region
with the lowest objective wins. A region is a box lo_r ≤ α ≤ hi_r, or (k-means cells) a
polytope A_r α ≤ b_r whose bounding box is (lo_r, hi_r). In QP form the objective is

    ½ αᵀHα + (k − M g)ᵀα + ½ cᵀWc − gᵀWc + ½ gᵀWg,   H = JᵀWJ, M = JᵀW, k = JᵀWc.

:class:`IKProblem` holds those terms and the data of the kernel
:func:`pipeline.runtime.dispatch.build_problem` picked for them; a problem is built once per
bundle and weight pattern (the bundle's solver caches them) and then answers any number of
goals. Building is separate from solving, so tests can check the matrices without a solver.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.runtime.result import Solution

__all__ = ["IKProblem", "quadratic_terms"]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def quadratic_terms(
    J: np.ndarray, c: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """H = JᵀWJ (R, P, P), M = JᵀW (R, P, N), k = JᵀWc (R, P), cᵀWc (R,) and Wc (R, N)."""
    M = np.swapaxes(J, 1, 2) * weights  # (R, P, N)
    H = M @ J  # (R, P, P)
    H = 0.5 * (H + np.swapaxes(H, 1, 2))
    k = np.einsum("rpn,rn->rp", M, c)  # (R, P)
    wc = c * weights  # (R, N)
    cwc = np.einsum("rn,rn->r", wc, c)  # (R,)
    return H, M, k, cwc, wc


@dataclass(frozen=True, eq=False)
class IKProblem:
    """A first-order IK problem over R regions with the goal-independent work done.

    Attributes:
        J: Region Jacobians [m/step], shape (R, N, P).
        c: Region offsets [m], shape (R, N).
        lo: Lower corner of each region's box (bounding box for polytopes) [steps], (R, P).
        hi: Upper corner [steps], shape (R, P).
        weights: Coordinate weights w ≥ 0, shape (N,).
        H: JᵀWJ per region, shape (R, P, P).
        M: JᵀW per region, shape (R, P, N).
        k: JᵀWc per region, shape (R, P).
        cwc: cᵀWc per region, shape (R,).
        wc: Wc per region, shape (R, N).
        kernel: The box kernel that solves it (see :mod:`pipeline.runtime.dispatch`).
        data: That kernel's precomputed data.
        polytope: (A (R, m, P), b (R, m), interior (R, P)) for polytope regions, else None;
            the box kernel then solves the bounding-box relaxations.
    """

    J: np.ndarray
    c: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    weights: np.ndarray
    H: np.ndarray
    M: np.ndarray
    k: np.ndarray
    cwc: np.ndarray
    wc: np.ndarray
    kernel: str
    data: Any
    polytope: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    unit_weights: bool = False

    def __post_init__(self) -> None:
        for name in ("J", "c", "lo", "hi", "weights", "H", "M", "k", "cwc", "wc"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def shape(self) -> tuple[int, int, int]:
        """(R, N, P): regions, shape length, motors."""
        return self.J.shape  # type: ignore[return-value]

    def objective(self, region: np.ndarray, alpha: np.ndarray, goals: np.ndarray) -> tuple:
        """Residual J α + c − g [m] (B, N) and objective [m²] (B,) in the given regions (B,)."""
        resid = np.einsum("bnp,bp->bn", self.J[region], alpha)
        resid += self.c[region]
        resid -= goals
        wr = resid if self.unit_weights else resid * self.weights
        return resid, 0.5 * np.einsum("bn,bn->b", resid, wr)

    def solution(
        self,
        goals: np.ndarray,
        alpha: np.ndarray,
        region: np.ndarray,
        converged: np.ndarray | None = None,
    ) -> Solution:
        """The solution at α (B, P) in the given regions (B,), its objective and residual
        recomputed from the model itself, for goals (B, N); ``converged`` (B,) where an
        iterative kernel may stop at its limit (None: every goal solved exactly)."""
        resid, obj = self.objective(region, alpha, goals)
        ok = np.ones(goals.shape[0], dtype=bool) if converged is None else converged
        return Solution(alpha, region, resid, obj, ok)
