"""Closed-form exact box least squares for two motors (P = 2), vectorised over goals and regions.

With H = JᵀWJ positive definite, the objective over region r splits as

    ½‖W^½(Jα + c − g)‖² = φ_r(g) + ½ (α − u)ᵀ H (α − u),

where u = H⁻¹JᵀW(g − c) is the unconstrained minimiser and φ_r(g) the unconstrained
objective. If u lies in the box it is the answer. Otherwise the optimum lies on the boundary,
the union of the four edges; on an edge (one coordinate at a bound) the objective is a convex
1-D quadratic, so its minimiser is the clipped stationary point. The best of the four clipped
edge points is exact. This is the fast path of :mod:`pipeline.runtime.first_order`: a handful
of element-wise operations on (B, R, 2, 2) arrays and one matrix product per batch.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PlaneTerms", "plane_terms", "solve_plane"]


@dataclass(frozen=True, eq=False)
class PlaneTerms:
    """Goal-independent terms of the P = 2 closed form, R regions, N shape entries.

    Every goal-linear quantity comes out of one product z = g @ gain + offset, laid out as
    [u_i per edge (4R) | u_j per edge (4R) | u (2R) | Lᵀu (2R) | −gᵀWc_r (R)], where edges
    are indexed [r, side (lo, hi), fixed coordinate i] and j is the other coordinate.

    Attributes:
        gain: shape (N, 13R).  offset: shape (13R,).
        half_cwc: ½ cᵀWc per region, shape (R,).
        lo_tol, hi_tol: Region bounds widened by the inside tolerance [steps], shape (R, 2).
        lo, hi: Region bounds [steps], shape (R, 2).
        bound: Edge bound of the fixed coordinate [steps], shape (R, 2, 2).
        other_lo, other_hi: Bounds of the free coordinate per edge [steps], shape (R, 2, 2).
        ratio: H_ij / H_jj per edge, shape (R, 2, 2).
        h_ii, h_ij, h_jj: ½H_ii, H_ij, ½H_jj per edge, shape (R, 2, 2).
    """

    gain: np.ndarray
    offset: np.ndarray
    half_cwc: np.ndarray
    lo_tol: np.ndarray
    hi_tol: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    bound: np.ndarray
    other_lo: np.ndarray
    other_hi: np.ndarray
    ratio: np.ndarray
    h_ii: np.ndarray
    h_ij: np.ndarray
    h_jj: np.ndarray


def plane_terms(
    H: np.ndarray,
    M: np.ndarray,
    k: np.ndarray,
    cwc: np.ndarray,
    wc: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> PlaneTerms | None:
    """Precompute the closed form; None when some H is not safely positive definite.

    Args:
        H: JᵀWJ, shape (R, 2, 2).  M: JᵀW, shape (R, 2, N).  k: JᵀWc, shape (R, 2).
        cwc: cᵀWc, shape (R,).  wc: Wc, shape (R, N).  lo, hi: Region bounds, shape (R, 2).
    """
    h00, h01, h11 = H[:, 0, 0], H[:, 0, 1], H[:, 1, 1]
    det = h00 * h11 - h01 * h01
    if not np.all((h00 > 0) & (h11 > 0) & (det > 1e-10 * h00 * h11)):
        return None
    r, _, n = M.shape
    hinv = np.linalg.inv(H)  # (R, 2, 2)
    gu, ou = hinv @ M, -np.einsum("rpq,rq->rp", hinv, k)  # u = ou + gu g: (R, 2, N), (R, 2)
    lt = np.swapaxes(np.linalg.cholesky(H), 1, 2)  # Lᵀ, (R, 2, 2)
    gv, ov = lt @ gu, np.einsum("rpq,rq->rp", lt, ou)
    edge = (r, 2, 2)
    gi = np.broadcast_to(gu[:, None, :, :], (r, 2, 2, n))
    oi = np.broadcast_to(ou[:, None, :], edge)
    gain = np.concatenate(
        [
            gi.reshape(4 * r, n),
            gi[:, :, ::-1].reshape(4 * r, n),
            gu.reshape(2 * r, n),
            gv.reshape(2 * r, n),
            -wc,
        ]
    ).T  # (N, 13R)
    offset = np.concatenate(
        [oi.ravel(), oi[:, :, ::-1].ravel(), ou.ravel(), ov.ravel(), np.zeros(r)]
    )
    diag = np.stack([h00, h11], axis=1)  # (R, 2)
    tol = 1e-9 * (hi - lo)
    full = lambda a: np.ascontiguousarray(np.broadcast_to(a, edge))  # noqa: E731
    out = PlaneTerms(
        gain=np.ascontiguousarray(gain),
        offset=offset,
        half_cwc=0.5 * cwc,
        lo_tol=lo - tol,
        hi_tol=hi + tol,
        lo=np.array(lo),
        hi=np.array(hi),
        bound=np.stack([lo, hi], axis=1),
        other_lo=full(lo[:, None, ::-1]),
        other_hi=full(hi[:, None, ::-1]),
        ratio=full((h01[:, None] / diag[:, ::-1])[:, None, :]),
        h_ii=full(0.5 * diag[:, None, :]),
        h_ij=full(h01[:, None, None]),
        h_jj=full(0.5 * diag[:, None, ::-1]),
    )
    for a in vars(out).values():
        a.setflags(write=False)
    return out


def solve_plane(t: PlaneTerms, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best region and its exact box minimiser for one goal or a batch.

    Args:
        t: From :func:`plane_terms`.
        g: Goals (weight-masked entries set to 0) [m], shape (N,) or (B, N).

    Returns:
        alpha [steps], shape (2,) or (B, 2), and the winning region, shape () or (B,).
    """
    r = t.half_cwc.shape[0]
    lead = g.shape[:-1]
    z = g @ t.gain + t.offset  # (..., 13R)
    ui = z[..., : 4 * r].reshape(*lead, r, 2, 2)
    uj = z[..., 4 * r : 8 * r].reshape(*lead, r, 2, 2)
    u = z[..., 8 * r : 10 * r].reshape(*lead, r, 2)
    v = z[..., 10 * r : 12 * r].reshape(*lead, r, 2)
    phi = z[..., 12 * r :] + t.half_cwc - 0.5 * np.einsum("...i,...i->...", v, v)  # minus ½gᵀWg
    inside = np.all((u >= t.lo_tol) & (u <= t.hi_tol), axis=-1)  # (..., R)
    di = t.bound - ui  # (..., R, 2, 2)
    xj = np.minimum(np.maximum(uj - t.ratio * di, t.other_lo), t.other_hi)
    dj = xj - uj
    val = (di * (t.h_ii * di + t.h_ij * dj) + t.h_jj * dj * dj).reshape(*lead, r, 4)
    box = val.min(axis=-1)
    total = phi + np.where(inside, 0.0, box)
    region = np.argmin(total, axis=-1)
    if not lead:
        rr = int(region)
        alpha = u[rr].copy()
        if not inside[rr]:
            e = int(np.argmin(val[rr]))
            side, i = divmod(e, 2)
            alpha[i] = t.bound[rr, side, i]
            alpha[1 - i] = xj[rr, side, i]
        return np.minimum(np.maximum(alpha, t.lo[rr]), t.hi[rr]), region
    rows = np.arange(g.shape[0])
    alpha = u[rows, region]
    e = np.argmin(val[rows, region], axis=-1)
    side, i = e // 2, e % 2
    edge = ~inside[rows, region]
    alpha[edge, i[edge]] = t.bound[region, side, i][edge]
    alpha[edge, 1 - i[edge]] = xj[rows, region, side, i][edge]
    return np.minimum(np.maximum(alpha, t.lo[region]), t.hi[region]), region
