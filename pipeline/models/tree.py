"""The adaptive ``tree`` partition: axis-aligned splits that reduce the validation error.

Best-first growth from the whole motor box. For each leaf, every split between consecutive
distinct sampled values of every motor is scored by the leave-one-out (PRESS) error of the
two children's order-k least-squares fits, computed in closed form from the hat matrix; the
leaf whose best split lowers its PRESS the most is split next, until R leaves (or no leaf
can be split). A child must keep ``min_leaf`` samples and k + 1 distinct values per motor, so
every leaf's polynomial is identifiable. Because growth is greedy and deterministic, the tree
with R leaves is the first R - 1 splits of the tree grown to any larger R:
:class:`TreeGrowth` grows once and cuts at every R (which is how validate sweeps R).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.models.regression import press, press_many
from pipeline.runtime.model import monomials
from pipeline.runtime.partition import Partition

__all__ = ["TreeGrowth", "grow_tree"]

_MAX_CANDIDATES = 24  # thresholds tried per motor and leaf (evenly spread over the distinct values)


def _box_features(alpha: np.ndarray, box: np.ndarray, exponents: np.ndarray) -> np.ndarray:
    centre = box.mean(axis=1)
    half = np.where(box[:, 1] > box[:, 0], (box[:, 1] - box[:, 0]) / 2.0, 1.0)
    return monomials((alpha - centre) / half, exponents)


@dataclass(frozen=True)
class TreeGrowth:
    """A tree grown split by split; :meth:`partition` cuts it at any number of leaves.

    Attributes:
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
        feature: Split motor per node, shape (K,) (-1 for nodes never split).
        threshold: Split threshold per node [steps], shape (K,).
        left: Left child per node, shape (K,) (-1 for nodes never split).
        right: Right child per node, shape (K,).
        boxes: Box of every node [steps], shape (K, P, 2).
        order: Split order: ``order[i]`` is the node split at step i, shape (K_splits,).
    """

    lower: np.ndarray
    upper: np.ndarray
    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    boxes: np.ndarray
    order: np.ndarray

    @property
    def max_leaves(self) -> int:
        """Largest number of leaves the growth reached."""
        return int(self.order.shape[0]) + 1

    def partition(self, leaves: int) -> Partition:
        """The partition made of the first ``leaves - 1`` splits (leaves numbered in node order)."""
        leaves = max(1, min(leaves, self.max_leaves))
        k = 2 * (leaves - 1) + 1  # nodes that exist after leaves - 1 splits
        inner = np.zeros(k, dtype=bool)
        inner[self.order[: leaves - 1]] = True
        left = np.where(inner, self.left[:k], -1)
        right = np.where(inner, self.right[:k], -1)
        region = np.full(k, -1, dtype=np.int64)
        region[~inner] = np.arange(int((~inner).sum()))
        return Partition(
            kind="tree",
            lower=self.lower,
            upper=self.upper,
            boxes=self.boxes[:k][~inner].copy(),
            tree_feature=np.where(inner, self.feature[:k], -1),
            tree_threshold=np.where(inner, self.threshold[:k], 0.0),
            tree_left=left,
            tree_right=right,
            tree_region=region,
        )


def _best_split(
    alpha: np.ndarray,
    u: np.ndarray,
    box: np.ndarray,
    exponents: np.ndarray,
    min_leaf: int,
    ridge: float,
) -> tuple[float, int, float]:
    """(children's PRESS, motor, threshold) of a leaf's best split; (inf, -1, 0) if none.

    Every threshold of a motor is scored in one batched :func:`press_many` call per side.
    """
    order = int(exponents.sum(axis=1).max())
    best = (float("inf"), -1, 0.0)
    for p in range(alpha.shape[1]):
        values = np.unique(alpha[:, p])
        if values.shape[0] < 2 * (order + 1):
            continue
        mids = (values[:-1] + values[1:]) / 2.0
        cut = np.arange(order, mids.shape[0] - order)  # k + 1 distinct values on each side
        if cut.shape[0] > _MAX_CANDIDATES:
            cut = cut[np.linspace(0, cut.shape[0] - 1, _MAX_CANDIDATES).round().astype(int)]
        thresholds = mids[cut]
        go_left = alpha[None, :, p] <= thresholds[:, None]  # (C, n)
        n_left = go_left.sum(axis=1)
        keep = np.minimum(n_left, alpha.shape[0] - n_left) >= min_leaf
        if not keep.any():
            continue
        thresholds, go_left = thresholds[keep], go_left[keep]
        score = np.zeros(thresholds.shape[0])
        for side, rows in ((1, go_left), (0, ~go_left)):
            boxes = np.repeat(box[None], thresholds.shape[0], axis=0)  # (C, P, 2)
            boxes[:, p, side] = thresholds
            centre = boxes.mean(axis=2)  # (C, P)
            half = np.where(
                boxes[:, :, 1] > boxes[:, :, 0], (boxes[:, :, 1] - boxes[:, :, 0]) / 2, 1.0
            )
            z = (alpha[None] - centre[:, None]) / half[:, None]  # (C, n, P)
            x = monomials(z.reshape(-1, z.shape[2]), exponents).reshape(z.shape[0], z.shape[1], -1)
            score += press_many(x, u, rows, ridge)
        i = int(np.argmin(score))  # the first of equal scores, as the scalar loop kept
        if score[i] < best[0]:
            best = (float(score[i]), p, float(thresholds[i]))
    return best


def grow_tree(
    alpha: np.ndarray,
    u: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    exponents: np.ndarray,
    max_leaves: int,
    *,
    min_leaf: int,
    ridge: float = 0.0,
) -> TreeGrowth:
    """Grow the adaptive tree up to ``max_leaves`` leaves.

    Args:
        alpha: Sample motor positions [steps], shape (S, P).
        u: Sample displacements from rest [m], shape (S, N) (NaN allowed).
        lower: Lower motor limits [steps], shape (P,).
        upper: Upper motor limits [steps], shape (P,).
        exponents: Monomial exponents of the order-k model, shape (T, P).
        max_leaves: Number of leaves to grow to.
        min_leaf: Fewest samples a leaf may hold.
        ridge: Ridge weight λ of the fits that score the splits.
    """
    p = alpha.shape[1]
    root = np.stack([lower, upper], axis=1).astype(np.float64)
    feature, threshold, left, right, boxes = [-1], [0.0], [-1], [-1], [root]
    rows = [np.arange(alpha.shape[0])]
    own = [press(_box_features(alpha, root, exponents), u, ridge)]
    cand = [_best_split(alpha, u, root, exponents, min_leaf, ridge)]
    order: list[int] = []
    leaves = {0}
    while len(leaves) < max_leaves:
        gains = [
            (own[n] - cand[n][0] if np.isfinite(cand[n][0]) else -np.inf, -n)
            for n in sorted(leaves)
        ]
        gain, neg = max(gains)
        if gain == -np.inf:
            break
        node = -neg
        _, axis, thr = cand[node]
        feature[node], threshold[node] = axis, thr
        go_left = alpha[rows[node], axis] <= thr
        for side in (go_left, ~go_left):
            child_box = boxes[node].copy()
            child_box[axis, 1 if side is go_left else 0] = thr
            child_rows = rows[node][side]
            feature.append(-1), threshold.append(0.0), left.append(-1), right.append(-1)
            boxes.append(child_box)
            rows.append(child_rows)
            a, uu = alpha[child_rows], u[child_rows]
            own.append(press(_box_features(a, child_box, exponents), uu, ridge))
            cand.append(_best_split(a, uu, child_box, exponents, min_leaf, ridge))
            leaves.add(len(boxes) - 1)
        left[node], right[node] = len(boxes) - 2, len(boxes) - 1
        leaves.discard(node)
        order.append(node)
    return TreeGrowth(
        lower=np.asarray(lower, dtype=np.float64),
        upper=np.asarray(upper, dtype=np.float64),
        feature=np.array(feature, dtype=np.int64),
        threshold=np.array(threshold, dtype=np.float64),
        left=np.array(left, dtype=np.int64),
        right=np.array(right, dtype=np.int64),
        boxes=np.array(boxes).reshape(-1, p, 2),
        order=np.array(order, dtype=np.int64),
    )
