"""The shape → region selector: a decision tree from a goal shape to the region it comes from.

As in the original learning-cube work, higher-order IK picks its region from the goal shape
instead of trying every region: a classification tree (scikit-learn's
``DecisionTreeClassifier``, fixed seed) is trained on the samples' shape vectors with their
region as the label, then stored as plain arrays (:class:`pipeline.runtime.model.Selector`)
that the runtime walks with numpy in O(depth). Unobserved shape entries in the training data
are filled with the model's own prediction; a NaN entry of a goal follows the child that held
more training samples.
"""

from __future__ import annotations

import numpy as np

from pipeline.runtime.model import Selector

__all__ = ["fit_selector"]


def fit_selector(
    shapes: np.ndarray, regions: np.ndarray, seed: int, max_depth: int | None = None
) -> Selector:
    """Train the selector tree.

    Args:
        shapes: Training shape vectors [m], shape (S, N), finite.
        regions: Region of each sample, shape (S,), int.
        seed: Random seed of the tree (ties between equally good splits).
        max_depth: Depth limit of the tree, None for unlimited.
    """
    from sklearn.tree import DecisionTreeClassifier

    clf = DecisionTreeClassifier(random_state=seed, max_depth=max_depth).fit(shapes, regions)
    tree = clf.tree_
    left = tree.children_left.astype(np.int64)
    right = tree.children_right.astype(np.int64)
    counts = tree.n_node_samples
    leaf = left < 0
    nan_left = np.where(leaf, False, counts[np.maximum(left, 0)] >= counts[np.maximum(right, 0)])
    label = clf.classes_[np.argmax(tree.value[:, 0, :], axis=1)].astype(np.int64)
    return Selector(
        feature=np.where(leaf, -1, tree.feature).astype(np.int64),
        threshold=np.where(leaf, 0.0, tree.threshold).astype(np.float64),
        left=left,
        right=right,
        nan_left=nan_left.astype(bool),
        region=np.where(leaf, label, -1).astype(np.int64),
    )
