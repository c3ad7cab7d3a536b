"""IK for a :class:`~pipeline.runtime.model.LocalPolyModel`: everything precomputed at load.

:class:`ModelSolver` is built once from a model (at bundle load) and then answers goals:

* **first order**: the model's own affine terms become an
  :class:`~pipeline.runtime.problem.IKProblem`, solved exactly by the kernel
  :mod:`pipeline.runtime.dispatch` picks (box regions, or k-means cells by branch and bound);
* **higher order**: projected Levenberg–Marquardt (:mod:`pipeline.runtime.higher_order`)
  inside the region chosen by ``policy``: ``"tree"`` (the stored selector's pick, O(depth)),
  ``"first_order"`` (the region of the first-order solution of every region's polynomial
  linearised at its centre) or ``"best"`` (the ``best_k`` regions with the lowest such
  first-order objective, keeping the best refined one). The selector is grown on whole shape
  vectors, so under ``"tree"`` a partial goal (markers left out, zero weights, a tip point)
  is answered as under ``"best"``.

The first-order problems for goals that leave markers out (NaN) or carry weights are built on
first use and kept in one cache, guarded by a lock; all arrays are read-only, so a solver can
be shared between threads.

numpy and the standard library only.
"""

from __future__ import annotations

import threading

import numpy as np

from pipeline.errors import IKError
from pipeline.runtime.dispatch import build_problem, solve, solve_one
from pipeline.runtime.first_order import first_order_start, region_optima
from pipeline.runtime.higher_order import (
    MU0,
    MU0_NEAR,
    POLICIES,
    poly_terms,
    refine,
    refine_batch,
)
from pipeline.runtime.model import LocalPolyModel
from pipeline.runtime.problem import IKProblem
from pipeline.runtime.regions import RegionConstraints, region_constraints
from pipeline.runtime.result import Solution

__all__ = ["DEFAULT_POLICY", "ModelSolver"]

DEFAULT_POLICY = "tree"
"""The region choice every solver, bundle and study uses unless told otherwise (one of
:data:`~pipeline.runtime.higher_order.POLICIES`)."""

_CACHE_MAX = 64


class ModelSolver:
    """IK over one model's regions (see the module docstring).

    Args:
        model: The model.
        policy: Region choice for higher-order models: one of :data:`POLICIES`.
        best_k: Regions refined by the ``"best"`` policy.
    """

    def __init__(
        self, model: LocalPolyModel, policy: str = DEFAULT_POLICY, best_k: int = 3
    ) -> None:
        if policy not in POLICIES:
            raise IKError(f"unknown region policy {policy!r}; use one of {list(POLICIES)}")
        if policy == "tree" and model.order > 1 and model.selector is None:
            policy = "first_order"
        self.model = model
        self.policy = policy
        self.best_k = max(1, int(best_k))
        self.constraints: RegionConstraints = region_constraints(model.partition)
        k = self.constraints
        r = model.n_regions
        if model.order == 1:
            J, c = model.first_order_terms()
        else:  # linearise every region's polynomial at its centre
            idx = np.arange(r)
            J = model.jacobian(k.interior, region=idx)  # (R, N, P)
            c = model.predict(k.interior, region=idx) - np.einsum("rnp,rp->rn", J, k.interior)
        self.J, self.c = J, c
        for a in (self.J, self.c):
            a.setflags(write=False)
        self._polytope = None if k.is_box else (k.A, k.b, k.interior)
        self._full = build_problem(J, c, k.lo, k.hi, polytope=self._polytope)
        self._problems: dict[bytes, IKProblem] = {}
        self._lock = threading.Lock()
        self.terms = poly_terms(model, k.lo, k.hi) if model.order > 1 else None
        sel = model.selector
        self._tree = (
            None
            if sel is None
            else tuple(
                a.tolist()
                for a in (sel.feature, sel.threshold, sel.left, sel.right, sel.nan_left, sel.region)
            )
        )

    @property
    def exact(self) -> bool:
        """True when solves are exact (first-order models)."""
        return self.model.order == 1

    def problem(self, weights: np.ndarray | None) -> IKProblem:
        """The first-order problem for coordinate weights (N,) (zeros leave coordinates out; None: all ones)."""
        if weights is None or np.all(weights == 1.0):
            return self._full
        key = weights.tobytes()
        with self._lock:
            hit = self._problems.get(key)
        if hit is None:
            k = self.constraints
            hit = build_problem(self.J, self.c, k.lo, k.hi, weights, self._polytope)
            with self._lock:
                if len(self._problems) >= _CACHE_MAX:
                    self._problems.clear()
                self._problems[key] = hit
        return hit

    def solve_one(
        self, goal: np.ndarray, weights: np.ndarray | None
    ) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
        """One checked goal (NaN replaced; weights (N,), None for all ones): (α, region, residual, objective, converged)."""
        if self.model.order == 1:
            alpha, region, resid, obj, ok = solve_one(self.problem(weights), goal)
            if weights is not None:
                resid = np.where(weights > 0, resid, 0.0)
            return alpha, region, resid, obj, ok
        return self._higher(goal, weights)

    def solve_many(self, goals: np.ndarray, weights: np.ndarray | None) -> Solution:
        """Checked goals (B, N) with weights (B, N) (None: all ones); vectorised but for polytope higher orders."""
        if weights is not None and np.all(weights == weights[0]):
            weights = None if np.all(weights[0] == 1.0) else weights
            if weights is not None and self.model.order == 1:
                return solve(self.problem(weights[0]), goals)
        if self.model.order == 1:
            if weights is None:
                return solve(self._full, goals)
            rows, inverse = np.unique(weights, axis=0, return_inverse=True)
            parts: list[tuple[np.ndarray, Solution]] = []
            for k, w in enumerate(rows):
                sel = np.flatnonzero(inverse.ravel() == k)
                parts.append((sel, solve(self.problem(w), goals[sel])))
            return _scatter(goals.shape[0], parts)
        if self.policy == "tree" and self._polytope is None:
            full = (
                np.ones(goals.shape[0], dtype=bool) if weights is None else np.all(weights > 0, 1)
            )
            sel = np.flatnonzero(full)
            rest = np.flatnonzero(~full)
            parts = []
            if sel.size:
                regions = np.asarray(self.model.select_region(goals[sel]), dtype=np.int64)
                w = None if weights is None else weights[sel]
                g = goals[sel]
                a0 = first_order_start(self.problem(None), regions, g)
                parts.append((sel, refine_batch(self.terms, regions, g, w, a0)))
            if rest.size:
                parts.append((rest, self._ranked_batch(goals[rest], weights[rest], "best")))
            return _scatter(goals.shape[0], parts)
        if self._polytope is None and self.policy in ("best", "first_order"):
            return self._ranked_batch(goals, weights, self.policy)
        return self._loop(goals, weights)

    def _ranked_batch(self, goals: np.ndarray, weights: np.ndarray | None, policy: str) -> Solution:
        """The ``"best"`` or ``"first_order"`` policy on box regions for B goals (B, N).

        Each goal's candidate regions are ranked by their first-order optima (one screen per
        goal, grouped by weight pattern); the refinement of every candidate rank then runs
        vectorised over the goals, from the region's centre and its first-order start, as
        :meth:`refine_in` does for one goal, keeping the first strictly better answer.
        """
        b = goals.shape[0]
        k = 1 if policy == "first_order" else min(self.best_k, self.model.n_regions)
        if weights is None:
            rows, inverse = np.ones((1, goals.shape[1])), np.zeros(b, dtype=np.int64)
        else:
            rows, inverse = np.unique(weights, axis=0, return_inverse=True)
            inverse = inverse.ravel()
        cand = np.empty((b, k), dtype=np.int64)
        starts = np.empty((k, b, self.model.partition.n_motors))
        for j, w in enumerate(rows):
            sel = np.flatnonzero(inverse == j)
            pb = self.problem(None if weights is None else w)
            for i in sel:
                _, lin_obj = region_optima(pb, goals[i])
                cand[i] = np.argsort(lin_obj, kind="stable")[:k]
            for c in range(k):
                starts[c, sel] = first_order_start(pb, cand[sel, c], goals[sel])
        best = refine_batch(self.terms, cand[:, 0], goals, weights, starts[0])
        for c in range(1, k):
            best = best.or_better(refine_batch(self.terms, cand[:, c], goals, weights, starts[c]))
        return best

    def _loop(self, goals: np.ndarray, weights: np.ndarray | None) -> Solution:
        return Solution.stack(
            [
                self.solve_one(goals[i], None if weights is None else weights[i])
                for i in range(goals.shape[0])
            ]
        )

    def _pick(self, goal: list) -> int:
        feature, threshold, left, right, nan_left, region = self._tree
        node = 0
        while left[node] >= 0:
            v = goal[feature[node]]
            go_left = nan_left[node] if v != v else v <= threshold[node]
            node = left[node] if go_left else right[node]
        return region[node]

    def _higher(
        self, goal: np.ndarray, w: np.ndarray | None
    ) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
        policy = self.policy
        if policy == "tree" and w is not None and not np.all(w > 0):
            # The selector was grown on whole shape vectors: a partial goal (some markers, a
            # tip point) has no meaningful leaf, so refine the best first-order regions.
            policy = "best"
        if policy == "tree":
            candidates = [self._pick(goal.tolist())]
        else:
            _, lin_obj = region_optima(self.problem(w), goal)
            if policy == "first_order":
                candidates = [int(np.argmin(lin_obj))]
            else:
                candidates = [int(r) for r in np.argsort(lin_obj, kind="stable")[: self.best_k]]
        best = None
        for r in candidates:
            out = self.refine_in(r, goal, w)
            if best is None or out[3] < best[3]:
                best = out
        return best

    def refine_in(
        self, r: int, goal: np.ndarray, w: np.ndarray | None, start: np.ndarray | None = None
    ) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
        """Projected LM with region r's polynomial: (α, r, residual, objective, converged).

        Args:
            r: The region.
            goal: Checked goal [m], shape (N,) (zero where the weight is zero).
            w: Weights, shape (N,), or None for all ones.
            start: Starting motor positions [steps], shape (P,); default the region's centre.
        """
        poly = None if self._polytope is None else self.constraints.polytope(r)
        if start is not None or poly is not None:
            starts = [self.constraints.interior[r] if start is None else start]
        else:  # the box centre and the first-order optimum there: two paths, keep the better
            starts = [None, first_order_start(self.problem(w), np.array([r]), goal[None])[0]]
        best = None
        for a0, mu0 in zip(starts, (MU0, MU0_NEAR)[: len(starts)], strict=True):
            out = refine(self.terms, r, goal, w, poly, a0, mu0)
            if best is None or out[2] < best[2]:
                best = out
        alpha, resid, obj, ok = best
        if w is not None:
            resid = np.where(w > 0, resid, 0.0)
        return alpha, r, resid, obj, ok


def _scatter(b: int, parts: list[tuple[np.ndarray, Solution]]) -> Solution:
    """One solution for B goals from solutions of row subsets."""
    first = parts[0][1]
    out = [np.empty((b, *a.shape[1:]), dtype=a.dtype) for a in first.fields()]
    for rows, sol in parts:
        for whole, piece in zip(out, sol.fields(), strict=True):
            whole[rows] = piece
    return Solution(*out)
