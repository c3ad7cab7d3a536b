"""Validation metrics of a fitted model on held-out samples.

Forward error: the distance between predicted and measured marker positions, per marker and
sample, over the markers that were observed [mm]; reported as its mean and 95th percentile.
IK error: the held-out samples' own measured shapes are the goals; the control error is
‖α̂ − α‖ [steps] (mean over samples) and the shape residual is the mean per-marker distance
between the model's prediction at α̂ and the goal [mm].
"""

from __future__ import annotations

import numpy as np

from pipeline.runtime.model import LocalPolyModel

__all__ = ["marker_distances_mm", "forward_errors", "ik_errors", "prediction_errors"]


def marker_distances_mm(predicted: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Per-marker distances [mm], shape (B, M), NaN where the marker was not measured.

    Args:
        predicted: Shapes [m], shape (B, N).
        measured: Shapes [m], shape (B, N), NaN where unobserved.
    """
    diff = (predicted - measured).reshape(predicted.shape[0], -1, 3)
    return np.linalg.norm(diff, axis=2) * 1000.0


def forward_errors(
    model: LocalPolyModel, alpha: np.ndarray, shapes: np.ndarray
) -> tuple[float, float]:
    """Mean and 95th percentile of the forward error [mm] on samples (alpha (B, P), shapes (B, N))."""
    return prediction_errors(model.predict(alpha), shapes)


def prediction_errors(predicted: np.ndarray, measured: np.ndarray) -> tuple[float, float]:
    """Mean and 95th percentile [mm] of the per-marker distances of two shape arrays (B, N) [m]."""
    d = marker_distances_mm(predicted, measured)
    d = d[np.isfinite(d)]
    return float(d.mean()), float(np.percentile(d, 95))


def ik_errors(
    alpha_true: np.ndarray, alpha_hat: np.ndarray, residual_mm: np.ndarray
) -> tuple[float, float]:
    """Mean control error ‖α̂ − α‖ [steps] and mean marker residual [mm].

    Args:
        alpha_true: The samples' motor positions [steps], shape (B, P).
        alpha_hat: The IK solutions [steps], shape (B, P).
        residual_mm: Per-marker residual of the solutions [mm], shape (B, M), NaN ignored.
    """
    control = np.linalg.norm(alpha_hat - alpha_true, axis=1)
    return float(control.mean()), float(np.nanmean(residual_mm))
