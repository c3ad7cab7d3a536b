"""Closed-form exact box least squares for two motors (P = 2), vectorised over goals and regions.

With H = JᵀWJ positive definite, the objective over region r splits as

    ½‖W^½(Jα + c − g)‖² = φ_r(g) + ½ (α − u)ᵀ H (α − u),

where u = H⁻¹JᵀW(g − c) is the unconstrained minimiser and φ_r(g) the unconstrained
objective. If u lies in the box it is the answer. Otherwise the optimum lies on the boundary,
the union of the four edges; on an edge (coordinate i at a bound β, j free) the objective is a
convex 1-D quadratic, so its minimiser is the clipped stationary point
x_j = clip(σ_j, lo_j, hi_j) with σ_j = u_j − (H_ij/H_jj)(β − u_i), and its value is

    ½ S_i (β − u_i)² + ½ H_jj (x_j − σ_j)²,   S_i = H_ii − H_ij²/H_jj > 0.

The best of the four edge points is exact. Every quantity before the clip is affine in the
goal, so one matrix product gives them all, already scaled by √(S_i/2) and √(H_jj/2); the
rest is about twenty element-wise operations on (…, 4R) arrays. This is the fast path of
:mod:`pipeline.runtime.first_order`.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PlaneTerms", "plane_terms", "solve_plane"]


@dataclass(frozen=True, eq=False)
class PlaneTerms:
    """Goal-independent terms of the P = 2 closed form, R regions, N shape entries.

    One product z = g @ gain + offset gives, in blocks of R (edges k = 0..3 are
    (lo, i=0), (lo, i=1), (hi, i=0), (hi, i=1)):

    * q_k = ±√(S_i/2) (β_k − u_i), the sign making q_k ≤ 0 on the inner side (4R);
    * t_k = √(H_jj/2) σ_j (4R);
    * ½‖Lᵀu‖² as the squares of v/√2, two blocks (2R), with H = LLᵀ;
    * ½ cᵀWc − gᵀWc per region (R);
    * u itself, two blocks (2R).

    Attributes:
        gain: shape (N, 13R).  offset: shape (13R,).
        t_lo, t_hi: Clip bounds of t per edge, √(H_jj/2)·(lo_j, hi_j), shape (4R,).
        t_unscale: 1/√(H_jj/2) per edge, shape (4R,).
        lo, hi: Region bounds [steps], shape (R, 2).
        bound: β per edge [steps], shape (4, R).
        box: ((lo0, lo1), (hi0, hi1)) per region as Python floats, for the scalar fast path.
    """

    gain: np.ndarray
    offset: np.ndarray
    t_lo: np.ndarray
    t_hi: np.ndarray
    t_unscale: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    bound: np.ndarray
    box: tuple[tuple[tuple[float, float], tuple[float, float]], ...]


EDGE_SIDE = np.array([0, 0, 1, 1])
EDGE_AXIS = np.array([0, 1, 0, 1])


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
    hinv = np.linalg.inv(H)  # (R, 2, 2)
    gu, ou = hinv @ M, -np.einsum("rpq,rq->rp", hinv, k)  # u = ou + gu g: (R, 2, N), (R, 2)
    diag = np.stack([h00, h11], axis=1)  # (R, 2)
    gains, offsets, t_lo, t_hi, t_unscale = [], [], [], [], []
    bounds = np.stack([lo, hi])  # (2, R, 2): side, region, axis
    for side, i in zip(EDGE_SIDE, EDGE_AXIS, strict=True):  # q_k blocks
        j = 1 - i
        sign = 1.0 if side == 0 else -1.0
        root = np.sqrt(0.5 * (diag[:, i] - h01 * h01 / diag[:, j]))  # √(S_i / 2), (R,)
        gains.append(-(sign * root)[:, None] * gu[:, i])
        offsets.append(sign * root * (bounds[side, :, i] - ou[:, i]))
    for side, i in zip(EDGE_SIDE, EDGE_AXIS, strict=True):  # t_k blocks
        j = 1 - i
        ratio = h01 / diag[:, j]
        root = np.sqrt(0.5 * diag[:, j])
        gains.append(root[:, None] * (gu[:, j] + ratio[:, None] * gu[:, i]))
        offsets.append(root * (ou[:, j] - ratio * (bounds[side, :, i] - ou[:, i])))
        t_lo.append(root * lo[:, j])
        t_hi.append(root * hi[:, j])
        t_unscale.append(1.0 / root)
    lt = np.swapaxes(np.linalg.cholesky(H), 1, 2) / np.sqrt(2.0)  # Lᵀ/√2, (R, 2, 2)
    gv, ov = lt @ gu, np.einsum("rpq,rq->rp", lt, ou)
    gains += [gv[:, 0], gv[:, 1], -wc, gu[:, 0], gu[:, 1]]
    offsets += [ov[:, 0], ov[:, 1], 0.5 * cwc, ou[:, 0], ou[:, 1]]
    out = PlaneTerms(
        gain=np.ascontiguousarray(np.concatenate(gains).T),
        offset=np.concatenate(offsets),
        t_lo=np.concatenate(t_lo),
        t_hi=np.concatenate(t_hi),
        t_unscale=np.concatenate(t_unscale),
        lo=np.array(lo),
        hi=np.array(hi),
        bound=np.stack([bounds[side, :, i] for side, i in zip(EDGE_SIDE, EDGE_AXIS, strict=True)]),
        box=tuple((tuple(a), tuple(b)) for a, b in zip(lo.tolist(), hi.tolist(), strict=True)),
    )
    for a in vars(out).values():
        if isinstance(a, np.ndarray):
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
    if g.ndim == 2:
        return _solve_batch(t, g)
    r = t.lo.shape[0]
    z = g @ t.gain + t.offset  # (13R,)
    v0, v1 = z[8 * r : 9 * r], z[9 * r : 10 * r]
    phi = z[10 * r : 11 * r] - v0 * v0 - v1 * v1  # unconstrained objective − ½gᵀWg, (R,)
    rr = int(phi.argmin())
    if z[rr] <= 0.0 and z[r + rr] <= 0.0 and z[2 * r + rr] <= 0.0 and z[3 * r + rr] <= 0.0:
        # The region with the lowest unconstrained objective holds its own minimiser: no other
        # region can do better (their constrained objectives are at least their φ).
        (lo0, lo1), (hi0, hi1) = t.box[rr]
        a0, a1 = float(z[11 * r + rr]), float(z[12 * r + rr])
        return np.array((min(max(a0, lo0), hi0), min(max(a1, lo1), hi1))), rr
    q, tt = z[: 4 * r], z[4 * r : 8 * r]
    tc = np.minimum(np.maximum(tt, t.t_lo), t.t_hi)
    ec = tc - tt
    val = q * q + ec * ec  # (4R,): ½(α − u)ᵀH(α − u) at each edge's point
    box = np.minimum(
        np.minimum(val[:r], val[r : 2 * r]), np.minimum(val[2 * r : 3 * r], val[3 * r :])
    )
    qmax = np.maximum(np.maximum(q[:r], q[r : 2 * r]), np.maximum(q[2 * r : 3 * r], q[3 * r :]))
    rr = int((phi + box * (qmax > 0.0)).argmin())
    if qmax[rr] > 0.0:
        k = int(val[rr::r].argmin())
        i = int(EDGE_AXIS[k])
        alpha = np.empty(2)
        alpha[i] = t.bound[k, rr]
        alpha[1 - i] = tc[k * r + rr] * t.t_unscale[k * r + rr]
    else:
        alpha = z[11 * r + rr :: r]
    return np.minimum(np.maximum(alpha, t.lo[rr]), t.hi[rr]), rr


def _solve_batch(t: PlaneTerms, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batch path with pruning: edges are evaluated only where they could win.

    A region whose unconstrained minimiser u lies in its box is solved exactly by u; its value
    φ_r bounds the goal's optimum from above. Any other region's value is at least its φ_r,
    so only regions with φ_r below that bound need their four edges. The result is the same
    exact optimum as the full evaluation, at a fraction of the work for reachable goals.
    """
    r = t.lo.shape[0]
    b = g.shape[0]
    z = g @ t.gain + t.offset  # (B, 13R)
    q = z[:, : 4 * r]
    qmax = np.maximum(
        np.maximum(q[:, :r], q[:, r : 2 * r]), np.maximum(q[:, 2 * r : 3 * r], q[:, 3 * r : 4 * r])
    )
    v0, v1 = z[:, 8 * r : 9 * r], z[:, 9 * r : 10 * r]
    phi = z[:, 10 * r : 11 * r] - v0 * v0 - v1 * v1  # (B, R): unconstrained objective − ½gᵀWg
    inside = qmax <= 0.0
    total = np.where(inside, phi, np.inf)
    bound = total.min(axis=1)  # (B,)
    bi, ri = np.nonzero(~inside & (phi < bound[:, None]))
    edge_k = np.zeros((b, r), dtype=np.int64)
    edge_x = np.zeros((b, r))
    if bi.size:
        cols = ri[:, None] + r * np.arange(4)  # (C, 4)
        qc = q[bi[:, None], cols]
        tt = z[bi[:, None], 4 * r + cols]
        tc = np.minimum(np.maximum(tt, t.t_lo[cols]), t.t_hi[cols])
        ec = tc - tt
        val = qc * qc + ec * ec  # (C, 4)
        k = np.argmin(val, axis=1)
        c = np.arange(bi.size)
        total[bi, ri] = phi[bi, ri] + val[c, k]
        edge_k[bi, ri] = k
        edge_x[bi, ri] = tc[c, k] * t.t_unscale[cols[c, k]]
    region = np.argmin(total, axis=1)
    rows = np.arange(b)
    alpha = np.stack([z[rows, 11 * r + region], z[rows, 12 * r + region]], axis=1)
    on = np.flatnonzero(~inside[rows, region])
    if on.size:
        k = edge_k[on, region[on]]
        i = EDGE_AXIS[k]
        alpha[on, i] = t.bound[k, region[on]]
        alpha[on, 1 - i] = edge_x[on, region[on]]
    return np.minimum(np.maximum(alpha, t.lo[region]), t.hi[region]), region
