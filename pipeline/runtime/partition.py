"""Partitions of the motor box into disjoint regions, stored as plain arrays (numpy only).

Three kinds, all disjoint and covering the box ``lower <= alpha <= upper`` [steps]:

- ``grid``: per-axis intervals. Axis p has ``grid_shape[p]`` bins with edges
  ``grid_edges[p, :grid_shape[p] + 1]`` [steps] (the rest of the row is padding). A value on
  an inner edge belongs to the lower bin. Region = C-order (last axis fastest) flat index of
  the bin indices. Lookup O(P log bins).
- ``tree``: axis-aligned splits stored as a binary tree (``pipeline.runtime._tree`` layout,
  thresholds in steps, ``alpha[f] <= t`` goes left); ``tree_region[leaf]`` is the leaf's
  region, -1 at inner nodes. Lookup O(depth).
- ``kmeans``: nearest centre in normalised α (``centres``, shape (R, P)); ties go to the
  lower index. Lookup O(R·P), vectorised.

Points outside the box are clipped to it before lookup. ``boxes`` (R, P, 2) [steps] is each
region's box for ``grid``/``tree`` and the whole motor box for ``kmeans``. ``kmeans`` cells are
also given as linear inequalities in steps: ``cell_A[r, :cell_rows[r]] @ alpha <=
cell_b[r, :cell_rows[r]]`` (padding rows are zero with b = 0); together with the motor box
they are exactly the cell. Rows that no point of the box can violate are left out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.runtime._tree import walk_tree

__all__ = ["BOX_PARTITIONS", "PARTITIONS", "Partition", "normalise", "voronoi_cells"]

PARTITIONS = ("grid", "kmeans", "tree")
"""The partition kinds, the one list of them (fit, validate and params.toml use it)."""

BOX_PARTITIONS = ("grid", "tree")
"""The kinds whose regions are axis-aligned boxes (exact box QPs, the C solver, spline targets)."""


def normalise(alpha: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Map motor positions [steps] to [-1, 1] per motor: z = (alpha - centre) / half-range.

    A motor with ``lower == upper`` gets half-range 1, so it maps to 0.
    """
    centre, scale = (upper + lower) / 2.0, _half_range(lower, upper)
    return (np.asarray(alpha, dtype=np.float64) - centre) / scale


def _half_range(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    half = (upper - lower) / 2.0
    return np.where(half > 0, half, 1.0)


def voronoi_cells(
    centres: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inequalities ``A alpha <= b`` [steps] of each nearest-centre cell inside the motor box.

    Cell r is where ``|z - c_r|^2 <= |z - c_q|^2`` for every q, i.e.
    ``2 (c_q - c_r) . z <= |c_q|^2 - |c_r|^2`` with ``z = (alpha - m) / s``.

    Returns:
        ``cell_A`` (R, Q, P), ``cell_b`` (R, Q), ``cell_rows`` (R,), Q = max rows kept.
    """
    r_count, p = centres.shape
    m, s = (upper + lower) / 2.0, _half_range(lower, upper)
    a = 2.0 * (centres[None, :, :] - centres[:, None, :]) / s  # (R, Q=R, P): row q of cell r
    sq = (centres**2).sum(axis=1)
    b = sq[None, :] - sq[:, None] + a @ m  # (R, R)
    reach = np.maximum(a * lower, a * upper).sum(axis=2)  # max of a . alpha over the box
    keep = (reach > b) & ~np.eye(r_count, dtype=bool)  # some box point violates the row
    rows = keep.sum(axis=1)
    width = max(int(rows.max(initial=0)), 1)
    cell_a = np.zeros((r_count, width, p))
    cell_b = np.zeros((r_count, width))
    for r in range(r_count):
        kept = np.flatnonzero(keep[r])
        cell_a[r, : kept.shape[0]] = a[r, kept]
        cell_b[r, : kept.shape[0]] = b[r, kept]
    return cell_a, cell_b, rows.astype(np.int64)


def _empty(*shape: int, dtype: type = np.float64) -> np.ndarray:
    return np.zeros(shape, dtype=dtype)


@dataclass(frozen=True, eq=False)
class Partition:
    """A partition of the motor box into R disjoint regions (see the module docstring).

    Attributes:
        kind: ``grid``, ``tree`` or ``kmeans``.
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
        boxes: Region boxes [steps], shape (R, P, 2): ``[..., 0]`` lower, ``[..., 1]`` upper.
        grid_shape: Bins per axis, shape (P,) (grid; else empty).
        grid_edges: Bin edges [steps], shape (P, max(grid_shape) + 1) (grid; else empty).
        tree_feature, tree_threshold, tree_left, tree_right, tree_region: The split tree,
            shape (K,) each (tree; else empty).
        centres: Cluster centres in normalised α, shape (R, P) (kmeans; else empty).
        cell_A, cell_b, cell_rows: The kmeans cells as inequalities (kmeans; else empty).
    """

    kind: str
    lower: np.ndarray
    upper: np.ndarray
    boxes: np.ndarray
    grid_shape: np.ndarray = field(default_factory=lambda: _empty(0, dtype=np.int64))
    grid_edges: np.ndarray = field(default_factory=lambda: _empty(0, 0))
    tree_feature: np.ndarray = field(default_factory=lambda: _empty(0, dtype=np.int64))
    tree_threshold: np.ndarray = field(default_factory=lambda: _empty(0))
    tree_left: np.ndarray = field(default_factory=lambda: _empty(0, dtype=np.int64))
    tree_right: np.ndarray = field(default_factory=lambda: _empty(0, dtype=np.int64))
    tree_region: np.ndarray = field(default_factory=lambda: _empty(0, dtype=np.int64))
    centres: np.ndarray = field(default_factory=lambda: _empty(0, 0))
    cell_A: np.ndarray = field(default_factory=lambda: _empty(0, 0, 0))
    cell_b: np.ndarray = field(default_factory=lambda: _empty(0, 0))
    cell_rows: np.ndarray = field(default_factory=lambda: _empty(0, dtype=np.int64))

    def __post_init__(self) -> None:
        if self.kind not in PARTITIONS:
            raise ValueError(f"unknown partition kind {self.kind!r}; use one of {list(PARTITIONS)}")
        p = self.lower.shape[0]
        if self.upper.shape != (p,) or self.boxes.ndim != 3 or self.boxes.shape[1:] != (p, 2):
            raise ValueError(f"limits must be (P,) and boxes (R, P, 2) with P = {p}")
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)

    @property
    def n_regions(self) -> int:
        """Number of regions R."""
        return int(self.boxes.shape[0])

    @property
    def n_motors(self) -> int:
        """Number of motors P."""
        return int(self.lower.shape[0])

    def region_of(self, alpha: np.ndarray) -> np.ndarray:
        """Region index of each point.

        Args:
            alpha: Motor positions [steps], shape (B, P); clipped to the motor box.

        Returns:
            Region indices, shape (B,), int64, in 0..R-1.
        """
        a = np.clip(np.asarray(alpha, dtype=np.float64), self.lower, self.upper)
        if self.kind == "grid":
            index = np.zeros(a.shape[0], dtype=np.int64)
            for p in range(self.n_motors):
                bins = int(self.grid_shape[p])
                inner = self.grid_edges[p, 1:bins]
                index = index * bins + np.searchsorted(inner, a[:, p], side="left")
            return index
        if self.kind == "tree":
            leaf = walk_tree(
                self.tree_feature, self.tree_threshold, self.tree_left, self.tree_right, a
            )
            return self.tree_region[leaf]
        z = normalise(a, self.lower, self.upper)
        d2 = ((z[:, None, :] - self.centres[None, :, :]) ** 2).sum(axis=2)  # (B, R)
        return np.argmin(d2, axis=1).astype(np.int64)

    def to_arrays(self, prefix: str = "partition_") -> dict[str, np.ndarray]:
        """Every array, keyed ``prefix + field`` (the kind goes in the manifest)."""
        return {
            prefix + name: getattr(self, name)
            for name in self.__dataclass_fields__
            if name != "kind"
        }

    @classmethod
    def from_arrays(
        cls, kind: str, arrays: dict[str, np.ndarray], prefix: str = "partition_"
    ) -> Partition:
        """Rebuild a partition from :meth:`to_arrays` output and its kind."""
        names = [n for n in cls.__dataclass_fields__ if n != "kind"]
        missing = [prefix + n for n in names if prefix + n not in arrays]
        if missing:
            raise KeyError(f"partition arrays missing: {missing}")
        return cls(kind=kind, **{n: arrays[prefix + n] for n in names})
