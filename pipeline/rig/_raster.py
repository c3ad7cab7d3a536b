"""Vectorised rasterisation in numpy: triangles, textured squares and the inside of a box.

Every routine works on a per-pixel *ray map*: for pixel (u, v) the ideal normalised ray
(X/Z, Y/Z) that the camera's distortion model sends there, so depths are exact ray-plane
intersections even with lens distortion, and z is the camera depth (not the range).

Triangles are tested per pixel centre inside each triangle's pixel bounding box (all boxes
expanded in one ``np.repeat``, no Python loop over triangles), against edge functions that
are affine in the ray, and resolved with ``np.minimum.at`` into the depth buffer. Textured squares are ray-cast at the pixel centres of their bounding box and
sampled from an area-filtered mipmap, which anti-aliases the marker edges so detected corners
land within a fraction of a pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.cameras.camera import Intrinsics

__all__ = ["Fragments", "rasterise_triangles", "box_inside", "SquareHit", "raycast_square"]


@dataclass(frozen=True)
class Fragments:
    """The nearest surface found at some pixels.

    Attributes:
        pixel: Flat pixel indices v * W + u, shape (F,).
        depth: Camera depth z [m], shape (F,).
        values: Vertex attributes interpolated with the barycentrics, shape (F, A).
    """

    pixel: np.ndarray
    depth: np.ndarray
    values: np.ndarray


def _pixel_boxes(uv: np.ndarray, width: int, height: int, margin: int) -> tuple[np.ndarray, ...]:
    """Integer pixel-centre boxes covering projected points uv, shape (T, n, 2) -> u0, v0, w, h."""
    u0 = np.clip(np.ceil(uv[..., 0].min(-1)) - margin, 0, width - 1).astype(np.int64)
    u1 = np.clip(np.floor(uv[..., 0].max(-1)) + margin, -1, width - 1).astype(np.int64)
    v0 = np.clip(np.ceil(uv[..., 1].min(-1)) - margin, 0, height - 1).astype(np.int64)
    v1 = np.clip(np.floor(uv[..., 1].max(-1)) + margin, -1, height - 1).astype(np.int64)
    return u0, v0, np.maximum(u1 - u0 + 1, 0), np.maximum(v1 - v0 + 1, 0)


def _scanline_pixels(
    uv: np.ndarray, good: np.ndarray, width: int, height: int, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pixel centres of triangles, row by row between their edges.

    Args:
        uv: Projected vertices [px], shape (T, 3, 2).
        good: Triangles to rasterise, shape (T,).
        width: Image width [px].
        height: Image height [px].
        margin: Widening of each row's span [px] (curved edges under lens distortion).

    Returns:
        Triangle index and flat pixel index of every candidate, shapes (N,).
    """
    _, v0, _, bh = _pixel_boxes(uv, width, height, margin=int(np.ceil(margin)))
    bh = np.where(good, bh, 0)
    tri = np.repeat(np.arange(uv.shape[0], dtype=np.int32), bh)
    row = v0[tri] + np.arange(tri.size) - np.repeat(np.cumsum(bh) - bh, bh)  # (R,)
    p, q = uv[tri], np.roll(uv, -1, axis=1)[tri]  # edges p -> q, (R, 3, 2)
    y = row[:, None].astype(float)
    dy = q[..., 1] - p[..., 1]
    lo, hi = np.minimum(p[..., 1], q[..., 1]), np.maximum(p[..., 1], q[..., 1])
    crosses = (dy != 0) & (y >= lo - margin) & (y <= hi + margin)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip((y - p[..., 1]) / dy, 0.0, 1.0)
    x = p[..., 0] + t * (q[..., 0] - p[..., 0])
    lo_x, hi_x = np.where(crosses, x, np.inf), np.where(crosses, x, -np.inf)
    x_min = np.minimum(np.minimum(lo_x[:, 0], lo_x[:, 1]), lo_x[:, 2]) - margin
    x_max = np.maximum(np.maximum(hi_x[:, 0], hi_x[:, 1]), hi_x[:, 2]) + margin
    u_start = np.clip(np.ceil(x_min), 0, width).astype(np.int64)
    u_end = np.clip(np.floor(x_max), -1, width - 1).astype(np.int64)
    n = np.maximum(u_end - u_start + 1, 0)
    r_id = np.repeat(np.arange(row.size), n)
    u = u_start[r_id] + np.arange(r_id.size) - np.repeat(np.cumsum(n) - n, n)
    return tri[r_id], row[r_id] * width + u


def rasterise_triangles(
    verts: np.ndarray,
    normals: np.ndarray,
    tris: np.ndarray,
    intr: Intrinsics,
    rays: np.ndarray,
    depth: np.ndarray,
    attributes: np.ndarray,
) -> Fragments:
    """Z-buffer the front-facing triangles into ``depth`` and return the pixels they won.

    Args:
        verts: Vertices [m], camera frame, shape (V, 3).
        normals: Unit outward vertex normals, camera frame, shape (V, 3).
        tris: Vertex indices, shape (T, 3).
        intr: Intrinsics of the image.
        rays: Ray map, float32, shape (H, W, 2).
        depth: Flat depth buffer [m], float32, shape (H * W,); lowered in place where a
            triangle is nearer.
        attributes: Per-vertex values to interpolate (shading, incidence), shape (V, A).

    Returns:
        The fragments now on top (a pixel may repeat, with equal depth).
    """
    w_img, h_img = intr.width, intr.height
    tv = verts[tris]  # (T, 3, 3)
    face = np.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    flip = np.einsum("ij,ij->i", face, normals[tris].sum(1)) < 0
    face[flip] *= -1.0
    keep = (tv[..., 2].min(1) > 1e-3) & (np.einsum("ij,ij->i", face, tv[:, 0]) < 0)
    tris, tv, face = tris[keep], tv[keep], face[keep]
    empty = Fragments(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, attributes.shape[1])))
    if tris.shape[0] == 0:
        return empty
    q = tv[..., :2] / tv[..., 2:]  # (T, 3, 2) ideal normalised coordinates
    (ax, ay), (bx, by), (cx, cy) = q[:, 0].T, q[:, 1].T, q[:, 2].T
    area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    good = np.abs(area) > 1e-14
    area = np.where(good, area, 1.0)
    # barycentrics w0, w1 and the inverse depth 1/z are affine in the ray (rx, ry)
    inv_d = 1.0 / np.einsum("ij,ij->i", face, tv[:, 0])
    bary = np.column_stack(
        [
            (by - cy) / area,
            (cx - bx) / area,
            (bx * cy - by * cx) / area,
            (cy - ay) / area,
            (ax - cx) / area,
            (cx * ay - cy * ax) / area,
        ]
    ).astype(np.float32)  # (T, 6)
    # per triangle: 1/z = plane . (rx, ry, 1), then attributes a2, a0 - a2, a1 - a2
    att = attributes[tris]  # (T, 3, A)
    shade = np.column_stack(
        [face * inv_d[:, None], att[:, 2], att[:, 0] - att[:, 2], att[:, 1] - att[:, 2]]
    )
    shade = shade.astype(np.float32)  # (T, 3 + 3A)
    uv = intr.project(tv.reshape(-1, 3)).reshape(-1, 3, 2)
    t_id, pix = _scanline_pixels(uv, good, w_img, h_img, margin=1.0 if intr.distorted else 0.0)
    if t_id.size == 0:
        return empty
    r = rays.reshape(-1, 2)[pix]
    rx, ry = r[:, 0], r[:, 1]
    c = bary[t_id]
    w0 = c[:, 0] * rx + c[:, 1] * ry + c[:, 2]
    w1 = c[:, 3] * rx + c[:, 4] * ry + c[:, 5]
    eps = np.float32(1e-6)
    keep = np.flatnonzero((w0 >= -eps) & (w1 >= -eps) & (w0 + w1 <= 1 + eps))
    t_id, pix, rx, ry, w0, w1 = t_id[keep], pix[keep], rx[keep], ry[keep], w0[keep], w1[keep]
    sh = shade[t_id]
    z = 1.0 / (sh[:, 0] * rx + sh[:, 1] * ry + sh[:, 2])
    np.minimum.at(depth, pix, z)
    won = np.flatnonzero(z <= depth[pix])
    sh, pix, z, w0, w1 = sh[won], pix[won], z[won], w0[won, None], w1[won, None]
    k = attributes.shape[1]
    values = sh[:, 3 : 3 + k] + w0 * sh[:, 3 + k : 3 + 2 * k] + w1 * sh[:, 3 + 2 * k :]
    return Fragments(pixel=pix, depth=z, values=values)


def box_inside(
    origin: np.ndarray, dirs: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where rays from a point inside a box leave it.

    Args:
        origin: Ray origin [m], inside the box, shape (3,).
        dirs: Ray directions scaled so that the camera depth is the ray parameter, shape (N, 3).
        lower: Lower box corner [m], shape (3,).
        upper: Upper box corner [m], shape (3,).

    Returns:
        Ray parameter (camera depth z [m]) at the exit, shape (N,), and the face hit, shape (N,):
        0 -x, 1 +x, 2 -y, 3 +y, 4 floor (-z), 5 ceiling (+z).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(dirs > 0, upper, lower)
        t = (bound - origin) / dirs
    t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
    axis = np.argmin(t, axis=1)
    t_exit = t[np.arange(t.shape[0]), axis]
    face = 2 * axis + (dirs[np.arange(t.shape[0]), axis] > 0)
    return t_exit, face


@dataclass(frozen=True)
class SquareHit:
    """A textured square's coverage of the pixels in its bounding box.

    Attributes:
        u0: Left column of the box.
        v0: Top row of the box.
        coverage: Fraction of each pixel covered by the square, shape (h, w).
        value: Mean texture value over the covered part, shape (h, w).
        depth: Camera depth of the square's plane at each pixel centre [m], shape (h, w).
        cos: |cos| of the angle between each pixel's ray and the square's normal, shape (h, w).
    """

    u0: int
    v0: int
    coverage: np.ndarray
    value: np.ndarray
    depth: np.ndarray
    cos: np.ndarray


def raycast_square(
    center: np.ndarray,
    normal: np.ndarray,
    x_axis: np.ndarray,
    side: float,
    mipmaps: tuple[np.ndarray, ...],
    intr: Intrinsics,
    rays: np.ndarray,
) -> SquareHit | None:
    """Ray-cast a textured square (camera frame) into its pixel bounding box.

    Each pixel centre's ray (from the ray map, so lens distortion is included) meets the
    square's plane at texture coordinates that are looked up bilinearly in the coarsest mipmap
    level whose texels span at most two pixels: the texture is area-filtered, so the edges are
    anti-aliased (with about a pixel of blur, like a real lens) and stay where they belong.

    Args:
        center: Centre of the square [m], camera frame, shape (3,).
        normal: Unit normal of the printed face, camera frame, shape (3,).
        x_axis: Unit in-plane direction of the texture's +x (columns), camera frame, shape (3,).
        side: Side of the whole textured square [m].
        mipmaps: Premultiplied (value * alpha, alpha) levels, each padded by one transparent
            texel, finest first, each half the previous size, shapes (T_l + 2, T_l + 2, 2).
        intr: Intrinsics of the image.
        rays: Ray map, float32, shape (H, W, 2).

    Returns:
        The coverage, or ``None`` when the square faces away or is outside the image.
    """
    if float(normal @ center) >= 0.0:
        return None  # seen from behind
    y_axis = np.cross(normal, x_axis)
    h = 0.5 * side
    corners = center + np.array([[-h, h], [h, h], [h, -h], [-h, -h]]) @ np.stack([x_axis, y_axis])
    if corners[:, 2].min() <= 1e-3:
        return None
    uv = intr.project(corners)
    u0, v0, bw, bh = (int(a[0]) for a in _pixel_boxes(uv[None], intr.width, intr.height, margin=1))
    if bw == 0 or bh == 0:
        return None
    side_px = float(np.linalg.norm(uv - np.roll(uv, 1, axis=0), axis=1).min())
    sizes = np.array([m.shape[0] - 2 for m in mipmaps])
    fine_enough = np.flatnonzero(sizes >= 0.5 * side_px)  # texels of at most 2 px
    level = int(fine_enough[-1]) if fine_enough.size else 0
    tex, t = mipmaps[level], float(sizes[level])
    r = rays[v0 : v0 + bh, u0 : u0 + bw]  # rays through the pixel centres
    rx, ry = r[..., 0], r[..., 1]
    n = normal.astype(np.float32)
    dot_n = rx * n[0] + ry * n[1] + n[2]  # n . (rx, ry, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.float32(normal @ center) / dot_n
    ok = np.isfinite(z) & (z > 0)
    # texture coordinates of the hit point z (rx, ry, 1) in texel units, +1 padding, -0.5 centre
    ax, ay = (
        x_axis.astype(np.float32) * np.float32(t / side),
        y_axis.astype(np.float32) * np.float32(t / side),
    )
    mx = z * (rx * ax[0] + ry * ax[1] + ax[2]) + np.float32(
        t / 2 + 0.5 - (center @ x_axis) * t / side
    )
    my = np.float32(t / 2 + 0.5 + (center @ y_axis) * t / side) - z * (
        rx * ay[0] + ry * ay[1] + ay[2]
    )
    mx[~ok] = -2.0
    sample = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    coverage = sample[..., 1]
    value = sample[..., 0] / np.maximum(coverage, 1e-6)
    cos = np.abs(dot_n) / np.sqrt(rx * rx + ry * ry + 1.0)
    return SquareHit(
        u0=u0, v0=v0, coverage=coverage, value=value, depth=np.where(ok, z, np.inf), cos=cos
    )
