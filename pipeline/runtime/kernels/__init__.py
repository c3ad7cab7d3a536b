"""Solver kernels that know nothing about IK: box QPs for any P, the P = 2 closed form, and
the polytope QP (the runtime's one active-set method).

The IK layer above (:mod:`pipeline.runtime.problem`, :mod:`pipeline.runtime.dispatch`) builds
their inputs from a bundle and picks one per problem. numpy and the standard library only.
"""

from pipeline.runtime.kernels.boxqp import (
    ENUMERATE_MAX_P,
    BoxQPSolution,
    face_operators,
    faces,
    solve_box_qp,
    unconstrained_faces,
)
from pipeline.runtime.kernels.plane import PlaneTerms, PlaneWork, box_qp_2, plane_terms, solve_plane
from pipeline.runtime.kernels.polytope import PolytopeQPSolution, solve_polytope_qp

__all__ = [
    "ENUMERATE_MAX_P",
    "BoxQPSolution",
    "PlaneTerms",
    "PlaneWork",
    "PolytopeQPSolution",
    "box_qp_2",
    "face_operators",
    "faces",
    "plane_terms",
    "solve_box_qp",
    "solve_plane",
    "solve_polytope_qp",
    "unconstrained_faces",
]
