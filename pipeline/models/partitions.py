"""Building ``grid`` and ``kmeans`` partitions of the motor box (the ``tree`` one is in tree.py).

``grid`` splits each motor's range into equal intervals. Asked for R regions, it picks the
bins per axis whose product is within 25 % of R and whose cells span the most even number of
distinct sampled values on every axis (so a 46 × 16 sweep gets more bins along its first
axis). ``kmeans`` clusters the normalised samples with scikit-learn's k-means (fixed seed) and
assigns every point of the box to its nearest centre; see ``pipeline.runtime.partition``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from pipeline.errors import FitError
from pipeline.runtime.partition import Partition, normalise, voronoi_cells

__all__ = ["grid_partition", "grid_shape_for", "kmeans_partition", "single_region"]


def single_region(lower: np.ndarray, upper: np.ndarray) -> Partition:
    """The whole box as one region (a global model), as a 1 × … × 1 grid."""
    return grid_partition(lower, upper, (1,) * lower.shape[0])


def grid_partition(lower: np.ndarray, upper: np.ndarray, shape: tuple[int, ...]) -> Partition:
    """Equal intervals per motor.

    Args:
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
        shape: Bins per motor, length P, each >= 1.
    """
    p = lower.shape[0]
    if len(shape) != p or min(shape) < 1:
        raise FitError(
            f"grid shape {'x'.join(map(str, shape))} must give >= 1 bin for each of the {p} motors"
        )
    width = max(shape) + 1
    edges = np.zeros((p, width))
    for i, bins in enumerate(shape):
        row = np.linspace(lower[i], upper[i], bins + 1)
        edges[i, : bins + 1] = row
        edges[i, bins + 1 :] = row[-1]
    cells = np.array(list(itertools.product(*[range(b) for b in shape])), dtype=np.int64)  # C order
    boxes = np.empty((cells.shape[0], p, 2))
    for i in range(p):
        boxes[:, i, 0] = edges[i, cells[:, i]]
        boxes[:, i, 1] = edges[i, cells[:, i] + 1]
    return Partition(
        kind="grid",
        lower=np.asarray(lower, dtype=np.float64),
        upper=np.asarray(upper, dtype=np.float64),
        boxes=boxes,
        grid_shape=np.array(shape, dtype=np.int64),
        grid_edges=edges,
    )


def grid_shape_for(regions: int, alpha: np.ndarray) -> tuple[int, ...]:
    """Bins per motor for about ``regions`` grid cells on the samples ``alpha`` (S, P) [steps].

    Among the shapes whose product is within 25 % of ``regions`` (else the closest ones), the
    one whose cells hold the most even number of distinct sampled values per axis wins (the
    log-spread of values per cell plus twice the log-mismatch of the product is smallest).
    """
    p = alpha.shape[1]
    distinct = np.array([max(len(np.unique(alpha[:, i])), 1) for i in range(p)], dtype=np.float64)
    shapes = list(itertools.product(*[range(1, min(regions, int(d)) + 1) for d in distinct]))
    mismatch = {sh: abs(math.log(math.prod(sh) / regions)) for sh in shapes}
    spread = {sh: float(np.ptp(np.log(distinct / np.array(sh)))) for sh in shapes}
    close = [sh for sh in shapes if mismatch[sh] <= math.log(1.25)]
    if close:
        return min(close, key=lambda sh: (spread[sh] + 2.0 * mismatch[sh], sh))
    return min(shapes, key=lambda sh: (mismatch[sh], spread[sh], sh))


def kmeans_partition(
    alpha: np.ndarray, lower: np.ndarray, upper: np.ndarray, regions: int, seed: int
) -> Partition:
    """Nearest-centre cells of a k-means clustering of the samples in normalised α.

    Args:
        alpha: Sample motor positions [steps], shape (S, P).
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
        regions: Number of clusters R (<= number of distinct samples).
        seed: Random seed of the k-means initialisation.
    """
    from sklearn.cluster import KMeans

    z = normalise(alpha, lower, upper)
    distinct = len(np.unique(z, axis=0))
    if regions > distinct:
        raise FitError(
            f"kmeans with {regions} regions needs as many distinct samples; the data has {distinct}"
        )
    km = KMeans(n_clusters=regions, n_init=4, random_state=seed).fit(z)
    centres = km.cluster_centers_.astype(np.float64)
    order = np.lexsort(centres.T[::-1])  # deterministic region numbering: sorted centres
    centres = centres[order]
    cell_a, cell_b, cell_rows = voronoi_cells(centres, lower, upper)
    boxes = np.broadcast_to(np.stack([lower, upper], axis=1), (regions, lower.shape[0], 2)).copy()
    return Partition(
        kind="kmeans",
        lower=np.asarray(lower, dtype=np.float64),
        upper=np.asarray(upper, dtype=np.float64),
        boxes=boxes,
        centres=centres,
        cell_A=cell_a,
        cell_b=cell_b,
        cell_rows=cell_rows,
    )
