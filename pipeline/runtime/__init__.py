"""The numpy-only IK runtime: load a bundle, predict shapes, solve inverse kinematics.

Three layers: :mod:`pipeline.runtime.kernels` (box QPs, the P = 2 closed form, the polytope
QP; nothing about IK), one problem type (:class:`IKProblem`, built once per bundle and weight
pattern by :func:`build_problem`, which picks the kernel) with one result type, and the
bundle (:class:`IKBundle`) that a controller loads.

Importing this package loads numpy and the standard library, nothing else (no scipy, osqp,
OpenCV, Typer or pyarrow); ``tests/test_runtime_import.py`` checks it.
"""

from pipeline.runtime.bundle import IKBundle
from pipeline.runtime.dispatch import KERNELS, build_problem, solve, solve_one
from pipeline.runtime.goal import check_goal, check_goals, expand_goal
from pipeline.runtime.problem import IKProblem
from pipeline.runtime.result import BatchIKResult, IKResult, IKStatus, Solution

__all__ = [
    "KERNELS",
    "BatchIKResult",
    "IKBundle",
    "IKProblem",
    "IKResult",
    "IKStatus",
    "Solution",
    "build_problem",
    "check_goal",
    "check_goals",
    "expand_goal",
    "solve",
    "solve_one",
]
