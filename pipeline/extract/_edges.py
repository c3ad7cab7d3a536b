"""Sub-pixel marker corners from the square's four edges.

``cornerSubPix`` treats a marker corner as a saddle point; an ArUco corner is an L-shaped
black-on-white corner, and on markers a dozen pixels wide the saddle model pulls corners
inwards by a few tenths of a pixel. Here each edge is located instead: intensity profiles
across the edge, sampled bilinearly at several stations along it, give the point where the
intensity crosses half-way between the black border and the white margin (unbiased for a
symmetric blur). The edge points are undistorted, a total-least-squares line is fitted to each
edge in normalised coordinates (where the square's edges are straight even through a distorted
lens), and adjacent lines are intersected and re-projected. The idea is that of AprilTag's edge
refinement (Olson, "AprilTag: a robust and flexible visual fiducial system", ICRA 2011).
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.cameras.camera import Intrinsics

__all__ = ["refine_quad"]

_STATIONS = np.linspace(0.18, 0.82, 9)
_MAX_SHIFT_PX = 1.5
_MIN_CONTRAST = 20.0


def _edge_points(grey: np.ndarray, quad: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Half-intensity crossings across the four edges (black inside a clockwise quad).

    Returns:
        Edge points [px], shape (n, 2), and the edge (0..3) each belongs to, shape (n,).
    """
    a, b = quad, quad[[1, 2, 3, 0]]  # edge i runs from corner i to corner i+1
    d = b - a
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    n = np.stack([d[:, 1], -d[:, 0]], axis=1)  # outward normals, (4, 2)
    offs = np.linspace(-reach, reach, 13)
    pts = a[:, None, :] + _STATIONS[None, :, None] * (b - a)[:, None, :]  # (4, S, 2)
    pts = pts.reshape(-1, 2)
    nn = np.repeat(n, len(_STATIONS), axis=0)  # (4S, 2)
    samp = pts[:, None, :] + offs[None, :, None] * nn[:, None, :]  # (4S, O, 2)
    vals = cv2.remap(
        grey, samp[..., 0].astype(np.float32), samp[..., 1].astype(np.float32), cv2.INTER_LINEAR
    )
    half = len(offs) // 2
    lo, hi = vals[:, :half].min(axis=1), vals[:, half + 1 :].max(axis=1)
    mid = 0.5 * (lo + hi)[:, None]
    above = vals >= mid
    cross = ~above[:, :-1] & above[:, 1:]  # (4S, O-1)
    dist = np.where(cross, np.abs(offs[:-1] + 0.5 * (offs[1] - offs[0])), np.inf)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(pts))
    ok = np.isfinite(dist[rows, k]) & (hi - lo >= _MIN_CONTRAST)
    v0, v1 = vals[rows, k], vals[rows, k + 1]
    off = offs[k] + (mid[:, 0] - v0) / np.where(v1 != v0, v1 - v0, 1.0) * (offs[1] - offs[0])
    edge = np.repeat(np.arange(4), len(_STATIONS))
    return (pts + off[:, None] * nn)[ok], edge[ok]


def _line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line through 2-D points: (centroid, unit direction)."""
    c = points.mean(axis=0)
    q = points - c
    sxx, syy, sxy = float(q[:, 0] @ q[:, 0]), float(q[:, 1] @ q[:, 1]), float(q[:, 0] @ q[:, 1])
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # principal axis of the 2x2 scatter matrix
    return c, np.array([np.cos(theta), np.sin(theta)])


def _intersect(
    l1: tuple[np.ndarray, np.ndarray], l2: tuple[np.ndarray, np.ndarray]
) -> np.ndarray | None:
    (p, u), (q, v) = l1, l2
    det = u[1] * v[0] - u[0] * v[1]
    if abs(det) < 1e-9:
        return None
    w = q - p
    t = (w[1] * v[0] - w[0] * v[1]) / det
    return p + t * u


def refine_quad(
    grey: np.ndarray, quad: np.ndarray, lens: Intrinsics, passes: int = 1
) -> np.ndarray:
    """Refine a detected marker quad to sub-pixel corners by edge fitting.

    Args:
        grey: Grey image, float32, shape (H, W).
        quad: Detected corners in ArUco order (clockwise in the image) [px], shape (4, 2).
        lens: The camera's lens (edges are straight after undistortion).
        passes: Refinement passes; each re-samples the edges at the refined corners.

    Returns:
        Refined corners [px], shape (4, 2); the input corners wherever an edge could not be fitted
        or a corner would move more than 1.5 px.
    """
    quad = np.asarray(quad, dtype=np.float64)
    best = quad.copy()
    for _ in range(passes):
        side = float(np.mean(np.linalg.norm(best - best[[1, 2, 3, 0]], axis=1)))
        reach = float(np.clip(0.4 * side / 6.0, 0.6, 1.5))  # stay within the one-module border
        pts, edge = _edge_points(grey, best, reach)
        if np.min(np.bincount(edge, minlength=4)) < 3:
            return best
        rays = lens.pixel_rays(pts)
        lines = [_line(rays[edge == i]) for i in range(4)]
        corners = []
        for i in range(4):
            x = _intersect(lines[i - 1], lines[i])
            if x is None:
                return best
            corners.append(x)
        new = lens.project(np.column_stack([np.asarray(corners), np.ones(4)]))
        if np.max(np.linalg.norm(new - quad, axis=1)) > _MAX_SHIFT_PX:
            return best
        best = new
    return best
