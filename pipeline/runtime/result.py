"""What an IK solve returns: frozen results with α, objective, region, residuals and a status.

A solve never asserts. A goal the model cannot reach still gets the closest reachable α, with
the status :data:`IKStatus.OUTSIDE_WORKSPACE`; a solve that did not converge says so in its
status. Bad goals (wrong length, no finite entry, infinities) raise
:class:`~pipeline.errors.BadGoalError` before any solve.

numpy and the standard library only.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["IKStatus", "IKResult", "BatchIKResult", "Solution", "marker_residual_mm"]


class IKStatus(enum.StrEnum):
    """Outcome of one IK solve."""

    OPTIMAL = "optimal"
    """The goal is reached within the workspace tolerance; α is the exact constrained optimum."""
    OUTSIDE_WORKSPACE = "outside_workspace"
    """The goal is not reachable; α is the closest reachable solution (exact optimum)."""
    MAX_ITER = "max_iter"
    """An iterative solver stopped at its iteration limit; α is feasible but maybe not optimal."""


def marker_residual_mm(
    residual: np.ndarray, weights: np.ndarray, dim: int = 3, to_mm: float = 1e3
) -> np.ndarray:
    """Per-marker Euclidean residual over the coordinates that count, in millimetres.

    Args:
        residual: Prediction minus goal [m], shape (..., N) with N = M * dim.
        weights: Coordinate weights, shape (N,) or (..., N); a zero weight ignores a
            coordinate; None counts every coordinate.
        dim: Coordinates per marker (3 for points in space).
        to_mm: Factor from the shape unit to millimetres.

    Returns:
        Residual per marker [mm], shape (..., M); NaN for a marker none of whose coordinates count.
    """
    residual = np.asarray(residual, dtype=float)
    n = residual.shape[-1]
    if weights is None:  # every coordinate counts
        return (
            np.sqrt((residual * residual).reshape(*residual.shape[:-1], n // dim, dim).sum(axis=-1))
            * to_mm
        )
    if n % dim:
        raise ValueError(f"shape length {n} is not a multiple of the marker dimension {dim}")
    used = np.broadcast_to(np.asarray(weights) > 0, residual.shape)
    e = np.where(used, residual, 0.0).reshape(*residual.shape[:-1], n // dim, dim)
    seen = used.reshape(e.shape).any(axis=-1)
    return np.where(seen, to_mm * np.sqrt(np.sum(e * e, axis=-1)), np.nan)


def _frozen(arr: object, dtype: type | None = None) -> np.ndarray:
    arr = np.array(arr, dtype=dtype)  # always a copy: results never alias solver arrays
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Solution:
    """A solve's arrays for B goals, before the bundle turns them into results.

    Attributes:
        alpha: Motor positions [steps], shape (B, P).
        region: Region per goal, shape (B,).
        residual: s(α) − g [m] (0 where the weight is 0), shape (B, N).
        objective: ½ Σ w (s(α) − g)² [m²], shape (B,).
        converged: False where an iterative method stopped at its limit, shape (B,).
    """

    alpha: np.ndarray
    region: np.ndarray
    residual: np.ndarray
    objective: np.ndarray
    converged: np.ndarray

    @classmethod
    def stack(cls, parts: list[tuple]) -> Solution:
        """One solution from B one-goal tuples (α, region, residual, objective, converged)."""
        return cls(
            np.array([q[0] for q in parts]),
            np.array([q[1] for q in parts], dtype=np.int64),
            np.array([q[2] for q in parts]),
            np.array([q[3] for q in parts]),
            np.array([q[4] for q in parts], dtype=bool),
        )

    def fields(self) -> tuple[np.ndarray, ...]:
        """The arrays in field order (for concatenating chunks)."""
        return self.alpha, self.region, self.residual, self.objective, self.converged

    def or_better(self, other: Solution) -> Solution:
        """Per goal, ``other``'s row where its objective is strictly lower, else this one's."""
        take = other.objective < self.objective
        return Solution(
            *(
                np.where(take.reshape(-1, *[1] * (a.ndim - 1)), b, a)
                for a, b in zip(self.fields(), other.fields(), strict=True)
            )
        )


@dataclass(frozen=True, eq=False)
class IKResult:
    """One IK solution.

    Attributes:
        alpha: Motor positions [steps], shape (P,).
        objective: ½ Σ w_i (s_i(α) − g_i)² at α [m²] (weights as given, NaN goal entries ignored).
        region: Index of the model region that holds α.
        residual_mm: Distance between predicted and goal marker positions [mm], shape (M,);
            NaN for markers the goal leaves out.
        status: How the solve ended.
        rounded: True when α was rounded to whole steps and everything re-evaluated there.
    """

    alpha: np.ndarray
    objective: float
    region: int
    residual_mm: np.ndarray
    status: IKStatus
    rounded: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", _frozen(self.alpha, float))
        object.__setattr__(self, "residual_mm", _frozen(self.residual_mm, float))
        if not isinstance(self.status, IKStatus):
            object.__setattr__(self, "status", IKStatus(self.status))
        if self.alpha.ndim != 1:
            raise ValueError(f"alpha must have shape (P,), got {self.alpha.shape}")
        if not math.isfinite(self.objective):
            raise ValueError(
                f"objective must be finite for status {self.status.value}, got {self.objective}"
            )

    @property
    def ok(self) -> bool:
        """True when the goal was reached (status OPTIMAL)."""
        return self.status is IKStatus.OPTIMAL


@dataclass(frozen=True, eq=False)
class BatchIKResult:
    """Solutions for a batch of B goals, as arrays.

    Attributes:
        alpha: Motor positions [steps], shape (B, P).
        objective: Objective per goal [m²], shape (B,).
        region: Region index per goal, shape (B,).
        residual_mm: Residual per goal and marker [mm], shape (B, M).
        status: Status value per goal (strings of :class:`IKStatus`), shape (B,).
    """

    alpha: np.ndarray
    objective: np.ndarray
    region: np.ndarray
    residual_mm: np.ndarray
    status: np.ndarray

    def __post_init__(self) -> None:
        for name in ("alpha", "objective", "region", "residual_mm", "status"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        b = self.alpha.shape[0]
        if self.objective.shape != (b,) or self.region.shape != (b,) or self.status.shape != (b,):
            raise ValueError(
                "objective, region and status must have shape (B,) matching alpha (B, P)"
            )

    def __len__(self) -> int:
        return int(self.alpha.shape[0])

    def __getitem__(self, i: int) -> IKResult:
        return IKResult(
            self.alpha[i],
            float(self.objective[i]),
            int(self.region[i]),
            self.residual_mm[i],
            IKStatus(self.status[i]),
        )
