"""The numpy-only IK runtime: load a bundle, predict shapes, solve inverse kinematics.

Importing this package loads numpy and the standard library, nothing else (no scipy, osqp,
OpenCV, Typer or pyarrow); ``tests/test_runtime_import.py`` checks it.
"""

from pipeline.runtime.bundle import IKBundle
from pipeline.runtime.first_order import (
    FirstOrderProblem,
    FirstOrderSolution,
    build_first_order,
    solve_first_order,
)
from pipeline.runtime.goal import check_goal, check_goals, expand_goal
from pipeline.runtime.higher_order import Refinement, refine
from pipeline.runtime.polytope import solve_polytope_qp, solve_polytope_regions
from pipeline.runtime.result import BatchIKResult, IKResult, IKStatus

__all__ = [
    "BatchIKResult",
    "FirstOrderProblem",
    "IKBundle",
    "FirstOrderSolution",
    "IKResult",
    "IKStatus",
    "Refinement",
    "build_first_order",
    "check_goal",
    "check_goals",
    "expand_goal",
    "refine",
    "solve_first_order",
    "solve_polytope_qp",
    "solve_polytope_regions",
]
