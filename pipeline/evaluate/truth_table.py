"""A shape table sampled from the simulator's ground truth, for tests and benchmarks only.

The pipeline's tables come from cameras (``record`` → ``extract``). This one skips them: each
command of a grid is solved on the simulator and the true marker centres become the row, with
optional Gaussian noise standing in for measurement error. A model fitted on it has no
measurement error, so its closed-loop error is model error alone; tests use it to get a small
bundle in seconds. Never feed it to a stage as if it were recorded.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.evaluate.targets import shape_vector
from pipeline.rig.finger import VirtualFinger
from pipeline.table import ShapeTable, make_table

__all__ = ["grid_commands", "truth_table"]


def grid_commands(finger: VirtualFinger, bins: Sequence[int]) -> np.ndarray:
    """A full grid of whole-step commands over the motor limits [steps], shape (Π bins, P)."""
    axes = [
        np.rint(np.linspace(lo, hi, n))
        for lo, hi, n in zip(finger.motors.min_steps, finger.motors.max_steps, bins, strict=True)
    ]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def truth_table(
    finger: VirtualFinger, alpha: np.ndarray, noise_m: float = 0.0, seed: int = 0
) -> ShapeTable:
    """Solve every command and tabulate the true marker centres (cube frame).

    Args:
        finger: The simulated robot.
        alpha: Whole-step commands [steps], shape (S, P); one should be α = 0 (the rest shape).
        noise_m: Standard deviation of Gaussian noise added to every coordinate [m].
        seed: Seed of that noise.
    """
    ids = list(finger.spec.markers.ids)
    shapes = np.stack([shape_vector(finger.solve(a), ids) for a in alpha])  # (S, 3M)
    if noise_m > 0:
        shapes = shapes + np.random.default_rng(seed).normal(0.0, noise_m, shapes.shape)
    limits = np.stack([finger.motors.min_steps, finger.motors.max_steps], axis=1).astype(float)
    source = {
        "kind": "simulator ground truth",
        "seed": finger.ground_truth.seed,
        "noise_m": noise_m,
        "sha256": None,
    }
    return make_table(alpha, shapes, ids, frame="cube", motor_limits=limits, source=source)
