"""Named fixture problems for the model and validate tests: small, fast, exactly known."""

from __future__ import annotations

import numpy as np

from pipeline.models import FitData, monomial_exponents
from pipeline.runtime.model import monomials

LOWER = np.array([0.0, 0.0])
UPPER = np.array([400.0, 1000.0])


def grid_alpha(n0: int = 21, n1: int = 17) -> np.ndarray:
    """A full sweep of the motor box [steps], shape (n0 * n1, 2), first motor fastest."""
    a0, a1 = np.meshgrid(np.linspace(LOWER[0], UPPER[0], n0), np.linspace(LOWER[1], UPPER[1], n1))
    return np.stack([a0.ravel(), a1.ravel()], axis=1)


def polynomial_shapes(alpha: np.ndarray, order: int, markers: int = 2, seed: int = 0) -> np.ndarray:
    """Shapes [m] that are one global polynomial of total degree ``order`` in α."""
    rng = np.random.default_rng(seed)
    e = monomial_exponents(2, order)
    coef = rng.normal(scale=0.01, size=(e.shape[0], 3 * markers))
    z = (alpha - (LOWER + UPPER) / 2) / ((UPPER - LOWER) / 2)
    return monomials(z, e) @ coef


def data_for(alpha: np.ndarray, shapes: np.ndarray) -> FitData:
    """FitData over the standard box, s0 = the shape at α = 0 (first row)."""
    m = shapes.shape[1] // 3
    return FitData(alpha, shapes, shapes[0].copy(), LOWER, UPPER, np.arange(m, dtype=np.int64))
