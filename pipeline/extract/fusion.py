"""Robust fusion of one marker's observations across frames and cameras.

Each observation is a cube-frame point with a weight. Outliers are rejected by their distance to
the coordinate-wise median: a point further than ``k`` robust sigmas (1.4826 x the median
absolute deviation of those distances, never below ``floor``) is dropped. The rest are averaged
with weights cos²θ / z⁴, the inverse variance of a depth error whose standard deviation grows
with z² (RealSense's depth-RMS model) and with 1/cos θ on a surface seen at angle θ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config.keys import default
from pipeline.errors import ConfigError

__all__ = ["FusionConfig", "Fused", "view_weight", "fuse_points"]

_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class FusionConfig:
    """Outlier rejection for fusion.

    Attributes:
        mad_k: Points beyond this many robust sigmas from the median are rejected.
        floor_m: Smallest rejection radius [m]: agreement within it is never an outlier.
    """

    mad_k: float = default("extract.fusion", "mad_k")
    floor_m: float = default("extract.fusion", "floor_m")

    def __post_init__(self) -> None:
        if not self.mad_k > 0 or not self.floor_m > 0:
            raise ConfigError(
                f"extract.fusion: mad_k and floor_m must be positive, got {self.mad_k}, {self.floor_m}"
            )


@dataclass(frozen=True)
class Fused:
    """A fused position.

    Attributes:
        position: Weighted mean of the inliers [m], shape (3,); NaN when there were none.
        count: Observations kept.
        rejected: Observations rejected as outliers.
        spread: Weighted RMS distance of the inliers from ``position`` [m]; NaN when none.
    """

    position: np.ndarray
    count: int
    rejected: int
    spread: float


def view_weight(cos_view: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Inverse-variance weight cos²θ / z⁴ of observations.

    Args:
        cos_view: Cosine of the angle between the marker normal and the line of sight, shape (n,).
        depth: Distance along the optical axis [m], shape (n,).
    """
    return np.asarray(cos_view, dtype=float) ** 2 / np.asarray(depth, dtype=float) ** 4


def fuse_points(points: np.ndarray, weights: np.ndarray, config: FusionConfig) -> Fused:
    """Robust weighted mean of points.

    Args:
        points: Observed positions [m], shape (n, 3).
        weights: Non-negative weights, shape (n,).
        config: Outlier rejection settings.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    weights = np.asarray(weights, dtype=float).reshape(-1)
    if points.shape[0] == 0:
        return Fused(np.full(3, np.nan), 0, 0, float("nan"))
    med = np.median(points, axis=0)
    dist = np.linalg.norm(points - med, axis=1)
    radius = max(config.mad_k * _MAD_TO_SIGMA * float(np.median(dist)), config.floor_m)
    keep = dist <= radius
    p, w = points[keep], weights[keep]
    if w.sum() <= 0:
        w = np.ones(len(p))
    mean = (w[:, None] * p).sum(axis=0) / w.sum()
    spread = float(np.sqrt((w * ((p - mean) ** 2).sum(axis=1)).sum() / w.sum()))
    return Fused(mean, int(keep.sum()), int((~keep).sum()), spread)
