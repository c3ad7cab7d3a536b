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

from pipeline.extract._lens import Lens

__all__ = ["refine_quad"]

_STATIONS = np.linspace(0.18, 0.82, 9)
_MAX_SHIFT_PX = 1.5
_MIN_CONTRAST = 20.0


def _edge_points(grey: np.ndarray, a: np.ndarray, b: np.ndarray, reach: float) -> np.ndarray:
    """Half-intensity crossings across edge a->b (black inside on the right-hand side), shape (n, 2)."""
    d = b - a
    length = float(np.hypot(*d))
    d = d / length
    n = np.array([d[1], -d[0]])  # outward normal for a clockwise (image) quad
    offs = np.linspace(-reach, reach, 13)
    pts = a + _STATIONS[:, None] * (b - a)  # (S, 2)
    samp = pts[:, None, :] + offs[None, :, None] * n  # (S, O, 2)
    vals = cv2.remap(
        grey, samp[..., 0].astype(np.float32), samp[..., 1].astype(np.float32), cv2.INTER_LINEAR
    )
    inner, outer = vals[:, : len(offs) // 2], vals[:, len(offs) // 2 + 1 :]
    lo, hi = inner.min(axis=1), outer.max(axis=1)
    mid = 0.5 * (lo + hi)[:, None]
    above = vals >= mid
    cross = ~above[:, :-1] & above[:, 1:]  # (S, O-1)
    dist = np.where(cross, np.abs(offs[:-1] + 0.5 * (offs[1] - offs[0])), np.inf)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(pts))
    ok = np.isfinite(dist[rows, k]) & (hi - lo >= _MIN_CONTRAST)
    v0, v1 = vals[rows, k], vals[rows, k + 1]
    off = offs[k] + (mid[:, 0] - v0) / np.where(v1 != v0, v1 - v0, 1.0) * (offs[1] - offs[0])
    return (pts + off[:, None] * n)[ok]


def _line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line through points: (point on it, unit direction)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c)
    return c, vt[0]


def _intersect(
    l1: tuple[np.ndarray, np.ndarray], l2: tuple[np.ndarray, np.ndarray]
) -> np.ndarray | None:
    (p, u), (q, v) = l1, l2
    a = np.column_stack([u, -v])
    if abs(np.linalg.det(a)) < 1e-9:
        return None
    t = np.linalg.solve(a, q - p)[0]
    return p + t * u


def refine_quad(grey: np.ndarray, quad: np.ndarray, lens: Lens, passes: int = 2) -> np.ndarray:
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
        side = float(np.mean(np.linalg.norm(best - np.roll(best, -1, axis=0), axis=1)))
        reach = float(np.clip(0.4 * side / 6.0, 0.6, 1.5))  # stay within the one-module border
        lines = []
        for i in range(4):
            pts = _edge_points(grey, best[i], best[(i + 1) % 4], reach)
            if len(pts) < 3:
                return best
            lines.append(_line(lens.pixel_rays(pts)))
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
