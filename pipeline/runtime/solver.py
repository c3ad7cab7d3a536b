"""IK for a :class:`~pipeline.runtime.model.LocalPolyModel`: everything precomputed at load.

:class:`ModelSolver` is built once from a model (at bundle load) and then answers goals:

* **first order, box regions** (``grid``, ``tree``): the exact solver of
  :mod:`pipeline.runtime.first_order` on the model's own affine terms, vectorised over
  regions and goals (closed form for P = 2);
* **first order, k-means regions**: exact branch and bound over the Voronoi cells
  (:mod:`pipeline.runtime.polytope`), bounded by each cell's bounding box;
* **higher order**: a first-order start from every region's model linearised at the region's
  centre, then projected Levenberg–Marquardt (:mod:`pipeline.runtime.higher_order`) inside the
  region chosen by ``policy``: ``"tree"`` (the stored selector's pick, O(depth)),
  ``"first_order"`` (the first-order solution's region) or ``"best"`` (the ``best_k`` regions
  with the lowest first-order objective, keeping the best refined one). The selector is
  grown on whole shape vectors, so under ``"tree"`` a partial goal (markers left out, zero
  weights, a tip point) is answered as under ``"best"``.

Problems for goals that leave markers out (NaN) or carry weights are built on first use and
cached; the cache is guarded by a lock, and all arrays are read-only, so a solver can be
shared between threads.

numpy and the standard library only.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from pipeline.errors import IKError
from pipeline.runtime.first_order import (
    FirstOrderProblem,
    build_first_order,
    solve_first_order,
    solve_one,
    solve_regions,
)
from pipeline.runtime.higher_order import POLICIES, refine
from pipeline.runtime.model import LocalPolyModel
from pipeline.runtime.polytope import PolytopeRegions, solve_polytope_regions
from pipeline.runtime.regions import RegionConstraints, region_constraints

__all__ = ["RawSolution", "ModelSolver"]

_CACHE_MAX = 64


@dataclass(frozen=True, eq=False)
class RawSolution:
    """A solve's arrays before they become a result.

    Attributes:
        alpha: Motor positions [steps], shape (B, P).
        region: Region per goal, shape (B,).
        residual: s(α) − g [m] (0 where the weight is 0), shape (B, N).
        objective: ½ Σ w (s(α) − g)² [m²], shape (B,).
        converged: False where an iterative method stopped at its limit, shape (B,).
    """

    alpha: np.ndarray
    region: np.ndarray
    residual: np.ndarray
    objective: np.ndarray
    converged: np.ndarray


class ModelSolver:
    """IK over one model's regions (see the module docstring).

    Args:
        model: The model.
        policy: Region choice for higher-order models: one of :data:`POLICIES`.
        best_k: Regions refined by the ``"best"`` policy.
    """

    def __init__(self, model: LocalPolyModel, policy: str = "tree", best_k: int = 3) -> None:
        if policy not in POLICIES:
            raise IKError(f"unknown region policy {policy!r}; use one of {list(POLICIES)}")
        if policy == "tree" and model.order > 1 and model.selector is None:
            policy = "first_order"
        self.model = model
        self.policy = policy
        self.best_k = max(1, int(best_k))
        self.constraints: RegionConstraints = region_constraints(model.partition)
        r = model.n_regions
        if model.order == 1:
            J, c = model.first_order_terms()
        else:  # linearise every region's polynomial at its centre
            idx = np.arange(r)
            J = model.jacobian(self.constraints.interior, region=idx)  # (R, N, P)
            c = model.predict(self.constraints.interior, region=idx) - np.einsum(
                "rnp,rp->rn", J, self.constraints.interior
            )
        self.J, self.c = J, c
        for a in (self.J, self.c):
            a.setflags(write=False)
        self._full = build_first_order(J, c, self.constraints.lo, self.constraints.hi)
        self._ones = np.ones(J.shape[1])
        self._ones.setflags(write=False)
        k = self.constraints
        self._regions = (
            None if k.is_box else PolytopeRegions(J, c, k.A, k.b, k.lo, k.hi, k.interior)
        )
        self._problems: dict[bytes, FirstOrderProblem] = {}
        self._lock = threading.Lock()

    @property
    def exact(self) -> bool:
        """True when solves are exact (first order, box or polytope regions)."""
        return self.model.order == 1

    def problem(self, weights: np.ndarray | None) -> FirstOrderProblem:
        """The first-order problem for coordinate weights (N,) (zeros leave coordinates out; None: all ones)."""
        if weights is None or np.all(weights == 1.0):
            return self._full
        key = weights.tobytes()
        with self._lock:
            hit = self._problems.get(key)
        if hit is None:
            hit = build_first_order(
                self.J, self.c, self.constraints.lo, self.constraints.hi, weights
            )
            with self._lock:
                if len(self._problems) >= _CACHE_MAX:
                    self._problems.clear()
                self._problems[key] = hit
        return hit

    def solve_one(
        self, goal: np.ndarray, weights: np.ndarray | None
    ) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
        """One checked goal (NaN replaced; weights (N,), None for all ones): (α, region, residual, objective, converged)."""
        pb = self.problem(weights)
        if self.model.order == 1 and self.constraints.is_box:
            alpha, region, resid, obj = solve_one(pb, goal)
            return alpha, region, resid, obj, True
        if weights is None:
            weights = self._ones
        if self.model.order == 1:
            return self._polytope(goal, weights)
        return self._higher(pb, goal, weights)

    def solve_many(self, goals: np.ndarray, weights: np.ndarray | None) -> RawSolution:
        """Checked goals (B, N) with weights (B, N) (None: all ones); vectorised where the model allows."""
        b = goals.shape[0]
        if self.model.order == 1 and self.constraints.is_box:
            if weights is None or np.all(weights == weights[0]):
                s = solve_first_order(self.problem(None if weights is None else weights[0]), goals)
                return RawSolution(
                    s.alpha, s.region, s.residual, s.objective, np.ones(b, dtype=bool)
                )
            alpha = np.empty((b, self.J.shape[2]))
            region = np.empty(b, dtype=np.int64)
            resid = np.empty_like(goals)
            obj = np.empty(b)
            rows, inverse = np.unique(weights, axis=0, return_inverse=True)
            for k, w in enumerate(rows):
                sel = np.flatnonzero(inverse.ravel() == k)
                s = solve_first_order(self.problem(w), goals[sel])
                alpha[sel], region[sel], resid[sel], obj[sel] = (
                    s.alpha,
                    s.region,
                    s.residual,
                    s.objective,
                )
            return RawSolution(alpha, region, resid, obj, np.ones(b, dtype=bool))
        if weights is None:
            weights = np.broadcast_to(self._ones, goals.shape)
        parts = [self.solve_one(goals[i], weights[i]) for i in range(b)]
        return RawSolution(
            np.array([p[0] for p in parts]),
            np.array([p[1] for p in parts], dtype=np.int64),
            np.array([p[2] for p in parts]),
            np.array([p[3] for p in parts]),
            np.array([p[4] for p in parts], dtype=bool),
        )

    def _polytope(
        self, goal: np.ndarray, w: np.ndarray
    ) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
        sol = solve_polytope_regions(self._regions, goal, w, self.problem(w))
        resid = self.J[sol.region] @ sol.alpha + self.c[sol.region] - goal
        return sol.alpha, sol.region, np.where(w > 0, resid, 0.0), sol.objective, sol.converged

    def _higher(
        self, pb: FirstOrderProblem, goal: np.ndarray, w: np.ndarray
    ) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
        starts, lin_obj = solve_regions(pb, goal)  # each region's first-order optimum, (R, P), (R,)
        policy = self.policy
        if policy == "tree" and not np.all(w > 0):
            # The selector was grown on whole shape vectors: a partial goal (some markers, a
            # tip point) would walk it on missing features, so refine the best few regions.
            policy = "best"
        if policy == "tree":
            candidates = [int(self.model.select_region(goal))]
        elif policy == "first_order":
            candidates = [int(np.argmin(lin_obj))]
        else:
            candidates = [int(r) for r in np.argsort(lin_obj, kind="stable")[: self.best_k]]
        best = None
        for r in candidates:
            out = self.refine_in(r, goal, w, starts[r])
            if best is None or out[3] < best[3]:
                best = out
        return best

    def refine_in(
        self, r: int, goal: np.ndarray, w: np.ndarray, start: np.ndarray
    ) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
        """Projected LM with region r's polynomial from ``start``: (α, r, residual, objective, converged)."""
        m = self.model
        k = self.constraints
        shape = {"box": (k.lo[r], k.hi[r])} if k.is_box else {"polytope": k.polytope(r)}
        out = refine(
            lambda a: m.predict(a, region=r),
            lambda a: m.jacobian(a, region=r),
            goal,
            start,
            weights=w,
            **shape,
        )
        return out.alpha, r, np.where(w > 0, out.residual, 0.0), out.objective, out.converged
