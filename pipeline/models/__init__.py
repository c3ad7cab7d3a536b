"""Fit-time code for local polynomial models: features, partitions, least squares, selector.

The fitted model itself, :class:`pipeline.runtime.model.LocalPolyModel`, lives in the
numpy-only runtime; this package may use scipy and scikit-learn.
"""

from pipeline.models.distil import dense_grid, distil_data
from pipeline.models.features import monomial_exponents, n_terms
from pipeline.models.fit import (
    BORROW,
    PARTITIONS,
    TARGETS,
    FitConfig,
    FitData,
    build_partition,
    fit_model,
    fit_on_partition,
    grow_tree_for,
)
from pipeline.models.partitions import grid_partition, grid_shape_for, kmeans_partition
from pipeline.models.tree import TreeGrowth, grow_tree

__all__ = [
    "BORROW",
    "PARTITIONS",
    "TARGETS",
    "FitConfig",
    "FitData",
    "TreeGrowth",
    "build_partition",
    "dense_grid",
    "distil_data",
    "fit_model",
    "fit_on_partition",
    "grid_partition",
    "grid_shape_for",
    "grow_tree",
    "grow_tree_for",
    "kmeans_partition",
    "monomial_exponents",
    "n_terms",
]
