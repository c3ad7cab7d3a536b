"""What the virtual cameras see: the cube's walls, its reference markers, the finger and a ball.

The cube is an axis-aligned box in the cube frame (metres, origin at the centre of the floor,
+z up): x in [-X/2, X/2], y in [-Y/2, Y/2], z in [0, Z]. The cameras sit inside it. Its walls,
floor and ceiling are matte (Lambertian) surfaces of uniform albedo; the reference markers are
flat ArUco squares printed on them, at cube-frame poses listed in ``params.toml`` so that
``extract`` can register the cameras from the images alone.

The finger is the canal surface of its backbone: rings of radius ``FingerState.radius`` in the
(d1, d2) plane of the material frame at every station, joined into triangles, closed at both
ends. Its markers are flat squares at their :class:`~pipeline.cameras.marker.MarkerPose`, drawn
with their real bitmaps (``cv2.aruco.generateImageMarker``) and a white border one cell wide.
An optional :class:`Ball` (the ball-striking demo's target) is a matte sphere of one colour,
triangulated finely enough that its silhouette and depth stay within 0.1 mm of the sphere.
Lighting is one directional light plus ambient light.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from pipeline.cameras.aruco import aruco_dictionary
from pipeline.cameras.marker import MarkerPose
from pipeline.config.keys import default
from pipeline.rig.state import FingerState

__all__ = [
    "CubeGeometry",
    "Appearance",
    "TubeMesh",
    "Ball",
    "Scene",
    "marker_texture",
    "marker_mipmaps",
    "aruco_detector",
    "border_ratio",
    "tube_mesh",
    "sphere_mesh",
]

_RING = 20  # vertices per ring of the finger's tube surface
_MAX_RINGS = 61  # stations beyond this are subsampled for rendering
CELL_PX = 16  # texture pixels per ArUco cell
DEFAULT_DICTIONARY = default("rig.markers", "dictionary")


def aruco_detector(dictionary: str = DEFAULT_DICTIONARY) -> cv2.aruco.ArucoDetector:
    """An ArUco detector with sub-pixel corner refinement sized to the marker cells.

    These settings put the corners of the virtual markers (including 8 mm markers with a
    one-cell border on the finger) within 0.35 px of the truth in noise-free frames; the
    default 5 px window reaches past a narrow white border and biases the corners by ~1 px.
    """
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 3
    params.relativeCornerRefinmentWinSize = 0.6
    return cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), params)


@lru_cache(maxsize=256)
def marker_texture(dictionary: str, marker_id: int) -> np.ndarray:
    """The marker's bitmap with a white border one cell wide, float32 in [0, 1].

    Returns:
        Texture, shape (T, T) with T = (bits + 4) * CELL_PX; row 0 is the bitmap's top.
    """
    d = aruco_dictionary(dictionary)
    if not 0 <= marker_id < d.bytesList.shape[0]:
        raise ValueError(
            f"marker id {marker_id} is not in {dictionary} (ids 0..{d.bytesList.shape[0] - 1})"
        )
    cells = d.markerSize + 2
    img = cv2.aruco.generateImageMarker(d, marker_id, cells * CELL_PX, borderBits=1)
    tex = np.pad(img, CELL_PX, constant_values=255).astype(np.float32) / 255.0
    tex.setflags(write=False)
    return tex


@lru_cache(maxsize=256)
def marker_mipmaps(dictionary: str, marker_id: int) -> tuple[np.ndarray, ...]:
    """Area-filtered levels of :func:`marker_texture`, premultiplied (value, alpha), padded.

    Returns:
        Levels finest first, each half the size of the previous one down to one texel per
        cell, float32, shapes (T_l + 2, T_l + 2, 2): one transparent texel around each.
    """
    tex = marker_texture(dictionary, marker_id)
    levels, size = [], tex.shape[0]
    while size >= tex.shape[0] // CELL_PX:
        level = (
            cv2.resize(tex, (size, size), interpolation=cv2.INTER_AREA)
            if size != tex.shape[0]
            else tex
        )
        two = np.stack([level, np.ones_like(level)], axis=-1)
        padded = np.pad(two, ((1, 1), (1, 1), (0, 0)))
        padded.setflags(write=False)
        levels.append(padded)
        size //= 2
    return tuple(levels)


def border_ratio(dictionary: str) -> float:
    """Side of the white square over the side of the black square (e.g. 8/6 for 4x4 markers)."""
    cells = aruco_dictionary(dictionary).markerSize + 2
    return (cells + 2) / cells


@dataclass(frozen=True)
class CubeGeometry:
    """The inside of the learning cube.

    Attributes:
        size: Inner extent (X, Y, Z) [m]; floor at z = 0, centred on x = y = 0.
    """

    size: tuple[float, float, float] = (0.30, 0.30, 0.30)

    def __post_init__(self) -> None:
        size = tuple(float(v) for v in self.size)
        if len(size) != 3 or not all(v > 0 for v in size):
            raise ValueError(f"cube size must be three positive lengths [m], got {self.size}")
        object.__setattr__(self, "size", size)

    @property
    def lower(self) -> np.ndarray:
        """Lower corner (x, y, z) [m], shape (3,)."""
        return np.array([-self.size[0] / 2, -self.size[1] / 2, 0.0])

    @property
    def upper(self) -> np.ndarray:
        """Upper corner (x, y, z) [m], shape (3,)."""
        return np.array([self.size[0] / 2, self.size[1] / 2, self.size[2]])

    def contains(self, point: np.ndarray, margin: float = 0.0) -> bool:
        """True when ``point`` [m] lies inside the cube, at least ``margin`` [m] from every wall."""
        p = np.asarray(point, dtype=float)
        return bool(np.all(p > self.lower + margin) and np.all(p < self.upper - margin))


@dataclass(frozen=True)
class Appearance:
    """Colours (linear RGB in [0, 255]) and lighting of the scene.

    Attributes:
        finger: Albedo of the silicone finger.
        walls: Albedo of the faces in the order -x, +x, -y, +y, floor, ceiling.
        light: Direction towards the light (cube frame), shape (3,); normalised on construction.
        ambient: Fraction of light that reaches every surface regardless of orientation.
    """

    finger: tuple[float, float, float] = default("cameras.scene", "finger_color")
    walls: tuple[tuple[float, float, float], ...] = (
        (196.0, 204.0, 212.0),
        (196.0, 204.0, 212.0),
        (210.0, 210.0, 205.0),
        (222.0, 222.0, 216.0),
        (150.0, 156.0, 160.0),
        (232.0, 232.0, 232.0),
    )
    light: tuple[float, float, float] = default("cameras.scene", "light")
    ambient: float = default("cameras.scene", "ambient")

    def __post_init__(self) -> None:
        if len(self.walls) != 6:
            raise ValueError(
                f"Appearance.walls needs 6 colours (-x, +x, -y, +y, floor, ceiling), got {len(self.walls)}"
            )
        light = np.asarray(self.light, dtype=float)
        if light.shape != (3,) or not np.linalg.norm(light) > 0:
            raise ValueError(f"Appearance.light must be a non-zero 3-vector, got {self.light}")
        object.__setattr__(self, "light", tuple(light / np.linalg.norm(light)))
        if not 0.0 <= self.ambient <= 1.0:
            raise ValueError(f"Appearance.ambient must lie in [0, 1], got {self.ambient}")

    def shade(self, normals: np.ndarray) -> np.ndarray:
        """Lambertian brightness in [ambient, 1] for unit normals (cube frame), shape (..., 3) -> (...)."""
        lit = np.clip(normals @ np.asarray(self.light), 0.0, 1.0)
        return self.ambient + (1.0 - self.ambient) * lit


@dataclass(frozen=True)
class TubeMesh:
    """The finger's surface as triangles, in the cube frame.

    Attributes:
        vertices: Vertex positions [m], shape (V, 3).
        normals: Unit outward vertex normals, shape (V, 3).
        triangles: Vertex indices, shape (T, 3).
    """

    vertices: np.ndarray
    normals: np.ndarray
    triangles: np.ndarray


def tube_mesh(state: FingerState, ring: int = _RING) -> TubeMesh:
    """Triangulate the finger's tube surface from its backbone and material frames."""
    k = state.s.shape[0]
    rows = np.unique(np.linspace(0, k - 1, min(k, _MAX_RINGS)).round().astype(int))
    pos, rot, rad = state.positions[rows], state.rotations[rows], state.radius[rows]
    theta = 2.0 * np.pi * np.arange(ring) / ring
    # outward directions cos(t) d1 + sin(t) d2 per station
    dirs = (
        np.cos(theta)[None, :, None] * rot[:, None, :, 0]
        + np.sin(theta)[None, :, None] * rot[:, None, :, 1]
    )  # (K, R, 3)
    verts = pos[:, None, :] + rad[:, None, None] * dirs
    n_st = rows.shape[0]
    idx = np.arange(n_st * ring).reshape(n_st, ring)
    a, b = idx[:-1], idx[1:]
    a1, b1 = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
    side = np.concatenate(
        [np.stack([a, b, b1], -1).reshape(-1, 3), np.stack([a, b1, a1], -1).reshape(-1, 3)]
    )
    # end caps: a centre vertex each and copies of the rim vertices, all with the tangent as normal
    base_c, tip_c = n_st * ring, n_st * ring + 1
    vertices = np.concatenate([verts.reshape(-1, 3), pos[[0, -1]]])
    normals = np.concatenate([dirs.reshape(-1, 3), [-rot[0][:, 2], rot[-1][:, 2]]])
    off = vertices.shape[0]
    vertices = np.concatenate([vertices, vertices[idx[0]], vertices[idx[-1]]])
    normals = np.concatenate(
        [normals, np.repeat([-rot[0][:, 2]], ring, 0), np.repeat([rot[-1][:, 2]], ring, 0)]
    )
    j = np.arange(ring)
    cap_base = np.stack([np.full(ring, base_c), off + j, off + (j + 1) % ring], -1)
    cap_tip = np.stack([np.full(ring, tip_c), off + ring + j, off + ring + (j + 1) % ring], -1)
    triangles = np.concatenate([side, cap_base, cap_tip]).astype(np.int64)
    return TubeMesh(vertices=vertices, normals=normals, triangles=triangles)


@dataclass(frozen=True, eq=False)
class Ball:
    """A matte coloured ball in the cube.

    Attributes:
        center: Centre [m], cube frame, shape (3,).
        radius: Radius [m].
        color: Linear RGB albedo in [0, 255].
    """

    center: np.ndarray
    radius: float
    color: tuple[float, float, float] = (40.0, 190.0, 70.0)

    def __post_init__(self) -> None:
        c = np.array(self.center, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"Ball.center must be 3 finite numbers [m], got {self.center!r}")
        c.setflags(write=False)
        object.__setattr__(self, "center", c)
        if not self.radius > 0:
            raise ValueError(f"Ball.radius must be positive [m], got {self.radius}")
        color = tuple(float(v) for v in self.color)
        if len(color) != 3 or not all(0.0 <= v <= 255.0 for v in color):
            raise ValueError(f"Ball.color must be 3 values in [0, 255], got {self.color}")
        object.__setattr__(self, "color", color)


def sphere_mesh(ball: Ball, rings: int = 32, segments: int = 64) -> TubeMesh:
    """Triangulate a ball: ``rings`` latitude bands of ``segments`` quads, poles closed by fans.

    The chord sag r (1 - cos(pi / segments)) is below 0.13 % of the radius at the defaults.
    """
    theta = np.pi * np.arange(1, rings) / rings  # latitudes, poles excluded
    phi = 2.0 * np.pi * np.arange(segments) / segments
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    dirs = np.stack([st * np.cos(phi), st * np.sin(phi), ct * np.ones_like(phi)], -1)
    dirs = np.concatenate([dirs.reshape(-1, 3), [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])  # (V, 3)
    idx = np.arange((rings - 1) * segments).reshape(rings - 1, segments)
    a, b = idx[:-1], idx[1:]
    a1, b1 = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
    north, south = dirs.shape[0] - 2, dirs.shape[0] - 1
    j = np.arange(segments)
    tris = np.concatenate(
        [
            np.stack([a, b, b1], -1).reshape(-1, 3),
            np.stack([a, b1, a1], -1).reshape(-1, 3),
            np.stack([np.full(segments, north), idx[0, j], idx[0, (j + 1) % segments]], -1),
            np.stack([np.full(segments, south), idx[-1, (j + 1) % segments], idx[-1, j]], -1),
        ]
    ).astype(np.int64)
    return TubeMesh(vertices=ball.center + ball.radius * dirs, normals=dirs, triangles=tris)


@dataclass
class Scene:
    """The cube, its reference markers and the finger's current state, shared by the cameras.

    The recorder calls :meth:`set_finger_state` after each move; every virtual camera that
    shares this scene then renders the new shape. :meth:`set_ball` places a ball (or removes it).

    Attributes:
        cube: The cube's inside.
        reference_markers: Markers printed on the walls and floor (cube-frame poses).
        dictionary: ArUco dictionary of every marker in the scene.
        appearance: Colours and lighting.
    """

    cube: CubeGeometry = field(default_factory=CubeGeometry)
    reference_markers: tuple[MarkerPose, ...] = ()
    dictionary: str = DEFAULT_DICTIONARY
    appearance: Appearance = field(default_factory=Appearance)
    _state: FingerState | None = field(default=None, init=False, repr=False)
    _mesh: TubeMesh | None = field(default=None, init=False, repr=False)
    _ball: Ball | None = field(default=None, init=False, repr=False)
    _ball_mesh: TubeMesh | None = field(default=None, init=False, repr=False)
    _version: int = field(default=0, init=False, repr=False)

    def __post_init__(self) -> None:
        aruco_dictionary(self.dictionary)
        ids = [m.id for m in self.reference_markers]
        if len(ids) != len(set(ids)):
            raise ValueError(f"reference marker ids must be distinct, got {ids}")

    def set_finger_state(self, state: FingerState | None) -> None:
        """Show the finger in ``state`` from now on (``None`` removes it)."""
        if state is not None:
            clash = {m.id for m in state.markers} & {m.id for m in self.reference_markers}
            if clash:
                raise ValueError(
                    f"finger marker ids {sorted(clash)} are also reference marker ids; make them distinct"
                )
        self._state = state
        self._mesh = tube_mesh(state) if state is not None else None
        self._version += 1

    @property
    def finger_state(self) -> FingerState | None:
        """The finger state being shown, if any."""
        return self._state

    @property
    def finger_mesh(self) -> TubeMesh | None:
        """The finger's triangulated surface, if a state is shown."""
        return self._mesh

    def set_ball(self, ball: Ball | None) -> None:
        """Show ``ball`` from now on (``None`` removes it)."""
        self._ball = ball
        self._ball_mesh = sphere_mesh(ball) if ball is not None else None
        self._version += 1

    @property
    def ball(self) -> Ball | None:
        """The ball being shown, if any."""
        return self._ball

    @property
    def ball_mesh(self) -> TubeMesh | None:
        """The ball's triangulated surface, if one is shown."""
        return self._ball_mesh

    @property
    def version(self) -> int:
        """Incremented on every :meth:`set_finger_state` and :meth:`set_ball` (cameras cache against it)."""
        return self._version
