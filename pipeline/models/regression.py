"""Least squares of one region's displacements on its monomials, with missing outputs.

For k = 1 this is the pseudo-inverse fit J = U A⁺ of the original learning-cube work (here in
normalised α, with the constant as the first feature). Each output (shape-vector entry) is
fitted on the samples where it was observed: outputs that share an observation pattern are
solved together. With ridge λ > 0 the solution minimises ‖X c − u‖² + λ‖c₁..‖² (the constant
is not penalised). Without ridge, a region whose samples do not determine every coefficient
(too few distinct positions along a motor for the order) is an error, not a silent
minimum-norm guess that would extrapolate wildly inside the region.
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import FitError

__all__ = ["solve_region", "press", "press_many"]


def _solve(x: np.ndarray, y: np.ndarray, ridge: float) -> tuple[np.ndarray, int]:
    """Coefficients (T, n_out) and the rank of the problem."""
    if ridge > 0.0:
        penalty = np.full(x.shape[1], ridge)
        penalty[0] = 0.0
        gram = x.T @ x + np.diag(penalty)
        return np.linalg.solve(gram, x.T @ y), x.shape[1]
    coef, _, rank, _ = np.linalg.lstsq(x, y, rcond=None)
    return coef, int(rank)


def solve_region(
    x: np.ndarray, u: np.ndarray, ridge: float = 0.0, what: str = "region"
) -> np.ndarray:
    """Coefficients of ``u ≈ x @ coef`` column by column, skipping NaN entries of ``u``.

    Args:
        x: Monomials of the region's samples, shape (n, T).
        u: Displacements [m], shape (n, N), NaN where unobserved.
        ridge: Ridge weight λ >= 0 (0: plain least squares).
        what: Name of the region for error messages.

    Returns:
        Coefficients, shape (T, N).

    Raises:
        FitError: Some output has fewer observed samples than the model has coefficients, or
            (without ridge) the samples do not determine every coefficient.
    """
    n, t = x.shape
    seen = np.isfinite(u)  # (n, N)
    coef = np.zeros((t, u.shape[1]))
    patterns, which = np.unique(seen.T, axis=0, return_inverse=True)
    for k, pattern in enumerate(patterns):
        cols = np.flatnonzero(which.ravel() == k)
        if pattern.sum() < t:
            outputs = "" if cols.shape[0] == u.shape[1] else f" for outputs {cols.tolist()}"
            raise FitError(
                f"{what} has {int(pattern.sum())} samples{outputs}, but a model with {t} coefficients "
                f"needs at least {t}; use fewer regions, a lower order, or neighbour borrowing"
            )
        coef[:, cols], rank = _solve(x[pattern], u[pattern][:, cols], ridge)
        if rank < t:
            raise FitError(
                f"{what}: its {int(pattern.sum())} samples determine only {rank} of the {t} coefficients "
                "(too few distinct positions along some motor); use fewer regions, a lower order, "
                "a ridge weight, or neighbour borrowing"
            )
    return coef


def press(x: np.ndarray, u: np.ndarray, ridge: float = 0.0) -> float:
    """Leave-one-out (PRESS) squared error of the fit ``u ≈ x @ coef`` [m²], NaN-free rows only.

    Uses the hat-matrix identity e_loo = e / (1 - h). Returns inf when some sample has
    leverage 1 (it cannot be predicted from the others) or there are no more samples than
    coefficients.

    Args:
        x: Monomials, shape (n, T).
        u: Displacements [m], shape (n, N); rows with any NaN are ignored.
        ridge: Ridge weight λ >= 0.
    """
    rows = np.isfinite(u).all(axis=1)
    x, u = x[rows], u[rows]
    n, t = x.shape
    if n <= t:
        return float("inf")
    penalty = np.full(t, ridge)
    penalty[0] = 0.0
    inv = np.linalg.pinv(x.T @ x + np.diag(penalty))
    h = np.einsum("it,ts,is->i", x, inv, x)
    if np.any(h > 1.0 - 1e-9):
        return float("inf")
    resid = u - x @ (inv @ (x.T @ u))
    return float(((resid / (1.0 - h)[:, None]) ** 2).sum())


def press_many(x: np.ndarray, u: np.ndarray, rows: np.ndarray, ridge: float = 0.0) -> np.ndarray:
    """:func:`press` of C fits at once, fit c using the samples ``rows[c]`` (batched, same values).

    Args:
        x: Monomials of every sample in each fit's own coordinates, shape (C, n, T).
        u: Displacements [m], shape (n, N); rows with any NaN are ignored.
        rows: Which samples each fit uses, shape (C, n), bool.
        ridge: Ridge weight λ >= 0.

    Returns:
        PRESS [m²] of each fit, shape (C,) (inf where :func:`press` gives inf).
    """
    c_count, _, t = x.shape
    rows = rows & np.isfinite(u).all(axis=1)[None, :]  # (C, n)
    u0 = np.where(np.isfinite(u), u, 0.0)
    xm = x * rows[:, :, None]
    penalty = np.full(t, ridge)
    penalty[0] = 0.0
    inv = np.linalg.pinv(np.einsum("cit,cis->cts", xm, xm) + np.diag(penalty))  # (C, T, T)
    h = np.einsum("cit,cts,cis->ci", x, inv, x)  # (C, n)
    coef = inv @ np.einsum("cit,in->ctn", xm, u0)  # (C, T, N)
    resid = u0[None] - x @ coef  # (C, n, N)
    denom = np.where(rows, 1.0 - h, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):  # leverage 1: inf below anyway
        score = (((resid / denom[:, :, None]) ** 2) * rows[:, :, None]).sum(axis=(1, 2))
    bad = (rows & (h > 1.0 - 1e-9)).any(axis=1) | (rows.sum(axis=1) <= t)
    return np.where(bad, np.inf, score)
