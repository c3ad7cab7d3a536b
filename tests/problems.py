"""Named fixture problems for the IK solver tests: small, fast, deterministic."""

from __future__ import annotations

import numpy as np


def random_regions(seed: int, r: int = 6, n: int = 9, p: int = 2) -> dict[str, np.ndarray]:
    """R random affine models J α + c on random boxes inside [−1, 1]ᴾ, well scaled."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1.0, 0.0, (r, p))
    hi = lo + rng.uniform(0.2, 1.0, (r, p))
    return {
        "J": rng.normal(size=(r, n, p)),
        "c": rng.normal(size=(r, n)),
        "lo": lo,
        "hi": hi,
        "weights": rng.uniform(0.5, 2.0, n),
        "goal": 2.0 * rng.normal(size=n),
    }


def steps_scaled_regions(seed: int, r: int = 40, n: int = 9) -> dict[str, np.ndarray]:
    """A finger-like grid: P = 2 motors in steps (0..450, 0..1500), shapes in metres."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(r)))
    e0, e1 = np.linspace(0, 450, side + 1), np.linspace(0, 1500, side + 1)
    lo = np.array([[e0[i], e1[j]] for i in range(side) for j in range(side)])[:r]
    hi = np.array([[e0[i + 1], e1[j + 1]] for i in range(side) for j in range(side)])[:r]
    J = rng.normal(scale=1e-4, size=(r, n, 2))
    c = rng.normal(scale=0.05, size=(r, n))
    return {"J": J, "c": c, "lo": lo, "hi": hi}


def random_polytope(
    seed: int, p: int = 2, extra: int = 5
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A bounded polytope (the unit box cut by random half-spaces) and a convex PSD QP: H, f, A, b."""
    rng = np.random.default_rng(seed)
    A = np.vstack([np.eye(p), -np.eye(p), rng.normal(size=(extra, p))])
    b = np.concatenate([np.ones(2 * p), rng.uniform(0.1, 1.0, extra)])
    jr = rng.normal(size=(int(rng.integers(1, p + 3)), p))
    return jr.T @ jr, 3.0 * rng.normal(size=p), A, b
