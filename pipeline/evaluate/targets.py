"""Held-out closed-loop targets, and the true shape of the simulated robot as a model sees it.

A target is a motor command drawn uniformly in whole steps within the motor limits and pushed
through the *perturbed* simulator (the robot ``record`` drives), so every target is reachable
by construction. Its shape vector is what the model would call the robot's shape: the true
centres of the model's markers, in the model's order, in the cube frame (which is the frame
``extract`` registers the cameras into on the virtual rig). Ground truth is read here on
purpose: this is evaluation, never fitting.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.errors import BundleError, NonConvergenceError
from pipeline.rig.finger import VirtualFinger
from pipeline.rig.state import FingerState

__all__ = ["Targets", "check_bundle_matches", "draw_targets", "shape_vector"]


def check_bundle_matches(
    finger: VirtualFinger, marker_ids: Sequence[int], manifest: dict[str, Any], what: str
) -> None:
    """Refuse a model that describes another robot or another frame than the virtual rig's.

    Args:
        finger: The simulated robot.
        marker_ids: The model's marker ids, in shape-vector order.
        manifest: The bundle's manifest (its provenance names the table's frame).
        what: The bundle's name for messages.

    Raises:
        BundleError: Marker ids the robot does not carry, motor count or frame mismatch.
    """
    have = [int(i) for i in finger.spec.markers.ids]
    want = [int(i) for i in marker_ids]
    missing = [i for i in want if i not in have]
    if missing:
        raise BundleError(
            f"{what}: marker ids {want} do not match the virtual robot's markers {have} (missing {missing}); "
            "export a bundle fitted on this rig's recordings"
        )
    lower = np.asarray(manifest.get("motor_limits", [[0, 0]] * finger.motors.count), dtype=float)
    if lower.shape[0] != finger.motors.count:
        raise BundleError(
            f"{what}: the bundle drives {lower.shape[0]} motors but the virtual robot has {finger.motors.count}; "
            "export a bundle fitted on this rig's recordings"
        )
    frame = (manifest.get("provenance") or {}).get("frame")
    if frame not in (None, "cube"):
        raise BundleError(
            f"{what}: its shapes are in the {frame!r} frame; closed-loop checks on the virtual rig need "
            "cube-frame shapes (extract registers the cameras into the cube frame)"
        )


def shape_vector(state: FingerState, marker_ids: Sequence[int]) -> np.ndarray:
    """True marker centres [m] in ``marker_ids`` order, shape (3M,)."""
    return np.concatenate([state.marker(int(i)).center for i in marker_ids])


@dataclass(frozen=True, eq=False)
class Targets:
    """T held-out targets.

    Attributes:
        alpha: Motor commands that produce them [steps], shape (T, P).
        shapes: True shapes [m], shape (T, 3M), in the model's marker order.
        tips: True position of the model's tip marker (its last marker) [m], shape (T, 3).
        redrawn: Commands drawn but dropped (simulator did not converge, or in the training set).
    """

    alpha: np.ndarray
    shapes: np.ndarray
    tips: np.ndarray
    redrawn: int

    def __post_init__(self) -> None:
        t = self.alpha.shape[0]
        if self.shapes.shape[0] != t or self.tips.shape != (t, 3):
            raise ValueError(
                f"targets disagree: alpha {self.alpha.shape}, shapes {self.shapes.shape}, tips {self.tips.shape}"
            )
        for name in ("alpha", "shapes", "tips"):
            getattr(self, name).setflags(write=False)

    def __len__(self) -> int:
        return int(self.alpha.shape[0])


def draw_targets(
    finger: VirtualFinger,
    marker_ids: Sequence[int],
    count: int,
    seed: int,
    box: tuple[np.ndarray, np.ndarray] | None = None,
    exclude: np.ndarray | None = None,
    advance: Callable[[], None] | None = None,
) -> Targets:
    """Draw ``count`` reachable targets (see the module docstring).

    Args:
        finger: The perturbed simulator.
        marker_ids: The model's marker ids, in shape-vector order.
        count: Number of targets T.
        seed: Seed of the draw.
        box: Lower and upper motor positions to draw within [steps], shapes (P,), (P,)
            (the model's box); default the motor limits. Always clipped to the motor limits.
        exclude: Motor commands not to use (the training samples) [steps], shape (S, P).
        advance: Called once per accepted target (a progress bar).

    Raises:
        SimulationError: The simulator failed on far more commands than it solved.
    """
    rng = np.random.default_rng(seed)
    lo, hi = np.array(finger.motors.min_steps), np.array(finger.motors.max_steps)
    if box is not None:
        lo = np.maximum(lo, np.ceil(np.asarray(box[0], dtype=float))).astype(np.int64)
        hi = np.minimum(hi, np.floor(np.asarray(box[1], dtype=float))).astype(np.int64)
    seen = {
        tuple(int(v) for v in row)
        for row in (exclude if exclude is not None else np.zeros((0, lo.size)))
    }
    alpha, shapes, tips, redrawn = [], [], [], 0
    while len(alpha) < count:
        a = rng.integers(lo, hi + 1)
        key = tuple(int(v) for v in a)
        if key in seen:
            redrawn += 1
            continue
        seen.add(key)
        try:
            state = finger.solve(a)
        except NonConvergenceError:
            redrawn += 1
            if redrawn > 10 * count:
                raise
            continue
        alpha.append(a.astype(float))
        shapes.append(shape_vector(state, marker_ids))
        tips.append(state.marker(int(marker_ids[-1])).center)
        if advance:
            advance()
    return Targets(np.array(alpha), np.array(shapes), np.array(tips), redrawn)
