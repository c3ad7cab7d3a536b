"""The robot's backbone from its point cloud: segment, fuse the cameras, fit a curve, resample.

1. **Segment.** In each frame a pixel belongs to the robot when its colour has the robot's
   chromaticity (r, g, b)/(r + g + b) (shading changes brightness, not chromaticity) and its
   deprojected point lies inside the cube volume, at least ``wall_margin_m`` from every wall,
   floor and ceiling, which removes the static background (walls and reference markers).
2. **Offset to the axis.** A surface normal n (facing the camera) comes from central
   differences of the organised point cloud; for a tube of radius r the axis point is p − r·n.
3. **Fuse.** Axis points from every frame and camera are pooled in the cube frame.
4. **Fit.** A polynomial curve c(t) = b + Σ_k a_k t^k through the clamped base b is fitted by
   least squares, alternating with re-projecting every point onto the curve (a principal-curve
   iteration, Hastie & Stuetzle, JASA 84, 1989), rejecting points beyond 3 robust sigmas.
5. **Resample.** K stations at equal arc length from the base to the end of the data.

The base position, the robot's radius and its colour are facts of the rig's build, read from
the recording's parameters like the markers' printed size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.cameras.camera import Intrinsics
from pipeline.config.keys import default
from pipeline.errors import ConfigError
from pipeline.extract.body import Body
from pipeline.extract.registration import CameraRegistration

__all__ = ["CenterlineConfig", "axis_points", "fit_centerline", "Centerline"]

_MAD_TO_SIGMA = 1.4826
_MAX_POINTS = 3000


@dataclass(frozen=True)
class CenterlineConfig:
    """Centerline extraction settings.

    Attributes:
        stations: Number K of stations resampled along the backbone.
        wall_margin_m: Points closer than this to a wall are background [m].
        chroma_tolerance: Largest chromaticity distance from the robot's colour.
        min_brightness: Darker pixels (sum of RGB) are ignored (shadows, black marker cells).
        degree: Degree of the polynomial curve.
        stride: Every ``stride``-th pixel in each direction is used.
        iterations: Principal-curve iterations.
    """

    stations: int = default("extract.centerline", "stations")
    wall_margin_m: float = default("extract.centerline", "wall_margin_m")
    chroma_tolerance: float = default("extract.centerline", "chroma_tolerance")
    min_brightness: float = default("extract.centerline", "min_brightness")
    degree: int = default("extract.centerline", "degree")
    stride: int = default("extract.centerline", "stride")
    iterations: int = default("extract.centerline", "iterations")

    def __post_init__(self) -> None:
        if self.stations < 2 or not 1 <= self.degree <= 8 or self.stride < 1 or self.iterations < 1:
            raise ConfigError(
                "extract.centerline: need stations >= 2, 1 <= degree <= 8, stride >= 1, iterations >= 1"
            )
        if not (self.wall_margin_m >= 0 and self.chroma_tolerance > 0):
            raise ConfigError(
                "extract.centerline: wall_margin_m >= 0 and chroma_tolerance > 0 are required"
            )


@dataclass(frozen=True)
class Centerline:
    """Stations along a fitted backbone.

    Attributes:
        positions: Station positions [m], cube frame, shape (K, 3), base first.
        counts: Axis points (after thinning to at most 3000) supporting each station, shape (K,).
        spread: RMS distance of those points from the curve [m], shape (K,).
        length: Arc length of the fitted curve [m].
    """

    positions: np.ndarray
    counts: np.ndarray
    spread: np.ndarray
    length: float


def axis_points(
    color: np.ndarray,
    depth_m: np.ndarray,
    lens: Intrinsics,
    reg: CameraRegistration,
    body: Body,
    config: CenterlineConfig,
) -> np.ndarray:
    """Backbone candidates from one RGB-D frame, cube frame [m], shape (n, 3)."""
    s = config.stride
    h, w = depth_m.shape
    vv, uu = np.mgrid[s : h - s : s, s : w - s : s]
    rgb = color[vv, uu].astype(np.float32)  # (h', w', 3)
    total = rgb.sum(axis=2)
    ref = np.asarray(body.color, dtype=np.float32)
    chroma = rgb / np.maximum(total[..., None], 1.0)
    near = np.linalg.norm(chroma - ref / ref.sum(), axis=2) < config.chroma_tolerance
    z = depth_m[vv, uu]
    zl, zr, zu, zd = (
        depth_m[vv, uu - s],
        depth_m[vv, uu + s],
        depth_m[vv - s, uu],
        depth_m[vv + s, uu],
    )
    ok = (
        near & (total > config.min_brightness) & (z > 0) & (zl > 0) & (zr > 0) & (zu > 0) & (zd > 0)
    )
    if not ok.any():
        return np.zeros((0, 3))
    u, v = uu[ok].astype(float), vv[ok].astype(float)

    def points(du: float, dv: float, zz: np.ndarray) -> np.ndarray:
        r = lens.pixel_rays(np.stack([u + du, v + dv], axis=1))
        return np.column_stack([r * zz[:, None], zz])

    p = points(0, 0, z[ok])
    tx = points(s, 0, zr[ok]) - points(-s, 0, zl[ok])
    ty = points(0, s, zd[ok]) - points(0, -s, zu[ok])
    n = np.cross(tx, ty)
    norm = np.linalg.norm(n, axis=1)
    good = norm > 0
    n = n[good] / norm[good, None]
    p = p[good]
    n[np.sum(n * p, axis=1) > 0] *= -1  # face the camera
    axis = reg.to_cube(p - body.radius * n)
    surf = reg.to_cube(p)
    lo = np.asarray(body.cube_lower) + config.wall_margin_m
    hi = np.asarray(body.cube_upper) - config.wall_margin_m
    inside = np.all((surf > lo) & (surf < hi), axis=1)
    return axis[inside]


def _design(t: np.ndarray, degree: int) -> np.ndarray:
    return np.stack(
        [t**k for k in range(1, degree + 1)], axis=1
    )  # (n, d), no constant: c(0) = base


def fit_centerline(points: np.ndarray, body: Body, config: CenterlineConfig) -> Centerline | None:
    """Fit the backbone to pooled axis points [m], shape (n, 3); None with too few points."""
    base = np.asarray(body.base, dtype=float)
    k = config.stations
    if len(points) < 4 * config.degree:
        return None
    if len(points) > _MAX_POINTS:  # deterministic thinning bounds the (n, 400) distance table
        points = points[:: -(-len(points) // _MAX_POINTS)]
    d = points - base
    _, _, vt = np.linalg.svd(d - d.mean(axis=0), full_matrices=False)
    axis = vt[0] if vt[0] @ d.mean(axis=0) > 0 else -vt[0]
    t = np.clip(d @ axis, 0, None)
    keep = np.ones(len(points), dtype=bool)
    coef = np.zeros((config.degree, 3))
    for _ in range(config.iterations):
        a = _design(t[keep], config.degree)
        coef, *_ = np.linalg.lstsq(a, d[keep], rcond=None)  # (deg, 3)
        t_max = float(np.percentile(t[keep], 99.5)) * 1.05
        grid = np.linspace(0.0, t_max, 400)
        curve = _design(grid, config.degree) @ coef  # (400, 3)
        dist2 = ((d[:, None, :] - curve[None, :, :]) ** 2).sum(axis=2)
        j = np.argmin(dist2, axis=1)
        t = grid[j]
        resid = np.sqrt(dist2[np.arange(len(d)), j])
        scale = _MAD_TO_SIGMA * float(np.median(resid)) + 1e-5
        keep = resid <= 3.0 * scale
        if keep.sum() < 4 * config.degree:
            return None
    t_end = float(np.percentile(t[keep], 99.5))  # a stray far point must not stretch the curve
    grid = np.linspace(0.0, t_end, 1000)
    curve = base + _design(grid, config.degree) @ coef
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    targets = np.linspace(0.0, arc[-1], k)
    stations = np.stack([np.interp(targets, arc, curve[:, c]) for c in range(3)], axis=1)
    # support: points whose curve parameter falls nearest each station
    t_st = np.interp(targets, arc, grid)
    nearest = np.argmin(np.abs(t[keep][:, None] - t_st[None, :]), axis=1)
    counts = np.bincount(nearest, minlength=k).astype(np.int64)
    r = resid[keep]
    spread = np.array(
        [np.sqrt(np.mean(r[nearest == i] ** 2)) if counts[i] else np.nan for i in range(k)]
    )
    return Centerline(stations, counts, spread, float(arc[-1]))
