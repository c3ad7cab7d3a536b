"""Hand-built finger states for the camera tests: a circular-arc backbone with markers.

The finger hangs from (0, 0, 0.30) m along -z and bends in the x-z plane with constant
curvature; d2 = -y, so its markers (on the d2 face) look towards the cameras on the -y side.
"""

from __future__ import annotations

import numpy as np

from pipeline.cameras.marker import MarkerPose
from pipeline.rig.state import FingerState

BASE = np.array([0.0, 0.0, 0.30])
LENGTH = 0.10
RADIUS = 0.0075
MARKER_S = (0.015, 0.031, 0.047, 0.063, 0.079, 0.093)
MARKER_SIZE = 0.008


def arc_state(
    curvature: float = 0.0, stations: int = 41, base: np.ndarray = BASE, marker_ids=range(6)
) -> FingerState:
    """A finger bent into a circular arc of ``curvature`` [1/m] (positive bends towards +x)."""
    s = np.linspace(0.0, LENGTH, stations)

    def frame(sv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        phi = curvature * sv
        if abs(curvature) < 1e-12:
            pos = base + np.outer(sv, [0.0, 0.0, -1.0])
        else:
            pos = base + np.stack(
                [(1 - np.cos(phi)) / curvature, 0 * phi, -np.sin(phi) / curvature], -1
            )
        d1 = np.stack([np.cos(phi), 0 * phi, np.sin(phi)], -1)
        d2 = np.tile([0.0, -1.0, 0.0], (sv.size, 1))
        d3 = np.stack([np.sin(phi), 0 * phi, -np.cos(phi)], -1)
        return pos, np.stack([d1, d2, d3], axis=-1)

    pos, rot = frame(s)
    mpos, mrot = frame(np.asarray(MARKER_S))
    markers = tuple(
        MarkerPose(
            id=i, center=p + RADIUS * r[:, 1], normal=r[:, 1], x_axis=r[:, 0], size=MARKER_SIZE
        )
        for i, p, r in zip(marker_ids, mpos, mrot, strict=False)
    )
    return FingerState(
        alpha=np.zeros(2),
        s=s,
        positions=pos,
        rotations=rot,
        radius=np.full(stations, RADIUS),
        markers=markers,
        tensions=np.zeros(2),
        residual=0.0,
        iterations=0,
    )
