"""Where a camera is: the pose of its optical frame in the cube frame.

The optical frame follows OpenCV and RealSense: x right, y down, z forward (the viewing
direction). ``CameraPose.look_at`` builds it from a position, a target and the image's up.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraPose"]


@dataclass(frozen=True)
class CameraPose:
    """Pose of a camera's optical frame in the cube frame.

    Attributes:
        rotation: Cube-from-camera rotation, columns = camera x (right), y (down), z (forward)
            in the cube frame, shape (3, 3).
        position: Optical centre [m], cube frame, shape (3,).
    """

    rotation: np.ndarray
    position: np.ndarray

    def __post_init__(self) -> None:
        r = np.array(self.rotation, dtype=float)
        p = np.array(self.position, dtype=float)
        if (
            r.shape != (3, 3)
            or not np.allclose(r.T @ r, np.eye(3), atol=1e-9)
            or np.linalg.det(r) < 0
        ):
            raise ValueError(
                f"CameraPose.rotation must be a proper rotation matrix, got {r.tolist()}"
            )
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"CameraPose.position must be 3 finite numbers [m], got {p.tolist()}")
        r.setflags(write=False)
        p.setflags(write=False)
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "position", p)

    @classmethod
    def look_at(
        cls,
        position: Iterable[float],
        target: Iterable[float],
        up: Iterable[float] = (0.0, 0.0, 1.0),
    ) -> CameraPose:
        """The pose of a camera at ``position`` [m] looking at ``target`` [m], image top towards ``up``."""
        p, t, u = (np.asarray(list(v), dtype=float) for v in (position, target, up))
        z = t - p
        if not np.linalg.norm(z) > 0:
            raise ValueError(f"camera position and look_at target coincide at {p.tolist()}")
        z /= np.linalg.norm(z)
        x = np.cross(z, u)
        if not np.linalg.norm(x) > 1e-9:
            raise ValueError(
                f"camera 'up' {u.tolist()} is parallel to the viewing direction {z.tolist()}"
            )
        x /= np.linalg.norm(x)
        return cls(rotation=np.stack([x, np.cross(z, x), z], axis=1), position=p)

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """Cube-frame points [m] in the camera frame, shape (..., 3)."""
        return (np.asarray(points, dtype=float) - self.position) @ self.rotation

    def matrix(self) -> np.ndarray:
        """Homogeneous cube-from-camera transform, shape (4, 4)."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.position
        return m
