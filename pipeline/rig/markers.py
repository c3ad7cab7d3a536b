"""The ArUco markers on the finger: where they sit, and their poses for a solved shape.

Each marker is printed flat on a small rigid tab glued to the finger at arc length ``station``
on the face at angle ``face`` [deg] in the (d1, d2) cross-section, measured from d1 towards d2
(the convention of ``[rig.tendons] offsets``): its printed face looks along
n = cos(face) d1 + sin(face) d2, its centre sits ``radius + standoff`` from the centreline along
n, and the bitmap's +x runs along sin(face) d1 − cos(face) d2. The default face, 90°, is +d2
with +x along d1: with the default mount (d1 = +x, d2 = −y, d3 = −z) the markers face −y and
read upright to a camera on the −y side, and they keep facing −y while the finger bends in the
x–z plane. A finger bending in 3-D carries markers on several faces (params-three.toml). A tab
is rigid, so a marker moves with the material frame R(station); its ids are stable identities.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.cameras.marker import MarkerPose
from pipeline.errors import ConfigError

__all__ = ["DEFAULT_FACE", "MarkerLayout", "marker_poses"]

DEFAULT_FACE = 90.0
"""The face markers sit on when ``[rig.markers] faces`` is empty: +d2 [deg from d1]."""


@dataclass(frozen=True)
class MarkerLayout:
    """Markers on the finger.

    Attributes:
        dictionary: OpenCV ArUco dictionary name, e.g. ``"DICT_4X4_50"``.
        ids: ArUco id of each marker, distinct, shape (M,).
        stations: Arc length of each marker's centre [m], shape (M,).
        size: Side of the black square [m].
        standoff: Height of the tab above the finger's surface [m].
        faces: Face of each marker, degrees from d1 towards d2, shape (M,); empty puts every
            marker on +d2 (90°).
    """

    dictionary: str
    ids: tuple[int, ...]
    stations: tuple[float, ...]
    size: float
    standoff: float
    faces: tuple[float, ...] = ()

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
        faces = tuple(float(f) for f in self.faces) or (DEFAULT_FACE,) * len(stations)
        if len(faces) != len(stations) or not all(np.isfinite(faces)):
            raise ConfigError(
                f"[rig.markers] faces must be one finite angle [deg] per station ({len(stations)}), "
                f"or empty for +d2; got {list(self.faces)}"
            )
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "stations", stations)
        object.__setattr__(self, "faces", faces)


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
    for marker_id, station, face in sorted(
        zip(layout.ids, layout.stations, layout.faces, strict=True)
    ):
        k = int(np.argmin(np.abs(s - station)))
        if abs(s[k] - station) > 1e-9:
            raise ValueError(f"marker station {station} m is not a node of the solution")
        d1, d2 = rotations[k][:, 0], rotations[k][:, 1]
        if face == DEFAULT_FACE:  # exactly +d2 and d1, as before faces existed
            normal, x_axis = d2, d1
        else:
            c, sn = np.cos(np.radians(face)), np.sin(np.radians(face))
            normal, x_axis = c * d1 + sn * d2, sn * d1 - c * d2
        centre = positions[k] + (radius + layout.standoff) * normal
        out.append(
            MarkerPose(id=marker_id, center=centre, normal=normal, x_axis=x_axis, size=layout.size)
        )
    return tuple(out)
