"""The state of the robot at rest under given motor positions: what the simulator returns.

Positions are in the cube frame and markers are :class:`~pipeline.cameras.marker.MarkerPose`
(both defined in :mod:`pipeline.cameras.marker`). **Material frame:** at arc length s the rod's
rotation R(s) has columns (d1, d2, d3); d3 is the tangent, from base to tip. Marker and tendon
offsets are given in (d1, d2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.cameras.marker import MarkerPose

__all__ = ["FingerState"]


@dataclass(frozen=True)
class FingerState:
    """The static equilibrium of the finger for one motor command.

    Attributes:
        alpha: Motor positions [steps], shape (P,).
        s: Arc-length stations along the undeformed rod [m], shape (K,), s[0] = 0 at the base.
        positions: Backbone positions at the stations [m], cube frame, shape (K, 3).
        rotations: Material frames at the stations, shape (K, 3, 3), columns (d1, d2, d3).
        radius: Outer radius of the finger body at the stations [m], shape (K,).
        markers: The robot's markers, sorted by id.
        tensions: Tendon tensions [N], shape (P,); 0 for a slack tendon.
        residual: Norm of the boundary-condition residual at the solution (dimensionless).
        iterations: Nonlinear iterations the solver used.
    """

    alpha: np.ndarray
    s: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    radius: np.ndarray
    markers: tuple[MarkerPose, ...]
    tensions: np.ndarray
    residual: float
    iterations: int

    def __post_init__(self) -> None:
        for name in ("alpha", "s", "positions", "rotations", "radius", "tensions"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        k = self.s.shape[0]
        if (
            self.positions.shape != (k, 3)
            or self.rotations.shape != (k, 3, 3)
            or self.radius.shape != (k,)
        ):
            raise ValueError(
                f"FingerState arrays disagree: s {self.s.shape}, positions {self.positions.shape}, "
                f"rotations {self.rotations.shape}, radius {self.radius.shape}; expected (K,), (K,3), (K,3,3), (K,)"
            )
        ids = [m.id for m in self.markers]
        if ids != sorted(set(ids)):
            raise ValueError(f"FingerState.markers must be sorted by unique id, got {ids}")

    @property
    def tip_position(self) -> np.ndarray:
        """Backbone position at the tip [m], shape (3,)."""
        return self.positions[-1]

    @property
    def tip_rotation(self) -> np.ndarray:
        """Material frame at the tip, shape (3, 3)."""
        return self.rotations[-1]

    def marker(self, marker_id: int) -> MarkerPose:
        """The marker with ArUco id ``marker_id``."""
        for m in self.markers:
            if m.id == marker_id:
                return m
        raise KeyError(f"no marker with id {marker_id}; ids are {[m.id for m in self.markers]}")

    def marker_centers(self) -> np.ndarray:
        """Marker centres in id order [m], shape (M, 3)."""
        return np.stack([m.center for m in self.markers]) if self.markers else np.zeros((0, 3))
