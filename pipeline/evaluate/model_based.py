"""Model-based IK: the digital twin's answer, solved on the nominal simulator.

A lab without a learning cube would control its finger from a model of the design: the
simulator of the *nominal* spec (no ``[rig.instance]`` perturbation, and home taken as the
tendons' taut points). :class:`DigitalTwin` is that controller. Its search knows only the
nominal model:

1. a coarse grid of ``grid`` levels per motor over the motor box, solved once on the nominal
   simulator, gives the ``starts`` commands whose nominal shapes are nearest to the goal;
2. from each, the oracle's search (:func:`pipeline.evaluate.oracle.solve_oracle`: Gauss–Newton
   with Broyden updates, then a ±1-step polish) runs on the *nominal* simulator; the command
   with the lowest nominal objective is kept.

It never sees the bundle's answer, the recorded data or the real instance; the closed loop
then applies its command to the real (perturbed) robot, so its error there is the reality gap
of a digital twin. On the nominal robot itself it is as good as the oracle.

A robot homed from its images (:mod:`pipeline.record.homing`) counts steps from where the
image first changed, a few steps from the stress-free taut point (the hanging finger's weight
stretches it). The twin predicts that from its own model (:func:`twin_home`): the same search,
with the image change read from the nominal marker centres projected through the cameras as
designed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pipeline.errors import NonConvergenceError
from pipeline.evaluate.oracle import OracleResult, solve_oracle
from pipeline.evaluate.targets import shape_vector
from pipeline.rig.finger import VirtualFinger

__all__ = ["DigitalTwin", "nominal_twin", "twin_home"]


def nominal_twin(finger: VirtualFinger) -> VirtualFinger:
    """The nominal design of ``finger`` (its ground truth's ``nominal`` spec), same solver settings."""
    return VirtualFinger(finger.ground_truth.nominal, finger.solver)


def twin_home(nominal: VirtualFinger, cameras: Sequence[Any], cfg: Any) -> np.ndarray:
    """Where image-based homing would put each motor's 0 on the nominal robot [steps], shape (P,).

    :func:`pipeline.record.homing.find_taut`'s search on the nominal simulator: the motors not
    being homed are held ``home_step`` below their taut points (slack, as at power-on), and
    the image has changed when a marker centre's projection moved more than
    ``home_threshold_px`` in some camera.

    Args:
        nominal: The nominal simulator (homed at its taut points).
        cameras: Objects with ``project_truth(points (N, 3)) -> pixels (N, 2)`` (the virtual
            cameras, posed as designed).
        cfg: The ``[record]`` config (a :class:`pipeline.record.config.RecordConfig`).
    """
    from pipeline.record.homing import find_taut

    ids = [int(i) for i in nominal.spec.markers.ids]
    p = nominal.motors.count
    rest = np.full(p, -cfg.home_step, dtype=np.int64)
    lo = np.array(nominal.motors.min_steps)
    rest = np.maximum(rest, lo)

    def pixels(alpha: np.ndarray) -> list[np.ndarray]:
        state = nominal.solve(alpha)
        points = np.stack([state.marker(i).center for i in ids])  # (M, 3)
        return [np.asarray(cam.project_truth(points)) for cam in cameras]

    ref = pixels(rest)
    found = rest.copy()
    for i in range(p):

        def changed(position: int, i: int = i) -> bool:
            alpha = rest.copy()
            alpha[i] = position
            now = pixels(alpha)
            shift = max(
                float(np.linalg.norm(a - b, axis=1).max()) for a, b in zip(now, ref, strict=True)
            )
            return shift > cfg.home_threshold_px

        found[i] = find_taut(changed, int(rest[i]), int(nominal.motors.max_steps[i]), cfg, i)
    return found


class DigitalTwin:
    """IK on the nominal simulator, multi-started from a coarse grid of it.

    Args:
        nominal: The nominal simulator.
        marker_ids: Marker ids of the goals' shape vectors, in order.
        box: Motor range to search [steps], (lower (P,), upper (P,)), clipped to the motor limits.
        grid: Levels per motor of the start grid (>= 2).
        starts: Nearest grid points the search starts from (>= 1).
        step: Finite-difference step of the search [steps].
        iterations: Gauss–Newton iterations per start.
        polish: Rounds of the ±1-step neighbour search per start.
    """

    def __init__(
        self,
        nominal: VirtualFinger,
        marker_ids: Sequence[int],
        box: tuple[np.ndarray, np.ndarray],
        *,
        grid: int = 9,
        starts: int = 2,
        step: int = 8,
        iterations: int = 6,
        polish: int = 20,
    ) -> None:
        self.finger, self.ids = nominal, [int(i) for i in marker_ids]
        lo = np.maximum(np.array(nominal.motors.min_steps, float), np.ceil(box[0]))
        hi = np.minimum(np.array(nominal.motors.max_steps, float), np.floor(box[1]))
        self.box = (lo, hi)
        self.starts, self.step, self.iterations, self.polish = starts, step, iterations, polish
        axes = [np.unique(np.rint(np.linspace(a, b, grid))) for a, b in zip(lo, hi, strict=True)]
        mesh = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=1)
        alpha, shapes = [], []
        for a in mesh:
            try:
                shapes.append(shape_vector(nominal.solve(a), self.ids))
            except NonConvergenceError:
                continue
            alpha.append(a)
        self.grid_alpha = np.array(alpha)  # (G, P) [steps]
        self.grid_shapes = np.array(shapes)  # (G, 3M) [m]
        self.simulations = len(alpha)

    def solve(self, goal: np.ndarray) -> OracleResult:
        """The nominal model's whole-step command for ``goal`` [m], shape (3M,)."""
        d = np.sum((self.grid_shapes - np.asarray(goal, float)) ** 2, axis=1)  # (G,)
        runs = [
            solve_oracle(
                self.finger,
                self.ids,
                goal,
                self.grid_alpha[k],
                step=self.step,
                iterations=self.iterations,
                polish=self.polish,
                box=self.box,
            )
            for k in np.argsort(d, kind="stable")[: self.starts]
        ]
        best = min(runs, key=lambda r: r.objective)
        sims = sum(r.simulations for r in runs)
        self.simulations += sims
        return OracleResult(best.alpha, best.objective, sims)
