"""IK on held-out goals through the runtime's solvers (built by the runtime, not here).

The held-out samples' measured shapes are the goals (NaN entries left out). A
:class:`pipeline.runtime.solver.ModelSolver` is built once per model (not timed as query
time) and solves the batch: exact first-order IK over box or polytope regions, or projected
Levenberg–Marquardt in the region the model's selector tree picks for higher orders.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.runtime.model import LocalPolyModel
from pipeline.runtime.solver import DEFAULT_POLICY

__all__ = ["POLICY", "solve_goals"]

POLICY = DEFAULT_POLICY
"""Region choice for higher-order models (the runtime's default, :data:`~pipeline.runtime.solver.DEFAULT_POLICY`)."""


def solve_goals(
    model: LocalPolyModel, goals: np.ndarray, policy: str = POLICY
) -> tuple[np.ndarray, np.ndarray, float]:
    """Solve IK for every goal.

    Args:
        model: The fitted model.
        goals: Goal shapes [m], shape (B, N), NaN where a marker is left out.
        policy: Region choice for higher-order models.

    Returns:
        α̂ [steps] (B, P), per-marker residual [mm] (B, M) and the mean time per query [s].
    """
    from pipeline.runtime.goal import check_goals
    from pipeline.runtime.result import marker_residual_mm
    from pipeline.runtime.solver import ModelSolver

    g, w = check_goals(goals, model.s0.shape[0])
    solver = ModelSolver(model, policy=policy)
    t0 = time.perf_counter()
    sol = solver.solve_many(g, w)
    per_query = (time.perf_counter() - t0) / max(g.shape[0], 1)
    return np.asarray(sol.alpha), marker_residual_mm(sol.residual, w), per_query
