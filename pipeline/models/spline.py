"""A thin-plate spline of the shape on α, its smoothing chosen by inner cross-validation.

The spline is scipy's ``RBFInterpolator(kernel="thin_plate_spline", smoothing=λ)``: the
function of least bending energy plus λ times the squared misfit, with a first-degree
polynomial tail (scipy's default for this kernel). α enters in steps divided by the largest
motor half-range, so every motor is measured in the same unit (a step is a step) and the
inputs are of order one whatever the motor limits. λ is the candidate of :data:`SMOOTHING`
with the lowest squared error over an inner ``INNER_FOLDS``-fold split of the samples
it is given (a seeded permutation dealt round-robin); the spline is then refitted on all of
them with that λ. Nothing about the data set is fixed beforehand but the candidate list,
which spans eight decades.

Each output (shape-vector entry) is fitted on the samples where it was observed; outputs that
share an observation pattern are fitted together, as in :mod:`pipeline.models.regression`.
Both the ``rbf`` peer of ``softik validate`` and the spline-distilled local models
(:mod:`pipeline.models.distil`) use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.errors import FitError

__all__ = ["INNER_FOLDS", "SMOOTHING", "Spline", "fit_spline", "inner_folds", "min_spline_samples"]

SMOOTHING = tuple(float(v) for v in np.logspace(-7.0, 1.0, 17))
"""Candidate smoothing weights λ (scipy's ``smoothing``), half a decade apart."""

INNER_FOLDS = 3
"""Folds of the inner cross-validation that picks λ."""


def inner_folds(n: int, folds: int, seed: int) -> np.ndarray:
    """Inner fold of each of ``n`` samples, shape (n,): a seeded permutation dealt round-robin."""
    out = np.empty(n, dtype=np.int64)
    out[np.random.default_rng(seed).permutation(n)] = np.arange(n) % folds
    return out


def min_spline_samples(n_motors: int) -> int:
    """Fewest observed samples the spline needs: each inner training fold must hold P + 2.

    The first-degree tail has P + 1 coefficients; one sample more leaves the spline something
    to bend through.
    """
    need = n_motors + 2
    return math.ceil(need * INNER_FOLDS / (INNER_FOLDS - 1))


def _scale(lower: np.ndarray, upper: np.ndarray) -> float:
    half = float(np.max((np.asarray(upper) - np.asarray(lower)) / 2.0))
    return half if half > 0 else 1.0


def _interpolant(x: np.ndarray, y: np.ndarray, smoothing: float):  # noqa: ANN202
    from scipy.interpolate import RBFInterpolator

    return RBFInterpolator(x, y, kernel="thin_plate_spline", smoothing=smoothing)


def _cv_error(x: np.ndarray, y: np.ndarray, fold: np.ndarray, smoothing: float) -> float:
    """Mean squared inner-CV error [m²] of one λ (inf when a fit is singular)."""
    total = 0.0
    for k in range(INNER_FOLDS):
        train, test = fold != k, fold == k
        try:
            pred = _interpolant(x[train], y[train], smoothing)(x[test])
        except (np.linalg.LinAlgError, ValueError):
            return float("inf")
        total += float(((pred - y[test]) ** 2).sum())
    return total


@dataclass(frozen=True, eq=False)
class Spline:
    """A fitted thin-plate spline of the shape vector on α.

    Attributes:
        groups: Per observation pattern, the output columns it predicts, shape (n_cols,).
        interpolants: One scipy ``RBFInterpolator`` per group.
        smoothing: The λ chosen for each group.
        scale: The steps-to-input divisor (largest motor half-range) [steps].
        n_outputs: Length N of the shape vector.
    """

    groups: tuple[np.ndarray, ...]
    interpolants: tuple[object, ...]
    smoothing: tuple[float, ...]
    scale: float
    n_outputs: int

    def predict(self, alpha: np.ndarray) -> np.ndarray:
        """Shapes [m], shape (B, N), at motor positions ``alpha`` [steps], shape (B, P)."""
        x = np.asarray(alpha, dtype=np.float64) / self.scale
        out = np.empty((x.shape[0], self.n_outputs))
        for cols, f in zip(self.groups, self.interpolants, strict=True):
            out[:, cols] = f(x)  # type: ignore[operator]
        return out


def fit_spline(
    alpha: np.ndarray, shapes: np.ndarray, lower: np.ndarray, upper: np.ndarray, seed: int
) -> Spline:
    """Fit the spline, λ by inner cross-validation (see the module docstring).

    Args:
        alpha: Motor positions [steps], shape (S, P).
        shapes: Shape vectors [m], shape (S, N), NaN where unobserved.
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
        seed: Seed of the inner split.

    Raises:
        FitError: Some output is observed in fewer samples than :func:`min_spline_samples`.
    """
    scale = _scale(lower, upper)
    x = np.asarray(alpha, dtype=np.float64) / scale
    seen = np.isfinite(shapes)
    patterns, which = np.unique(seen.T, axis=0, return_inverse=True)
    need = min_spline_samples(alpha.shape[1])
    groups, interpolants, chosen = [], [], []
    for k, pattern in enumerate(patterns):
        cols = np.flatnonzero(which.ravel() == k)
        rows = np.flatnonzero(pattern)
        if rows.shape[0] < need:
            raise FitError(
                f"a thin-plate spline on {alpha.shape[1]} motors needs at least {need} samples "
                f"(its inner {INNER_FOLDS}-fold smoothing choice), but outputs {cols.tolist()} "
                f"are observed in {rows.shape[0]}; record more samples"
            )
        xs, ys = x[rows], shapes[rows][:, cols]
        fold = inner_folds(rows.shape[0], INNER_FOLDS, seed)
        errors = [_cv_error(xs, ys, fold, s) for s in SMOOTHING]
        best = int(np.argmin(errors))
        if not np.isfinite(errors[best]):
            raise FitError(
                f"every thin-plate spline fit of outputs {cols.tolist()} is singular; "
                "the samples must not all lie on one line of the motor box"
            )
        groups.append(cols)
        interpolants.append(_interpolant(xs, ys, SMOOTHING[best]))
        chosen.append(SMOOTHING[best])
    return Spline(tuple(groups), tuple(interpolants), tuple(chosen), scale, shapes.shape[1])
