"""Fitting local polynomial models: partition the motor box, then least squares per region.

A model of order k on R regions is fitted to the displacements u = s - s0 of the samples
(s0: the table's rest shape). The samples of region r are the ones the partition assigns to
it; with neighbour borrowing, a region also uses samples near it, as the original
learning-cube work did (``nearest``: its ⌈√n + 1⌉² samples nearest to the region's centre,
n being its own count, at least as many as the model has coefficients; ``margin``: every
sample within ``margin`` of the region in normalised α, ∞-norm outside a box or extra
distance beyond the nearest centre for k-means). Each region's polynomial is expressed in
that region's own normalised coordinates (its box, or for k-means the bounding box of its
samples); see :mod:`pipeline.runtime.model`.

With ``target = "spline"`` the regions are fitted not to the samples but to a thin-plate
spline's predictions on a dense grid (:mod:`pipeline.models.distil`); the model is the same kind.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from pipeline.config.keys import choices, default
from pipeline.errors import FitError
from pipeline.models.distil import distil_data
from pipeline.models.features import monomial_exponents
from pipeline.models.partitions import grid_partition, grid_shape_for, kmeans_partition
from pipeline.models.regression import solve_region
from pipeline.models.selector import fit_selector
from pipeline.models.tree import TreeGrowth, grow_tree
from pipeline.runtime.model import LocalPolyModel, monomials
from pipeline.runtime.partition import PARTITIONS, Partition, normalise
from pipeline.table import ShapeTable

__all__ = [
    "PARTITIONS",
    "BORROW",
    "TARGETS",
    "FitConfig",
    "FitData",
    "build_partition",
    "grow_tree_for",
    "fit_on_partition",
    "fit_model",
]

BORROW = choices("fit", "borrow")
TARGETS = choices("validate", "targets")


@dataclass(frozen=True)
class FitConfig:
    """What to fit.

    Attributes:
        order: Total degree k of each region's polynomial, 1..8.
        partition: ``grid``, ``kmeans`` or ``tree``.
        regions: Number of regions R (for ``grid``: about R cells, unless ``grid_shape``).
        grid_shape: Bins per motor for ``grid`` (e.g. (7, 7)); overrides ``regions``.
        ridge: Ridge weight λ >= 0 on the non-constant coefficients (normalised α).
        borrow: Neighbour borrowing: ``none``, ``nearest`` or ``margin``.
        margin: Borrowing margin in normalised α (``margin`` mode), >= 0.
        seed: Seed of k-means and of the selector tree.
        selector: Fit the shape → region selector tree (when R > 1).
        min_leaf: Fewest samples per ``tree`` leaf; 0 means T + 1 (T coefficients).
        target: What the regions are fitted to: ``samples``, or ``spline`` (a thin-plate
            spline's predictions on a dense grid, :mod:`pipeline.models.distil`).
    """

    order: int = 1
    partition: str = "grid"
    regions: int = 1
    grid_shape: tuple[int, ...] | None = None
    ridge: float = default("fit", "ridge")
    borrow: str = default("fit", "borrow")
    margin: float = default("fit", "margin")
    seed: int = default("fit", "seed")
    selector: bool = default("fit", "selector")
    min_leaf: int = default("fit", "min_leaf")
    target: str = "samples"

    def __post_init__(self) -> None:
        if self.partition not in PARTITIONS:
            raise FitError(
                f"unknown partition {self.partition!r}; use one of {', '.join(PARTITIONS)}"
            )
        if not 1 <= self.order <= 8:
            raise FitError(f"order must be 1..8; got {self.order}")
        if self.regions < 1:
            raise FitError(f"regions must be >= 1; got {self.regions}")
        if self.grid_shape is not None and (self.partition != "grid" or min(self.grid_shape) < 1):
            raise FitError(
                f"a grid shape (AxB) needs --partition grid and bins >= 1; got {self.grid_shape}"
            )
        if self.ridge < 0 or self.margin < 0 or self.min_leaf < 0:
            raise FitError("ridge, margin and min_leaf must be >= 0")
        if self.borrow not in BORROW:
            raise FitError(f"unknown borrowing {self.borrow!r}; use one of {', '.join(BORROW)}")
        if self.target not in TARGETS:
            raise FitError(f"unknown fit target {self.target!r}; use one of {', '.join(TARGETS)}")

    def to_json(self) -> dict[str, Any]:
        """The configuration as JSON-ready values."""
        out = asdict(self)
        out["grid_shape"] = list(self.grid_shape) if self.grid_shape else None
        return out


@dataclass(frozen=True, eq=False)
class FitData:
    """Training samples.

    Attributes:
        alpha: Motor positions [steps], shape (S, P).
        shapes: Shape vectors [m], shape (S, N), NaN where unobserved.
        s0: Rest shape [m], shape (N,) (NaN entries are replaced by the column mean).
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
        marker_ids: Marker ids, shape (M,).
    """

    alpha: np.ndarray
    shapes: np.ndarray
    s0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    marker_ids: np.ndarray

    def __post_init__(self) -> None:
        if self.alpha.shape[0] == 0:
            raise FitError("the shape table holds no samples; record or import some first")
        seen = np.isfinite(self.shapes).reshape(self.shapes.shape[0], -1, 3).all(axis=2).any(axis=0)
        if not seen.all():
            unseen = [int(i) for i in self.marker_ids[~seen]]
            raise FitError(
                f"marker(s) {unseen} are never observed (all NaN); drop them or check the extraction"
            )

    @classmethod
    def from_table(cls, table: ShapeTable) -> FitData:
        """Training data from a whole shape table."""
        limits = table.motor_limits
        return cls(
            alpha=np.asarray(table.alpha),
            shapes=np.asarray(table.shapes),
            s0=table.s0,
            lower=limits[:, 0].copy(),
            upper=limits[:, 1].copy(),
            marker_ids=np.array(table.marker_ids, dtype=np.int64),
        )

    def subset(self, rows: np.ndarray) -> FitData:
        """The samples ``rows``, with the same s0 and limits."""
        return FitData(
            self.alpha[rows], self.shapes[rows], self.s0, self.lower, self.upper, self.marker_ids
        )

    def s0_filled(self) -> np.ndarray:
        """s0 [m], shape (N,), with unobserved entries replaced by the column's mean."""
        if np.isfinite(self.s0).all():
            return np.asarray(self.s0, dtype=np.float64)
        return np.where(np.isfinite(self.s0), self.s0, np.nanmean(self.shapes, axis=0))

    def displacements(self) -> np.ndarray:
        """u = s - s0 [m], shape (S, N)."""
        return self.shapes - self.s0_filled()


def build_partition(
    data: FitData, config: FitConfig, growth: TreeGrowth | None = None
) -> Partition:
    """The partition ``config`` asks for on ``data`` (``growth``: a tree grown beforehand)."""
    if config.partition == "grid":
        shape = config.grid_shape or grid_shape_for(config.regions, data.alpha)
        return grid_partition(data.lower, data.upper, tuple(shape))
    if config.partition == "kmeans":
        return kmeans_partition(data.alpha, data.lower, data.upper, config.regions, config.seed)
    if growth is None:
        growth = grow_tree_for(data, config, config.regions)
    return growth.partition(config.regions)


def grow_tree_for(data: FitData, config: FitConfig, max_leaves: int) -> TreeGrowth:
    """Grow the adaptive tree of ``config``'s order on ``data`` up to ``max_leaves`` leaves."""
    exponents = monomial_exponents(data.alpha.shape[1], config.order)
    min_leaf = config.min_leaf or exponents.shape[0] + 1
    u = data.displacements()
    return grow_tree(
        data.alpha,
        u,
        data.lower,
        data.upper,
        exponents,
        max_leaves,
        min_leaf=min_leaf,
        ridge=config.ridge,
    )


def _region_rows(
    data: FitData, config: FitConfig, partition: Partition, n_coef: int
) -> list[np.ndarray]:
    own = partition.region_of(data.alpha)
    rows = [np.flatnonzero(own == r) for r in range(partition.n_regions)]
    if config.borrow == "none":
        return rows
    z = normalise(data.alpha, data.lower, data.upper)  # (S, P)
    if partition.kind == "kmeans":
        d = np.linalg.norm(z[:, None, :] - partition.centres[None], axis=2)  # (S, R)
        centres = partition.centres
        outside = d - d.min(axis=1, keepdims=True)
    else:
        zbox = (partition.boxes - ((data.upper + data.lower) / 2)[:, None]) / _half(data)[
            :, None
        ]  # (R, P, 2)
        centres = zbox.mean(axis=2)
        gap = np.maximum(zbox[None, :, :, 0] - z[:, None, :], z[:, None, :] - zbox[None, :, :, 1])
        outside = np.maximum(gap, 0.0).max(axis=2)  # (S, R)
    out = []
    for r, mine in enumerate(rows):
        if config.borrow == "margin":
            extra = np.flatnonzero(outside[:, r] <= config.margin)
        else:
            want = max(math.ceil(math.sqrt(mine.shape[0]) + 1) ** 2, n_coef)
            dist = np.linalg.norm(z - centres[r], axis=1)
            extra = np.argsort(dist, kind="stable")[:want]
        out.append(np.union1d(mine, extra))
    return out


def _half(data: FitData) -> np.ndarray:
    half = (data.upper - data.lower) / 2.0
    return np.where(half > 0, half, 1.0)


def fit_on_partition(data: FitData, config: FitConfig, partition: Partition) -> LocalPolyModel:
    """Least-squares fit of every region of ``partition`` (see the module docstring).

    Raises:
        FitError: A region has fewer samples than coefficients for some output.
    """
    p = data.alpha.shape[1]
    exponents = monomial_exponents(p, config.order)
    u = data.displacements()
    r_count, t = partition.n_regions, exponents.shape[0]
    coef = np.zeros((r_count, t, u.shape[1]))
    centre = np.zeros((r_count, p))
    scale = np.ones((r_count, p))
    for r, rows in enumerate(_region_rows(data, config, partition, t)):
        box = partition.boxes[r]
        if partition.kind == "kmeans" and rows.shape[0]:
            box = np.stack([data.alpha[rows].min(axis=0), data.alpha[rows].max(axis=0)], axis=1)
        half = (box[:, 1] - box[:, 0]) / 2.0
        centre[r] = box.mean(axis=1)
        scale[r] = np.where(half > 0, half, _half(data))
        x = monomials((data.alpha[rows] - centre[r]) / scale[r], exponents)
        what = f"region {r} of {partition.kind} {r_count} (order {config.order})"
        coef[r] = solve_region(x, u[rows], config.ridge, what)
    model = LocalPolyModel(
        partition, exponents, coef, centre, scale, data.s0_filled(), data.marker_ids
    )
    if config.selector and r_count > 1:
        labels = partition.region_of(data.alpha)
        filled = np.where(np.isfinite(data.shapes), data.shapes, model.predict(data.alpha))
        selector = fit_selector(filled, labels, config.seed)
        model = LocalPolyModel(
            partition, exponents, coef, centre, scale, model.s0, data.marker_ids, selector
        )
    return model


def fit_model(data: FitData, config: FitConfig) -> LocalPolyModel:
    """Build the partition ``config`` asks for and fit it (to the spline, for that target)."""
    if config.target == "spline":
        data = distil_data(data, config.seed)
    return fit_on_partition(data, config, build_partition(data, config))
