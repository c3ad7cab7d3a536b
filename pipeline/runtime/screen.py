"""The ``screen`` kernel: exact box IK for any P by lower bounds, faces only where they can win.

For H_r = J_rᵀWJ_r positive definite, region r's objective splits as ½gᵀWg + φ_r(g) +
½(α − u_r)ᵀH_r(α − u_r), u_r = H_r⁻¹J_rᵀW(g − c_r) the unconstrained minimiser. One product of
the goal with an (N, R(2P+1)) matrix gives every u_r, φ_r, and so the lower bound

    φ_r + max_i ½ S_i dist(u_ri, [lo_ri, hi_ri])²,   S_i = 1 / (H_r⁻¹)_ii,

the exact minimum over the slab lo_i ≤ α_i ≤ hi_i, which contains the box. The search is
best first: the region of the lowest bound is solved (by u_r when u_r lies in its box, then the
bound is its optimum and nothing can beat it, else by face enumeration); then every region
whose bound is still below the best value found (a batch first in rounds of one region per
goal). Regions whose bound is at or above the best are skipped: the pruning is exact.

Face enumeration works in u (:func:`~pipeline.runtime.kernels.boxqp.unconstrained_faces`):
one product of (u, 1) with a (P + 1, 2PK) map per region gives every face's minimiser, scaled
to the box, and its excess over φ_r as P squares, K = 3^P faces, with no product with the goal. Beyond
P = 5 the box kernel's active-set method solves the regions instead.

Layout, chosen so that no step reduces over a short axis (numpy's slowest case): the goal
product is axis-major, P blocks of R for u, P blocks of R for Lᵀu/√2, then R for
½cᵀWc − gᵀWc; the face maps put each face's P entries P·K apart (p-major), so the sum over
P of a face's squares and its feasibility are P − 1 element-wise steps on (·, K) blocks.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.runtime.kernels import ENUMERATE_MAX_P, solve_box_qp, unconstrained_faces
from pipeline.runtime.kernels.plane import _GEMM_SINGLE  # batches: one OpenBLAS thread
from pipeline.runtime.problem import IKProblem
from pipeline.runtime.result import Solution

__all__ = ["Screen", "screen_terms", "screen_one", "screen_batch", "screen_regions"]

_FEASIBLE = 1.0 + 1e-9
"""A face's minimiser counts as inside its box within 1e-9 of the half-width."""

_ROUNDS = 3
"""A batch solves each goal's lowest open bound this many times, one region per goal a round,
before solving every region still below its goal's best at once: fewer exact solves when the
bounds are loose (nearly redundant motors)."""

_PAIR_SCRATCH = 2**20
"""Bound on the face values of the (goal, region) pairs a batch solves at once [bytes]
(2PK doubles a pair): small enough to stay in cache, which halves the time per pair."""


@dataclass(frozen=True, eq=False)
class Screen:
    """Goal-independent terms of the ``screen`` kernel, R regions of P motors, N entries.

    Attributes:
        gain: shape (N, R(2P+1)); ``g @ gain + offset`` is, axis-major, u_ri (P blocks of R),
            (Lᵀu_r/√2)_i (P blocks of R, H_r = LLᵀ) and ½cᵀWc − gᵀWc (R), so that φ_r = last −
            Σ_i (Lᵀu_r/√2)_i² (the common ½gᵀWg left out).
        offset: shape (R(2P+1),).
        lo, hi: Region bounds [steps], axis-major (entry i·R + r), shape (PR,).
        half_s: ½ S_i = ½ / (H_r⁻¹)_ii, axis-major, shape (PR,).
        maps: Face maps of :func:`~pipeline.runtime.kernels.boxqp.unconstrained_faces`:
            ``(u_r, 1) @ maps[r]`` (2PK) holds every face's minimiser scaled to the box,
            t = (α − mid) / half, at p·K + k, then its excess Lᵀ(α − u)/√2 at PK + p·K + k;
            shape (R, P + 1, 2PK); None for P > 5.
        mid, half: Box centres and half-widths [steps], shape (R, P).
    """

    gain: np.ndarray
    offset: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    half_s: np.ndarray
    maps: np.ndarray | None
    mid: np.ndarray
    half: np.ndarray


def _positive_definite(H: np.ndarray) -> bool:
    ev = np.linalg.eigvalsh(H)  # (R, P), ascending
    return bool(np.all(ev[:, 0] > 1e-10 * np.maximum(ev[:, -1], 1e-300)))


def screen_terms(
    H: np.ndarray,
    M: np.ndarray,
    k: np.ndarray,
    cwc: np.ndarray,
    wc: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> Screen | None:
    """The ``screen`` kernel's terms; None when some H is not safely positive definite."""
    if not _positive_definite(H):
        return None
    r, p, n = M.shape
    hinv = np.linalg.inv(H)
    gu, ou = hinv @ M, -np.einsum("rpq,rq->rp", hinv, k)  # u = ou + gu g: (R, P, N), (R, P)
    lt = np.swapaxes(np.linalg.cholesky(H), 1, 2) / np.sqrt(2.0)  # (R, P, P)
    gv, ov = lt @ gu, np.einsum("rpq,rq->rp", lt, ou)

    def axis_major(a: np.ndarray) -> np.ndarray:  # (R, P, ...) → (P·R, ...), row i·R + r
        return np.swapaxes(a, 0, 1).reshape(p * r, *a.shape[2:])

    gain = np.concatenate([axis_major(gu), axis_major(gv), -wc]).T
    offset = np.concatenate([axis_major(ou), axis_major(ov), 0.5 * cwc])
    mid, half = 0.5 * (lo + hi), np.where(hi > lo, 0.5 * (hi - lo), 1.0)
    maps = None
    if p <= ENUMERATE_MAX_P:
        faces = unconstrained_faces(H, lo, hi)  # (R, K, 2P, P + 1)
        faces[:, :, :p, p] -= mid[:, None]
        faces[:, :, :p] /= half[:, None, :, None]  # t = (α − mid) / half
        kk = faces.shape[1]
        maps = faces.reshape(r, kk, 2, p, p + 1).transpose(0, 4, 2, 3, 1).reshape(r, p + 1, -1)
    out = Screen(
        np.ascontiguousarray(gain),
        offset,
        axis_major(lo).copy(),
        axis_major(hi).copy(),
        axis_major(0.5 / np.diagonal(hinv, axis1=1, axis2=2)).copy(),
        np.ascontiguousarray(maps) if maps is not None else None,
        mid,
        half,
    )
    for a in vars(out).values():
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    return out


def _bounds(
    sc: Screen, g: np.ndarray, r: int, p: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For goals (…, N): u axis-major (…, PR), φ (…, R), the bound's gap (…, R; zero exactly
    when u lies in its box) and the lower bound φ + gap (…, R)."""
    if g.ndim == 1:
        z = g @ sc.gain
    else:
        z = np.empty((g.shape[0], sc.gain.shape[1]))
        step = max(8, _GEMM_SINGLE // sc.gain.size)
        for i in range(0, g.shape[0], step):
            np.matmul(g[i : i + step], sc.gain, out=z[i : i + step])
    z += sc.offset
    pr = p * r
    u = z[..., :pr]
    d = np.maximum(u, sc.lo)
    np.minimum(d, sc.hi, out=d)
    d -= u
    d *= d
    d *= sc.half_s
    gap = d[..., :r]
    for i in range(1, p):
        np.maximum(gap, d[..., i * r : (i + 1) * r], out=gap)
    v = z[..., pr : 2 * pr]
    v *= v
    phi = z[..., 2 * pr :]
    for i in range(p):
        phi -= v[..., i * r : (i + 1) * r]
    return u, phi, gap, phi + gap


def _best_face(y: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray]:
    """The feasible face of lowest excess, from face values y (C, 2PK) (the excesses are
    overwritten).

    Returns:
        Its minimiser scaled to the box, t (C, P), and its excess ½(α − u)ᵀH(α − u) (C,).
    """
    c, kp = y.shape[0], y.shape[1] // 2
    k = kp // p
    t, ex = y[:, :kp], y[:, kp:]
    a = np.abs(t)
    reach = a[:, :k]  # max_p |t_p| of each face
    for i in range(1, p):
        np.maximum(reach, a[:, i * k : (i + 1) * k], out=reach)
    ex *= ex
    val = ex[:, :k].copy()
    for i in range(1, p):
        val += ex[:, i * k : (i + 1) * k]
    np.copyto(val, np.inf, where=reach > _FEASIBLE)
    best = val.argmin(axis=1)
    rows = np.arange(c)
    return t.reshape(c, p, k)[rows, :, best], val[rows, best]


def _exact(
    pb: IKProblem, sc: Screen, regions: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact box optima of the regions (C,) from their unconstrained minimisers u (C, P).

    Returns:
        The optimum scaled to its box, t = (α − mid) / half in [−1, 1], shape (C, P), and its
        excess over φ, ½(α − u)ᵀH(α − u), shape (C,).
    """
    if sc.maps is None:
        H = pb.H[regions]
        sol = solve_box_qp(H, -np.einsum("cpq,cq->cp", H, u), pb.lo[regions], pb.hi[regions])
        excess = sol.value + 0.5 * np.einsum("cp,cpq,cq->c", u, H, u)
        return (sol.x - sc.mid[regions]) / sc.half[regions], excess
    c, p = u.shape
    u1 = np.ones((c, 1, p + 1))
    u1[:, 0, :p] = u
    return _best_face((u1 @ sc.maps[regions])[:, 0], p)


def _exact_one(pb: IKProblem, sc: Screen, r: int, u: np.ndarray) -> tuple[np.ndarray, float]:
    """:func:`_exact` for one region r and u (P,), in as few numpy calls as it takes (the
    single-goal path): t (P,) and the excess."""
    if sc.maps is None:
        t, e = _exact(pb, sc, np.array([r]), u[None])
        return t[0], e.item(0)
    p = u.shape[0]
    maps = sc.maps[r]
    y = u @ maps[:p]
    y += maps[p]
    k = y.shape[0] // (2 * p)
    reach = np.maximum.reduce(np.abs(y[: p * k]).reshape(p, k), axis=0)  # max_p |t_p|
    ex = y[p * k :]
    ex *= ex
    val = np.add.reduce(ex.reshape(p, k), axis=0)
    val[reach > _FEASIBLE] = np.inf
    best = int(val.argmin())
    return y[best : p * k : k], val.item(best)


def _exact_grouped(
    pb: IKProblem, sc: Screen, regions: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_exact` for many (region, u) pairs of a batch: the pairs sorted by region, one
    product per region writes their face values in place (the maps are not gathered), then
    one :func:`_best_face` for all."""
    if sc.maps is None:
        return _exact(pb, sc, regions, u)
    c, p = u.shape
    order = np.argsort(regions, kind="stable")
    sorted_ = regions[order]
    u1 = np.ones((c, p + 1))
    u1[:, :p] = u[order]
    y = np.empty((c, sc.maps.shape[2]))
    cut = [0, *(np.flatnonzero(np.diff(sorted_)) + 1).tolist(), c]
    for a, b in zip(cut[:-1], cut[1:], strict=True):
        np.matmul(u1[a:b], sc.maps[sorted_[a]], out=y[a:b])
    ts, vs = _best_face(y, p)
    t, val = np.empty((c, p)), np.empty(c)
    t[order], val[order] = ts, vs
    return t, val


def _alpha(sc: Screen, region: np.ndarray | int, t: np.ndarray) -> np.ndarray:
    """Motor positions [steps] from box-scaled t, clipped into the box."""
    return sc.mid[region] + sc.half[region] * np.minimum(np.maximum(t, -1.0), 1.0)


def screen_one(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    """One goal (N,): (α (P,), region, residual J α + c − g (N,), objective, True)."""
    sc: Screen = pb.data
    r, _, p = pb.J.shape
    u, phi, gap, lower = _bounds(sc, g, r, p)
    win = int(lower.argmin())
    if gap.item(win) == 0.0:  # u lies in its box: its optimum is the lowest bound of all
        alpha = u[win::r].copy()
    else:
        t, e = _exact_one(pb, sc, win, u[win::r])
        best = phi.item(win) + e
        if np.count_nonzero(lower < best) > 1:  # another region may beat it
            value = np.where(gap == 0.0, lower, np.inf)  # exact where known
            value[win] = best
            todo = np.flatnonzero((lower < value.min()) & (value == np.inf))
            solved = {win: t}
            if todo.size:
                tt, ee = _exact(pb, sc, todo, u.reshape(p, r)[:, todo].T)
                value[todo] = phi[todo] + ee
                solved.update(zip(todo.tolist(), tt, strict=True))
            win = int(value.argmin())
            t = solved.get(win)
        alpha = u[win::r].copy() if t is None else _alpha(sc, win, t)
    resid = pb.J[win] @ alpha
    resid += pb.c[win]
    resid -= g
    wr = resid if pb.unit_weights else pb.weights * resid
    return alpha, win, resid, 0.5 * float(resid @ wr), True


def screen_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    """Goals (B, N): the best region and its exact optimum for each."""
    sc: Screen = pb.data
    r, _, p = pb.J.shape
    b = g.shape[0]
    u, phi, gap, lower = _bounds(sc, g, r, p)
    u = u.reshape(b, p, r)
    value = np.where(gap == 0.0, lower, np.inf)  # (B, R): exact where known
    t = np.empty((b, r, p))  # scaled optima, written and read only where solved (few pages)
    rows = np.arange(b)
    step = max(64, _PAIR_SCRATCH // (16 * p * 3**p))
    first = lower.argmin(axis=1)  # round 0: each goal's lowest bound, unless u solves it
    live = rows[value[rows, first] == np.inf]  # goals that may have a region below their best
    pairs = (live, first[live])
    for round_ in range(_ROUNDS + 1):
        for i in range(0, pairs[0].size, step):
            bb, kk = pairs[0][i : i + step], pairs[1][i : i + step]
            t[bb, kk], e = _exact_grouped(pb, sc, kk, u[bb, :, kk])
            value[bb, kk] = phi[bb, kk] + e
        if not live.size or round_ == _ROUNDS:
            break
        lo_l, va_l = lower[live], value[live]  # (L, R)
        best = va_l.min(axis=1)
        if round_ < _ROUNDS - 1:  # the lowest open bound, if below the goal's best
            open_ = np.where(va_l == np.inf, lo_l, np.inf)
            nxt = open_.argmin(axis=1)
            keep = open_[np.arange(live.size), nxt] < best
            live = live[keep]
            pairs = (live, nxt[keep])
        else:  # then every region whose bound is still below the best
            i, k = np.nonzero((lo_l < best[:, None]) & (va_l == np.inf))
            pairs, live = (live[i], k), live[:0]
    region = value.argmin(axis=1)
    alpha = u[rows, :, region]  # (B, P): right where u lies in the winning box
    face = np.flatnonzero(gap[rows, region] > 0.0)  # the others were solved on a face
    alpha[face] = _alpha(sc, region[face], t[face, region[face]])
    return pb.solution(g, alpha, region)


def screen_regions(pb: IKProblem, sc: Screen, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every region's exact optimum for one goal (N,): α (R, P), objective − ½gᵀWg (R,)."""
    r, _, p = pb.J.shape
    u, phi, _, _ = _bounds(sc, g, r, p)
    every = np.arange(r)
    t, e = _exact(pb, sc, every, u.reshape(p, r).T)
    return _alpha(sc, every, t), phi + e
