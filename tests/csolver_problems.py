"""Named bundles and goal sets for the C solver tests: first-order box bundles with 2 and 3 motors."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.export import export_bundle
from pipeline.models.fit import FitConfig, FitData, fit_model
from pipeline.runtime import IKBundle

CONFIGS = {
    "finger_tree46": ("finger", FitConfig(order=1, partition="tree", regions=46)),
    "finger_grid": ("finger", FitConfig(order=1, partition="grid", grid_shape=(3, 4))),
    "p3_tree": ("p3", FitConfig(order=1, partition="tree", regions=14)),
    "p3_grid": ("p3", FitConfig(order=1, partition="grid", grid_shape=(2, 3, 2))),
}
"""Bundle name → (data set, fit). ``finger``: the shared real finger data (P = 2, 3 markers);
``p3``: a smooth three-motor finger of :func:`three_motor_data`."""


def finger_data(folder: Path) -> FitData:
    """The shared finger data (alpha.csv, shapes.csv) as FitData, limits from the samples."""
    alpha = np.loadtxt(folder / "alpha.csv", delimiter=",")
    shapes = np.loadtxt(folder / "shapes.csv", delimiter=",")
    return FitData(
        alpha, shapes, shapes[0], alpha.min(axis=0), alpha.max(axis=0), np.arange(3, dtype=np.int64)
    )


def three_motor_data(samples: int = 1200, seed: int = 0) -> FitData:
    """Three tendons bending and stretching a 3-marker finger [m]: two bend angles and a length,
    each driven by the motors, so the shape has three degrees of freedom (a unique IK)."""
    rng = np.random.default_rng(seed)
    lower, upper = np.zeros(3), np.array([400.0, 600.0, 500.0])
    alpha = rng.uniform(lower, upper, (samples, 3))
    z = alpha / upper  # (S, 3) in [0, 1]
    bend_x = 0.6 * z[:, 0] - 0.5 * z[:, 1] + 0.2 * z[:, 0] * z[:, 2]
    bend_y = 0.7 * z[:, 2] - 0.3 * z[:, 1] ** 2
    cols = []
    for j, length in enumerate((0.04, 0.08, 0.12)):
        t = length * (1.0 + 0.1 * j) * (1.0 + 0.4 * z[:, 1] - 0.2 * z[:, 0] * z[:, 2])
        bx, by = bend_x * (j + 1) / 3, bend_y * (j + 1) / 3  # the bend grows along the finger
        cols += [t * np.sin(bx), t * np.sin(by), t * np.cos(bx) * np.cos(by)]
    shapes = np.stack(cols, axis=1)
    return FitData(alpha, shapes, shapes[0].copy(), lower, upper, np.array([3, 5, 8]))


def make_bundles(root: Path, finger_folder: Path) -> dict[str, Path]:
    """Fit and export every bundle of :data:`CONFIGS` into ``root``."""
    data = {"finger": finger_data(finger_folder), "p3": three_motor_data()}
    out = {}
    for name, (which, cfg) in CONFIGS.items():
        model = fit_model(data[which], cfg)
        model.save(root / f"{name}.model.npz", {"fit": cfg.to_json(), "table_sha256": "0" * 64})
        out[name] = root / f"{name}.npz"
        export_bundle(root / f"{name}.model.npz", out[name])
    return out


def goal_sets(ik: IKBundle, seed: int = 0) -> dict[str, list[tuple[np.ndarray, np.ndarray | None]]]:
    """Batches of goals [m], each with its weights (N,) or None, of every kind the C solver must
    answer as numpy does.

    ``full``: predictions at random α plus 1 mm noise; ``far``: 5 cm noise and a 30 cm
    offset; ``tip_nan``: only the tip, the rest NaN; ``tip_weights``: the same by zero
    weights over finite junk; ``nan``: 6 masks of left-out coordinates; ``weighted``: 6
    positive weightings; ``border``: the model's own shape at points on faces shared by two
    regions (a tie between them, or nearly); ``few``: 8 masks keeping only P or P + 1
    coordinates, with 0.1, 1 or 10 mm of noise (the worst-conditioned goals: a mask can leave
    the region Jacobian a condition number of 10⁴ to 10⁷).
    """
    rng = np.random.default_rng(seed)
    m, p = ik.model, ik.n_motors
    n = m.s0.shape[0]
    lo, hi = m.partition.boxes[..., 0], m.partition.boxes[..., 1]

    def shapes(count: int, noise: float) -> np.ndarray:
        a = rng.uniform(ik.lower, ik.upper, (count, p))
        return ik.predict(a) + rng.normal(scale=noise, size=(count, n))

    far = shapes(200, 0.05)
    far[:100] += 0.3
    tip = shapes(300, 1e-3)
    tip[:, : n - 3] = np.nan
    tip_w = np.zeros(n)
    tip_w[n - 3 :] = 1.0
    sets: dict[str, list[tuple[np.ndarray, np.ndarray | None]]] = {
        "full": [(shapes(500, 1e-3), None)],
        "far": [(far, None)],
        "tip_nan": [(tip, None)],
        "tip_weights": [(shapes(300, 0.1), tip_w)],
        "nan": [],
        "weighted": [(shapes(40, 3e-3), rng.uniform(0.2, 3.0, n)) for _ in range(6)],
    }
    for _ in range(6):
        keep = rng.permutation(n) < rng.integers(p + 1, n)
        g = shapes(50, 2e-3)
        g[:, ~keep] = np.nan
        sets["nan"].append((g, None))
    # (region, face) of the faces shared with a neighbour: lower faces 0..P-1, upper P..2P-1
    cells = np.argwhere(np.concatenate([lo > ik.lower, hi < ik.upper], axis=1))
    border = []
    for r, k in cells[rng.integers(0, len(cells), 300)]:
        a = rng.uniform(lo[r], hi[r])
        a[k % p] = lo[r, k % p] if k < p else hi[r, k % p]
        border.append(m.predict(a, region=int(r)))
    sets["border"] = [(np.array(border), None)]
    sets["few"] = []
    for _ in range(8):
        keep = rng.permutation(n) < p + rng.integers(0, 2)
        g = shapes(30, float(rng.choice([1e-4, 1e-3, 1e-2])))
        g[:, ~keep] = np.nan
        sets["few"].append((g, None))
    return sets
