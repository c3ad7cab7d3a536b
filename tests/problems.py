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


def finger_shape(alpha: np.ndarray, p: int) -> np.ndarray:
    """A smooth P-tendon finger, (B, 9) [m]: 3 markers bend towards each tendon's side, shorten
    and twist about the base axis (four independent effects, so four tendons are not redundant)."""
    z = alpha / 1000.0
    angle = 2 * np.pi * np.arange(p) / p + 0.3
    bx, by = z @ np.cos(angle), z @ np.sin(angle)
    short = z @ (0.5 + 0.5 * np.arange(p) / p)
    twist = 0.4 * z @ (-1.0) ** np.arange(p)
    out = []
    for m in (1, 2, 3):
        t = m / 3
        length = 0.1 * t * (1 - 0.15 * short)
        x, y = length * np.sin(bx * t), length * np.sin(by * t)
        ct, st = np.cos(twist * t), np.sin(twist * t)
        out += [ct * x - st * y, st * x + ct * y, length * np.cos(np.hypot(bx, by) * t)]
    return np.stack(out, axis=-1)


def finger_data(p: int, rng: np.random.Generator, count: int = 1500):  # noqa: ANN201
    """``count`` samples of :func:`finger_shape` at uniform random α over [0, 1000]ᴾ steps
    (drawn from ``rng``), as the FitData a fit takes (3 markers)."""
    from pipeline.models.fit import FitData

    alpha = rng.uniform(0.0, 1000.0, (count, p))
    shapes = finger_shape(alpha, p)
    return FitData(alpha, shapes, shapes[0], np.zeros(p), np.full(p, 1000.0), np.arange(3))


def smooth_regions(p: int, r: int = 8, count: int = 1500, seed: int = 0) -> dict[str, np.ndarray]:
    """A grid of R box regions over [0, 1000]ᴾ steps, each the finger linearised at its centre.

    Goals: predictions at random α with 1 mm noise; a tenth far from the workspace (5 cm
    noise), and a tenth at random corners of the motor box.
    """
    rng = np.random.default_rng(seed)
    bins, left = [1] * p, r
    for axis in range(p):  # factorise R over the axes, largest factors first
        for f in range(int(round(left ** (1 / (p - axis)))) + 1, 0, -1):
            if f > 0 and left % f == 0:
                bins[axis], left = f, left // f
                break
    edges = [np.linspace(0, 1000, b + 1) for b in bins]
    cells = np.stack(np.meshgrid(*[np.arange(b) for b in bins], indexing="ij"), -1).reshape(-1, p)
    lo = np.array([[edges[a][i] for a, i in enumerate(cell)] for cell in cells])
    hi = np.array([[edges[a][i + 1] for a, i in enumerate(cell)] for cell in cells])
    mid = 0.5 * (lo + hi)
    h = 1e-3
    J = np.stack(
        [
            (finger_shape(mid + h * e, p) - finger_shape(mid - h * e, p)) / (2 * h)
            for e in np.eye(p)
        ],
        axis=-1,
    )  # (R, 9, P)
    c = finger_shape(mid, p) - np.einsum("rnp,rp->rn", J, mid)
    alpha = rng.uniform(0, 1000, (count, p))
    goals = finger_shape(alpha, p) + rng.normal(scale=1e-3, size=(count, 9))
    far = rng.random(count) < 0.1
    goals[far] += rng.normal(scale=0.05, size=(far.sum(), 9))
    corner = rng.random(count) < 0.1
    goals[corner] = finger_shape(1000.0 * rng.integers(0, 2, (corner.sum(), p)), p)
    return {"J": J, "c": c, "lo": lo, "hi": hi, "goals": goals}
