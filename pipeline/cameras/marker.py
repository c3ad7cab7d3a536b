"""A fiducial marker's pose, and the frames every stage shares.

- **Cube frame:** right-handed, metres, origin at the centre of the cube's floor, +z up.
  Gravity is -z. The finger hangs from the ceiling by default.
- **Marker frame:** a marker is a planar square of side ``size`` (the black ArUco square, the
  white border is outside it). ``normal`` points out of the printed face, ``x_axis`` is the
  bitmap's +x (left to right as the marker is read), and ``y_axis = normal × x_axis`` is the
  bitmap's up. :meth:`MarkerPose.corners` lists corners in ArUco order: top-left, top-right,
  bottom-right, bottom-left, as seen from the front.

The robot's markers (where the simulator puts them) and the cube's reference markers (where the
cube's build puts them) are both described this way; ``extract`` measures them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MarkerPose"]


@dataclass(frozen=True)
class MarkerPose:
    """The pose of one fiducial marker fixed to the robot or to the cube.

    Attributes:
        id: ArUco id (stable identity of the marker).
        center: Centre of the square [m], cube frame, shape (3,).
        normal: Unit normal out of the printed face, shape (3,).
        x_axis: Unit in-plane direction of the bitmap's +x, orthogonal to ``normal``, shape (3,).
        size: Side of the black square [m].
    """

    id: int
    center: np.ndarray
    normal: np.ndarray
    x_axis: np.ndarray
    size: float

    def __post_init__(self) -> None:
        for name in ("center", "normal", "x_axis"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"MarkerPose.{name} must be 3 finite numbers, got {arr!r}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if not self.size > 0:
            raise ValueError(f"MarkerPose.size must be positive [m], got {self.size}")

    @property
    def y_axis(self) -> np.ndarray:
        """Unit in-plane direction of the bitmap's up, shape (3,)."""
        return np.cross(self.normal, self.x_axis)

    def corners(self) -> np.ndarray:
        """Corners of the black square [m], ArUco order (TL, TR, BR, BL), shape (4, 3)."""
        h = 0.5 * self.size
        x, y = self.x_axis * h, self.y_axis * h
        return np.stack(
            [self.center - x + y, self.center + x + y, self.center + x - y, self.center - x - y]
        )
