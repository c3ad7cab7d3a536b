"""The IK bundle a controller loads: one ``.npz``, numpy only, solves in microseconds.

A bundle (``models/ik_bundle.npz``, written by ``softik export``) holds a
:class:`~pipeline.runtime.model.LocalPolyModel`'s arrays and a manifest with the schema
version, marker ids and units, motor limits, partition, order, normalisation, provenance
(input table hash, params, the validation figures of the chosen configuration) and the
sha256 of every array. :meth:`IKBundle.load` refuses a tampered, truncated, unknown-version
or pickled file with a :class:`~pipeline.errors.BundleError`, never executes anything, and
precomputes everything goal-independent (per-region factorisations, closed-form terms).

Usage::

    from pipeline.runtime import IKBundle
    ik = IKBundle.load("models/ik_bundle.npz")
    result = ik.solve_tip([0.01, -0.02, 0.15])      # or ik.solve(goal_shape)
    motors.move_to(result.alpha)                     # steps

numpy and the standard library only.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import BundleError, IKError
from pipeline.runtime._npz import read_npz
from pipeline.runtime.goal import check_goal, check_goals, expand_goal
from pipeline.runtime.model import LocalPolyModel
from pipeline.runtime.result import BatchIKResult, IKResult, IKStatus, marker_residual_mm
from pipeline.runtime.solver import DEFAULT_POLICY, ModelSolver

if TYPE_CHECKING:
    from pipeline.runtime.ccode.library import CSolver

__all__ = ["BACKENDS", "BUNDLE_SCHEMA", "BUNDLE_SCHEMA_VERSION", "IKBundle"]

BUNDLE_SCHEMA = "softik.ik_bundle"
BUNDLE_SCHEMA_VERSION = 1
DEFAULT_TOLERANCE_MM = 1.0
BACKENDS = ("numpy", "c")
"""Solver backends of :meth:`IKBundle.load`."""


class IKBundle:
    """A loaded IK bundle: predict shapes and solve IK (see the module docstring).

    Attributes:
        model: The local polynomial model (read-only arrays).
        manifest: The bundle's manifest.
        marker_ids: Marker ids in shape-vector order, shape (M,).
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
        tolerance_mm: A goal counts as reached when every marker is within this distance.
    """

    def __init__(
        self,
        model: LocalPolyModel,
        manifest: dict[str, Any],
        *,
        policy: str = DEFAULT_POLICY,
        c_solver: CSolver | None = None,
    ) -> None:
        self.model = model
        self.manifest = manifest
        self.marker_ids = model.marker_ids
        self.lower = model.lower
        self.upper = model.upper
        self.tolerance_mm = float(manifest.get("reach_tolerance_mm", DEFAULT_TOLERANCE_MM))
        self._solver = ModelSolver(model, policy=policy)
        self._n = int(model.s0.shape[0])
        # (N, M): sums a marker's squared coordinates [m²] into mm²
        self._marker_sum_mm2 = np.kron(np.eye(self._n // 3), np.ones((3, 1))) * 1e6
        self._marker_sum_mm2.setflags(write=False)
        self._c = c_solver

    @property
    def backend(self) -> str:
        """``"c"`` when solves run in the compiled solver, else ``"numpy"``."""
        return "numpy" if self._c is None else "c"

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], *, policy: str = DEFAULT_POLICY, backend: str = "numpy"
    ) -> IKBundle:
        """Load and check a bundle.

        Args:
            path: The ``.npz`` written by ``softik export``.
            policy: Region choice for higher-order models: ``"tree"``, ``"first_order"`` or
                ``"best"`` (ignored for first-order models, which are solved exactly).
            backend: ``"numpy"`` (the default), or ``"c"``: :meth:`solve` and
                :meth:`solve_batch` call the bundle's generated C solver, compiled once with
                the system compiler and cached (:mod:`pipeline.runtime.ccode.library`);
                first-order grid or tree bundles only.

        Raises:
            BundleError: Missing, truncated, tampered, pickled or unknown-version file.
            CSolverError: ``backend="c"`` without a C compiler, or for a bundle the C solver
                does not cover.
        """
        if backend not in BACKENDS:
            raise IKError(f"unknown backend {backend!r}; use one of {list(BACKENDS)}")
        arrays, manifest = read_npz(path)
        schema, version = manifest.get("schema"), manifest.get("schema_version")
        if schema != BUNDLE_SCHEMA:
            raise BundleError(
                f"{path}: not an IK bundle (schema {schema!r}); create one with softik export"
            )
        if version != BUNDLE_SCHEMA_VERSION:
            raise BundleError(
                f"{path}: bundle schema version {version!r} is not supported (this softik reads "
                f"version {BUNDLE_SCHEMA_VERSION}); re-export it with this softik"
            )
        if not isinstance(manifest.get("model"), dict):
            raise BundleError(f"{path}: the manifest has no model section; re-export the bundle")
        model = LocalPolyModel.from_arrays(arrays, manifest["model"])
        c_solver = None
        if backend == "c":
            from pipeline.runtime.ccode.generate import c_solver_source
            from pipeline.runtime.ccode.library import CSolver

            c_solver = CSolver.for_source(c_solver_source(path))
        return cls(model, manifest, policy=policy, c_solver=c_solver)

    @property
    def n_motors(self) -> int:
        """Number of motors P."""
        return int(self.lower.shape[0])

    def predict(self, alpha: np.ndarray) -> np.ndarray:
        """Predicted shape [m]: alpha [steps] (P,) → (N,), or (B, P) → (B, N)."""
        a = np.asarray(alpha, dtype=float)
        if a.ndim not in (1, 2) or a.shape[-1] != self.n_motors or not np.all(np.isfinite(a)):
            raise IKError(
                f"alpha must be finite with shape ({self.n_motors},) or (B, {self.n_motors}); got {a.shape}"
            )
        return self.model.predict(a)

    def solve(
        self,
        goal: object,
        weights: object = None,
        markers: Sequence[int] | None = None,
        *,
        round_steps: bool = False,
    ) -> IKResult:
        """Motor positions that bring the model's shape closest to a goal.

        Args:
            goal: Goal shape [m], shape (N,) with NaN for coordinates to ignore; or, with
                ``markers``, the goal positions of those markers, shape (K, 3).
            weights: Coordinate weights ≥ 0, shape (N,); default ones.
            markers: Marker ids the rows of ``goal`` refer to (a partial goal).
            round_steps: Round α to whole steps (within the motor limits) and re-evaluate
                the model there.

        Returns:
            The frozen result; status ``outside_workspace`` when some marker stays farther
            than ``tolerance_mm`` from its goal (α is then the closest reachable).

        Raises:
            BadGoalError: Wrong length, no finite entry, infinite entries, bad weights.
        """
        if markers is not None:
            goal = expand_goal(goal, markers, self.marker_ids)
        g, w = check_goal(goal, self._n, weights)
        if self._c is None:
            alpha, region, resid, obj, converged = self._solver.solve_one(g, w)
        else:
            a, o, r, res, code = self._c.solve_one(g, w)
            if not round_steps:
                status = IKStatus.OPTIMAL if code == 0 else IKStatus.OUTSIDE_WORKSPACE
                return IKResult(a, o, r, res, status)  # IKResult copies a and res
            alpha, converged = a.copy(), True
        if round_steps:
            alpha, region, resid, obj = self._rounded(alpha, g, w)
        if w is None:  # every marker counts: per-marker sums by one product, no reductions
            res_mm = np.sqrt((resid * resid) @ self._marker_sum_mm2)
            worst = max(res_mm.tolist())
        else:
            res_mm = marker_residual_mm(resid, w)
            worst = float(np.nanmax(res_mm))
        if not converged:
            status = IKStatus.MAX_ITER
        elif worst <= self.tolerance_mm:
            status = IKStatus.OPTIMAL
        else:
            status = IKStatus.OUTSIDE_WORKSPACE
        return IKResult(alpha, obj, region, res_mm, status, rounded=round_steps)

    def solve_tip(self, point: object, *, round_steps: bool = False) -> IKResult:
        """Solve for the tip (the last marker) to reach ``point`` [m], shape (3,)."""
        return self.solve(
            np.reshape(np.asarray(point, dtype=float), (1, 3)),
            markers=[int(self.marker_ids[-1])],
            round_steps=round_steps,
        )

    def solve_batch(self, goals: object, weights: object = None) -> BatchIKResult:
        """Solve B goals at once, shape (B, N) (NaN entries ignored per goal).

        Raises:
            BadGoalError: A goal is malformed; the message names its row.
        """
        g, w = check_goals(goals, self._n, weights)
        if self._c is not None:
            a, o, r, res, code = self._c.solve_batch(g, w)
            status = np.where(code == 0, IKStatus.OPTIMAL.value, IKStatus.OUTSIDE_WORKSPACE.value)
            return BatchIKResult(a, o, r, res, status)
        raw = self._solver.solve_many(g, w)
        res_mm = marker_residual_mm(raw.residual, w)
        worst = np.nanmax(res_mm, axis=1)
        status = np.where(
            ~raw.converged,
            IKStatus.MAX_ITER.value,
            np.where(
                worst <= self.tolerance_mm, IKStatus.OPTIMAL.value, IKStatus.OUTSIDE_WORKSPACE.value
            ),
        )
        return BatchIKResult(raw.alpha, raw.objective, raw.region, res_mm, status)

    def _rounded(
        self, alpha: np.ndarray, g: np.ndarray, w: np.ndarray
    ) -> tuple[np.ndarray, int, np.ndarray, float]:
        a = np.clip(np.rint(alpha), np.ceil(self.lower), np.floor(self.upper))
        region = int(self.model.region_of(a))
        resid = self.model.predict(a) - g
        if w is None:
            return a, region, resid, 0.5 * float(resid @ resid)
        resid = np.where(w > 0, resid, 0.0)
        return a, region, resid, 0.5 * float(resid @ (w * resid))
