"""Monomials of total degree <= k in P variables, in graded order.

Row 0 is the constant, rows 1..P the linear terms z_1..z_P (so a first-order model's
coefficients are [c; J] directly), then each higher degree in turn, lexicographically
decreasing within a degree. The runtime evaluates them with
:func:`pipeline.runtime.model.monomials`.
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["monomial_exponents", "n_terms"]


def monomial_exponents(n_vars: int, order: int) -> np.ndarray:
    """Exponents of every monomial of total degree <= ``order``.

    Args:
        n_vars: Number of variables P (>= 1).
        order: Total degree k (>= 0).

    Returns:
        Exponents, shape (T, P), int64, T = C(P + k, k).
    """
    if n_vars < 1 or order < 0:
        raise ValueError(f"need n_vars >= 1 and order >= 0; got {n_vars}, {order}")
    rows: list[tuple[int, ...]] = []
    for degree in range(order + 1):
        for combo in itertools.combinations_with_replacement(range(n_vars), degree):
            rows.append(tuple(combo.count(p) for p in range(n_vars)))
    return np.array(rows, dtype=np.int64).reshape(-1, n_vars)


def n_terms(n_vars: int, order: int) -> int:
    """Number of monomials T of total degree <= ``order`` in ``n_vars`` variables."""
    from math import comb

    return comb(n_vars + order, order)
