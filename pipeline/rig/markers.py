"""The ArUco markers on the finger: where they sit, and their poses for a solved shape.

Each marker is printed flat on a small rigid tab glued to the finger's +d2 face at arc length
``station``: its centre sits ``radius + standoff`` from the centreline along d2, its printed
face looks along +d2 and the bitmap's +x runs along d1. With the default mount (d1 = +x,
d2 = −y, d3 = −z) the markers face −y and read upright to a camera on the −y side, and they keep
facing −y while the finger bends in the x–z plane. A tab is rigid, so a marker moves with the
material frame R(station); its ids are stable identities.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.cameras.marker import MarkerPose
from pipeline.errors import ConfigError

__all__ = ["MarkerLayout", "marker_poses"]


@dataclass(frozen=True)
class MarkerLayout:
    """Markers on the finger.

    Attributes:
        dictionary: OpenCV ArUco dictionary name, e.g. ``"DICT_4X4_50"``.
        ids: ArUco id of each marker, distinct, shape (M,).
        stations: Arc length of each marker's centre [m], shape (M,).
        size: Side of the black square [m].
        standoff: Height of the tab above the finger's surface [m].
    """

    dictionary: str
    ids: tuple[int, ...]
    stations: tuple[float, ...]
    size: float
    standoff: float

    def __post_init__(self) -> None:
        ids, stations = tuple(int(i) for i in self.ids), tuple(float(s) for s in self.stations)
        if len(ids) != len(stations) or len(set(ids)) != len(ids) or any(i < 0 for i in ids):
            raise ConfigError(
                f"[rig.markers] ids must be distinct non-negative integers, one per station; got ids {list(ids)} "
                f"for {len(stations)} stations"
            )
        if not (self.size > 0 and self.standoff >= 0):
            raise ConfigError(
                f"[rig.markers] size must be > 0 and standoff >= 0 [m]; got {self.size}, {self.standoff}"
            )
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "stations", stations)


def marker_poses(
    layout: MarkerLayout, s: np.ndarray, positions: np.ndarray, rotations: np.ndarray, radius: float
) -> tuple[MarkerPose, ...]:
    """Poses of the markers for a solved shape, sorted by id.

    Args:
        layout: The markers.
        s: Arc lengths of the solved nodes [m], shape (K,); every station is one of them.
        positions: Centreline at the nodes [m], shape (K, 3).
        rotations: Material frames at the nodes, shape (K, 3, 3).
        radius: Radius of the finger's surface [m].
    """
    out = []
    for marker_id, station in sorted(zip(layout.ids, layout.stations, strict=True)):
        k = int(np.argmin(np.abs(s - station)))
        if abs(s[k] - station) > 1e-9:
            raise ValueError(f"marker station {station} m is not a node of the solution")
        d1, d2 = rotations[k][:, 0], rotations[k][:, 1]
        centre = positions[k] + (radius + layout.standoff) * d2
        out.append(MarkerPose(id=marker_id, center=centre, normal=d2, x_axis=d1, size=layout.size))
    return tuple(out)
