"""Local models distilled from a smooth global fit: the ``spline`` fit target.

A first-order model on boxes fitted to the samples themselves sees only the few noisy samples
in each box, and neighbouring boxes disagree on their shared faces by that noise. Distilling
separates smoothing from partitioning: a thin-plate spline (:mod:`pipeline.models.spline`, its
smoothing chosen by inner cross-validation) is fitted to every sample, and the local models
are then fitted to the spline's predictions on a dense grid over the motor box. Each box then
holds many noise-free points of one smooth function, so its first-order model is the best
plane through the spline there, and neighbours nearly agree on their faces. The result is an
ordinary :class:`pipeline.runtime.model.LocalPolyModel` (per-region polynomials on boxes),
exported and solved like any other.

The dense grid has :data:`DENSE_POINTS` points (about): motor p gets
``d_p (D / Π d)^(1/P)`` levels, d_p being its number of distinct sampled values, so a
grid-sampled table keeps its aspect (46 × 16 levels become about 109 × 38) and a randomly
sampled one gets the same number of levels on every motor; levels span the motor limits.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

from pipeline.models.spline import fit_spline

if TYPE_CHECKING:
    from pipeline.models.fit import FitData

__all__ = ["DENSE_POINTS", "dense_grid", "distil_data"]

DENSE_POINTS = 4096
"""About how many grid points the spline is evaluated at."""


def dense_grid(alpha: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The dense grid [steps], shape (G, P), C order (last motor fastest).

    Args:
        alpha: Sample motor positions [steps], shape (S, P) (their distinct values per motor
            set the grid's aspect).
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
    """
    p = alpha.shape[1]
    distinct = np.array([max(np.unique(alpha[:, i]).shape[0], 1) for i in range(p)], float)
    factor = (DENSE_POINTS / float(np.prod(distinct))) ** (1.0 / p)
    levels = [
        np.linspace(lower[i], upper[i], max(2, int(round(distinct[i] * factor))))
        if upper[i] > lower[i]
        else np.array([float(lower[i])])
        for i in range(p)
    ]
    return np.array(list(itertools.product(*levels)), dtype=np.float64).reshape(-1, p)


def distil_data(data: FitData, seed: int) -> FitData:
    """Training data for distilled local models: the spline's shapes on the dense grid.

    Args:
        data: The samples.
        seed: Seed of the spline's inner cross-validation.

    Returns:
        A ``FitData`` on the dense grid, with ``data``'s rest shape, limits and marker ids.

    Raises:
        FitError: Too few samples for the spline (see :func:`pipeline.models.spline.fit_spline`).
    """
    from pipeline.models.fit import FitData  # fit.py imports this module

    spline = fit_spline(data.alpha, data.shapes, data.lower, data.upper, seed)
    grid = dense_grid(data.alpha, data.lower, data.upper)
    return FitData(
        grid, spline.predict(grid), data.s0_filled(), data.lower, data.upper, data.marker_ids
    )
