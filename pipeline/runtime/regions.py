"""The IK constraints of a model's regions: boxes, or polytopes with bounding boxes.

A ``grid`` or ``tree`` partition's regions are boxes. A ``kmeans`` region is its Voronoi cell
inside the motor box, ``cell_A α ≤ cell_b`` together with ``lower ≤ α ≤ upper``
(:mod:`pipeline.runtime.partition`). For the branch and bound of
:func:`~pipeline.runtime.first_order.solve_polytope_regions` each cell also gets its tight bounding box, from 2P linear
programs solved exactly by :func:`~pipeline.runtime.kernels.solve_polytope_qp`.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.runtime.kernels import solve_polytope_qp

__all__ = ["RegionConstraints", "region_constraints"]


@dataclass(frozen=True, eq=False)
class RegionConstraints:
    """Where each region's model applies.

    Attributes:
        lo: Lower corner of each region's box (its bounding box for polytopes) [steps], (R, P).
        hi: Upper corner [steps], shape (R, P).
        A: Polytope constraints, shape (R, m, P), or None when the regions are boxes.
        b: Polytope bounds, shape (R, m), or None.
        interior: A point inside each region [steps], shape (R, P).
    """

    lo: np.ndarray
    hi: np.ndarray
    A: np.ndarray | None
    b: np.ndarray | None
    interior: np.ndarray

    @property
    def is_box(self) -> bool:
        """True when every region is a box."""
        return self.A is None

    def polytope(self, r: int) -> tuple[np.ndarray, np.ndarray]:
        """Region r as (A (m, P), b (m,)), boxes included."""
        if self.A is not None:
            return self.A[r], self.b[r]
        p = self.lo.shape[1]
        eye = np.eye(p)
        return np.vstack([eye, -eye]), np.concatenate([self.hi[r], -self.lo[r]])


def region_constraints(partition: Any) -> RegionConstraints:
    """The constraints of a :class:`~pipeline.runtime.partition.Partition`'s regions."""
    boxes = np.asarray(partition.boxes, dtype=float)  # (R, P, 2)
    lo, hi = boxes[..., 0], boxes[..., 1]
    if partition.kind != "kmeans":
        return RegionConstraints(lo.copy(), hi.copy(), None, None, 0.5 * (lo + hi))
    lower, upper = np.asarray(partition.lower, float), np.asarray(partition.upper, float)
    r, p = lo.shape
    eye = np.eye(p)
    A = np.concatenate(
        [partition.cell_A, np.broadcast_to(np.vstack([eye, -eye]), (r, 2 * p, p))], axis=1
    )
    b = np.concatenate(
        [partition.cell_b, np.broadcast_to(np.concatenate([upper, -lower]), (r, 2 * p))], axis=1
    )
    half = np.where(upper > lower, (upper - lower) / 2.0, 1.0)
    interior = np.clip(
        (upper + lower) / 2.0 + half * np.asarray(partition.centres, float), lower, upper
    )
    blo, bhi = np.empty((r, p)), np.empty((r, p))
    zero = np.zeros((p, p))
    for k in range(r):
        for i in range(p):
            blo[k, i] = solve_polytope_qp(zero, eye[i], A[k], b[k], x0=interior[k]).x[i]
            bhi[k, i] = solve_polytope_qp(zero, -eye[i], A[k], b[k], x0=interior[k]).x[i]
    return RegionConstraints(np.minimum(blo, bhi), np.maximum(blo, bhi), A, b, interior)
