"""Checking IK goals: a full shape vector, a subset of markers, or a tip point.

A goal is a shape vector [m] of length N = 3M (marker j's x, y, z at entries 3j..3j+2).
NaN entries are left out of the objective, so a partial goal is a full-length vector with NaN
where it says nothing; :func:`expand_goal` builds one from a subset of markers. Weights
(N,) ≥ 0 scale each coordinate's squared error. Everything a controller could get wrong is a
:class:`~pipeline.errors.BadGoalError` naming the problem: a wrong length, no finite entry,
an infinite entry, an entry beyond ±10 m (:data:`pipeline.table.MAX_POSITION_M`: no marker
of a learning cube gets there, and squaring such entries overflows), a negative or non-finite
weight, an unknown marker.

numpy and the standard library only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pipeline.errors import BadGoalError
from pipeline.table import MAX_POSITION_M

__all__ = ["check_goal", "check_goals", "expand_goal"]


def check_goal(
    goal: object, n: int, weights: object = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate one goal; return it with NaN replaced by 0 and the effective weights.

    A complete goal (every entry finite) without weights, the common case, is returned as is
    with weights None, so that callers can use their precomputed unweighted problem.

    Args:
        goal: Goal shape [m], shape (N,); NaN entries are ignored.
        n: Expected length N.
        weights: Coordinate weights ≥ 0, shape (N,); default ones.

    Returns:
        The goal with ignored entries set to 0, shape (N,), and the weights with ignored
        entries set to 0, shape (N,) (None for a complete goal without weights).

    Raises:
        BadGoalError: See the module docstring.
    """
    try:
        g = np.asarray(goal, dtype=float)
    except (TypeError, ValueError) as e:
        raise BadGoalError(
            f"goal must be {n} numbers (x, y, z per marker, in metres); got {goal!r}"
        ) from e
    if g.shape != (n,):
        raise BadGoalError(f"goal must have {n} entries (3 per marker), got shape {g.shape}")
    # No NaN, inf or entry beyond the bound: ‖g‖ ≤ the bound implies it (math.hypot: cheaper
    # than any numpy reduction here, and it neither overflows nor warns); else the exact test.
    if weights is None and (
        math.hypot(*g.tolist()) <= MAX_POSITION_M or np.abs(g).max(initial=0.0) <= MAX_POSITION_M
    ):
        return g, None
    if np.isinf(g).any():
        raise BadGoalError(
            f"goal has infinite entries at {np.flatnonzero(np.isinf(g)).tolist()}; use NaN to leave a coordinate out"
        )
    _check_bound(g)
    seen = ~np.isnan(g)
    w = _weights(weights, n)
    w = np.where(seen, w, 0.0)
    if not np.any(w > 0):
        raise BadGoalError(
            "goal has no finite entry with a positive weight; give at least one marker coordinate"
        )
    return np.where(seen, g, 0.0), w


def check_goals(
    goals: object, n: int, weights: object = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate a batch of goals, shape (B, N); returns goals (B, N) and weights (B, N).

    As for :func:`check_goal`, complete goals without weights come back as they are, with
    weights None.

    Raises:
        BadGoalError: A goal is malformed; the message names its row.
    """
    try:
        g = np.asarray(goals, dtype=float)
    except (TypeError, ValueError) as e:
        raise BadGoalError(f"goals must be a (B, {n}) array of numbers") from e
    if g.ndim != 2 or g.shape[1] != n:
        raise BadGoalError(f"goals must have shape (B, {n}), got {g.shape}")
    if weights is None and np.abs(g).max(initial=0.0) <= MAX_POSITION_M:  # no NaN, inf, huge
        return g, None
    if np.isinf(g).any():
        row = int(np.flatnonzero(np.isinf(g).any(axis=1))[0])
        raise BadGoalError(f"goal {row} has infinite entries; use NaN to leave a coordinate out")
    _check_bound(g)
    seen = ~np.isnan(g)
    w = np.where(seen, _weights(weights, n), 0.0)
    empty = ~np.any(w > 0, axis=1)
    if empty.any():
        raise BadGoalError(
            f"goal {int(np.flatnonzero(empty)[0])} has no finite entry with a positive weight"
        )
    return np.where(seen, g, 0.0), w


def _check_bound(g: np.ndarray) -> None:
    """Refuse entries beyond ±MAX_POSITION_M (NaN entries are left out, so they pass)."""
    with np.errstate(invalid="ignore"):
        far = np.abs(g) > MAX_POSITION_M
    if far.any():
        where = np.argwhere(far)[0].tolist()
        raise BadGoalError(
            f"goal entry {where} is {float(g[tuple(where)]):g} m, beyond ±{MAX_POSITION_M:g} m: "
            "no marker of a learning cube gets there; goals are in metres"
        )


def _weights(weights: object, n: int) -> np.ndarray:
    if weights is None:
        return np.ones(n)
    try:
        w = np.asarray(weights, dtype=float)
    except (TypeError, ValueError) as e:
        raise BadGoalError(f"weights must be {n} non-negative numbers") from e
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise BadGoalError(f"weights must be {n} finite non-negative numbers, got shape {w.shape}")
    return w


def expand_goal(points: object, markers: Sequence[int], marker_ids: Sequence[int]) -> np.ndarray:
    """A full-length goal from positions of some markers, NaN elsewhere.

    Args:
        points: Goal positions [m], shape (K, 3) or (3K,), one row per entry of ``markers``.
        markers: Marker ids the rows refer to, length K.
        marker_ids: The model's marker ids, in shape-vector order, length M.

    Returns:
        Goal shape [m], shape (3M,), NaN for markers not given.

    Raises:
        BadGoalError: Unknown or repeated marker ids, or a shape mismatch.
    """
    ids = [int(m) for m in marker_ids]
    want = [int(m) for m in markers]
    unknown = [m for m in want if m not in ids]
    if unknown:
        raise BadGoalError(f"markers {unknown} are not in the model; known marker ids: {ids}")
    if len(set(want)) != len(want):
        raise BadGoalError(f"markers {want} repeat an id; give each marker once")
    try:
        pts = np.asarray(points, dtype=float).reshape(len(want), 3)
    except (TypeError, ValueError) as e:
        raise BadGoalError(f"give {len(want)} points of 3 coordinates for markers {want}") from e
    goal = np.full(3 * len(ids), np.nan)
    for row, m in enumerate(want):
        j = ids.index(m)
        goal[3 * j : 3 * j + 3] = pts[row]
    return goal
