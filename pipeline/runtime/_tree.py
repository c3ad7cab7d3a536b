"""Walking a binary decision tree stored as plain arrays (numpy only).

The layout is scikit-learn's ``tree_``: node 0 is the root; node ``i`` tests
``x[feature[i]] <= threshold[i]`` and continues at ``left[i]`` when true, else at
``right[i]``; a leaf has ``left[i] == right[i] == -1``. A value that is NaN goes the way of
``nan_left[i]`` (the child that held more training samples). The walk is vectorised over a
batch and costs O(depth) array operations.
"""

from __future__ import annotations

import numpy as np

__all__ = ["walk_tree", "tree_depth"]


def walk_tree(
    feature: np.ndarray,
    threshold: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    x: np.ndarray,
    nan_left: np.ndarray | None = None,
) -> np.ndarray:
    """Leaf node reached by each row of ``x``.

    Args:
        feature: Feature tested at each node, shape (K,), int; ignored at leaves.
        threshold: Threshold at each node, shape (K,), in the units of ``x``.
        left: Left child of each node (``x[f] <= t``), shape (K,), -1 at leaves.
        right: Right child of each node, shape (K,), -1 at leaves.
        x: Points, shape (B, F).
        nan_left: Direction of a NaN feature value at each node, shape (K,), bool; when None
            a NaN goes right (comparisons with NaN are false).

    Returns:
        Leaf node index per point, shape (B,), int64.
    """
    node = np.zeros(x.shape[0], dtype=np.int64)
    rows = np.arange(x.shape[0])
    while True:
        inner = left[node] >= 0
        if not inner.any():
            return node
        value = x[rows, np.maximum(feature[node], 0)]
        go_left = value <= threshold[node]
        if nan_left is not None:
            go_left = np.where(np.isnan(value), nan_left[node], go_left)
        node = np.where(inner, np.where(go_left, left[node], right[node]), node)


def tree_depth(left: np.ndarray, right: np.ndarray) -> int:
    """Depth of the tree (0 for a single leaf)."""
    depth = np.zeros(left.shape[0], dtype=np.int64)
    for i in range(left.shape[0]):  # children always follow their parent
        for child in (left[i], right[i]):
            if child >= 0:
                depth[child] = depth[i] + 1
    return int(depth.max(initial=0))
