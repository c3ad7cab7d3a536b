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

from pipeline.runtime.kernels import ENUMERATE_MAX_P, faces, solve_box_qp, unconstrained_faces
from pipeline.runtime.kernels.plane import _GEMM_SINGLE  # batches: one OpenBLAS thread
from pipeline.runtime.problem import IKProblem
from pipeline.runtime.result import Solution

__all__ = [
    "FacePolish",
    "Screen",
    "face_polish",
    "screen_terms",
    "screen_one",
    "screen_batch",
    "screen_regions",
]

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
    polish: FacePolish | None = None
    ref: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class FacePolish:
    """Each face's least-squares minimiser as a stable affine map of the goal.

    For region r and face k (free motors F, the others at v_k), α = offset[r, k] +
    gain[r, free_set[k]] @ (g − ref), gain = E_F (W^½J_F)⁺W^½ from the SVD of the weighted
    free columns (zero rows on the fixed motors), offset = v_k on the fixed motors and
    mid_F − gain ((d_r − ref) + J_r (v_k − mid)) on the free ones, d_r = J_r mid_r + c_r the
    shape at the box centre.

    Attributes:
        ref: Reference shape [m], shape (N,): the mean of the regions' centre shapes.
        gain: shape (R, 2^P, P, N) [steps/m], one per set of free motors.
        offset: shape (R, K, P) [steps], K = 3^P faces in the order of
            :func:`~pipeline.runtime.kernels.boxqp.faces`.
        free_set: Face → its set of free motors (bit i set: motor i free), shape (K,).
        lo, hi: Region bounds [steps], shape (R, P).
        tol: 1e-9 of each box's width [steps], shape (R, P).
        needed: Per region, whether its κ(W^½J_r) exceeds :data:`_POLISH_KAPPA`, shape (R,);
            ``needed_at`` the same as a tuple of Python bools (the single-goal path).
    """

    ref: np.ndarray
    gain: np.ndarray
    offset: np.ndarray
    free_set: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    tol: np.ndarray
    needed: np.ndarray
    needed_at: tuple[bool, ...]


_POLISH_KAPPA = 1e3
"""Regions of a weighted Jacobian better conditioned than this are not polished: the screen's
own α is then within about 1e-10 steps (measured: 1e-8 steps at κ 7·10⁴, growing as κ)."""


def face_polish(
    J: np.ndarray, c: np.ndarray, weights: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> FacePolish:
    """The :class:`FacePolish` of regions J (R, N, P), c (R, N), weights (N,), box lo, hi (R, P)."""
    r, n, p = J.shape
    fc = faces(p).astype(np.int64)  # (K, P)
    free = fc == 0
    bits = (free * (1 << np.arange(p))).sum(axis=1)  # (K,)
    mid = 0.5 * (lo + hi)
    d = np.einsum("rnp,rp->rn", J, mid) + c  # (R, N): shape at the centre
    ref = d.mean(axis=0)
    sw = np.sqrt(weights)
    jw = J * sw[:, None]  # (R, N, P)
    gain = np.zeros((r, 1 << p, p, n))
    for m in range(1 << p):
        cols = [i for i in range(p) if m >> i & 1]
        if cols:
            gain[:, m, cols] = np.linalg.pinv(jw[:, :, cols]) * sw  # (R, |F|, N)
    v = np.where(fc < 0, lo[:, None], np.where(fc > 0, hi[:, None], mid[:, None]))  # (R, K, P)
    shift = (d - ref)[:, None] + np.einsum("rnp,rkp->rkn", J, v - mid[:, None])  # (R, K, N)
    g = gain[:, bits]  # (R, K, P, N)
    offset = v - np.einsum("rkpn,rkn->rkp", g, shift)
    sv = np.linalg.svd(jw, compute_uv=False)  # (R, P), descending
    needed = ~(sv[:, -1] * _POLISH_KAPPA > sv[:, 0])
    out = FacePolish(
        ref, gain, offset, bits, lo.copy(), hi.copy(), 1e-9 * (hi - lo), needed,
        tuple(needed.tolist()),
    )  # fmt: skip
    for a in vars(out).values():
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    return out


def _polish(fp: FacePolish, region: np.ndarray, alpha: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The winners' α (B, P) in their regions (B,) solved again on their faces where the
    region is ill-conditioned, for goals (B, N)."""
    rows = np.flatnonzero(fp.needed[region])
    if not rows.size:
        return alpha
    region, g, alpha, whole = region[rows], g[rows], alpha[rows], alpha
    lo, hi, tol = fp.lo[region], fp.hi[region], fp.tol[region]
    code = np.where(alpha <= lo + tol, 1, np.where(alpha >= hi - tol, 2, 0))  # (B, P)
    p = alpha.shape[1]
    k = code @ (3 ** np.arange(p - 1, -1, -1))  # (B,): index in faces(p)
    polished = fp.offset[region, k] + np.einsum(
        "bpn,bn->bp", fp.gain[region, fp.free_set[k]], g - fp.ref
    )
    ok = np.all((polished >= lo - tol) & (polished <= hi + tol), axis=1)
    whole = whole.copy()
    whole[rows] = np.where(ok[:, None], np.minimum(np.maximum(polished, lo), hi), alpha)
    return whole


def _polish_one(fp: FacePolish, r: int, alpha: np.ndarray, g: np.ndarray) -> np.ndarray:
    """:func:`_polish` for one goal: α (P,) in region r, goal (N,)."""
    lo, hi, tol = fp.lo[r], fp.hi[r], fp.tol[r]
    k = 0
    for a, lo_i, hi_i, t in zip(
        alpha.tolist(), lo.tolist(), hi.tolist(), tol.tolist(), strict=True
    ):
        k = 3 * k + (1 if a <= lo_i + t else 2 if a >= hi_i - t else 0)
    polished = fp.gain[r, fp.free_set[k]] @ (g - fp.ref)
    polished += fp.offset[r, k]
    if np.all(polished >= lo - tol) and np.all(polished <= hi + tol):
        return np.minimum(np.maximum(polished, lo), hi)
    return alpha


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
    lsq: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Screen | None:
    """The ``screen`` kernel's terms; None when some H is not safely positive definite.

    ``lsq``: (J (R, N, P), c (R, N), weights (N,)) to polish the winners on their faces
    (:class:`FacePolish`, P ≤ 5); None: no polish (region optima only).
    """
    if not _positive_definite(H):
        return None
    r, p, n = M.shape
    mid, half = 0.5 * (lo + hi), np.where(hi > lo, 0.5 * (hi - lo), 1.0)
    polish, jw, ref = None, None, None
    if lsq is None:  # about α = 0 and g = 0, from H
        hinv = np.linalg.inv(H)
        gu, ou = hinv @ M, -np.einsum("rpq,rq->rp", hinv, k)  # u = ou + gu g: (R, P, N), (R, P)
        lt = np.swapaxes(np.linalg.cholesky(H), 1, 2) / np.sqrt(2.0)  # (R, P, P)
        gv, ov = lt @ gu, np.einsum("rpq,rq->rp", lt, ou)
        gw, ow = -wc, 0.5 * cwc
        hinv_diag = np.diagonal(hinv, axis1=1, axis2=2)
    else:  # about the box centres and the reference shape, from the weighted J's SVD and QR
        J, c, w = lsq
        polish = face_polish(J, c, w, lo, hi)
        ref, sw = polish.ref, np.sqrt(w)
        jw = J * sw[:, None]  # (R, N, P)
        dr = np.einsum("rnp,rp->rn", J, mid) + c - ref  # (R, N): centre shape − ref
        gu = polish.gain[:, (1 << p) - 1]  # (W^½J)⁺W^½, (R, P, N)
        ou = mid - np.einsum("rpn,rn->rp", gu, dr)  # u = ou + gu (g − ref)
        q, upper = np.linalg.qr(jw)  # (R, N, P), (R, P, P)
        gv = np.swapaxes(q, 1, 2) * sw / np.sqrt(2.0)  # Lᵀ(u − mid)/√2 = gv (g − ref − dr)
        ov = -np.einsum("rpn,rn->rp", gv, dr)
        gw, ow = -(dr * w), 0.5 * np.einsum("rn,rn->r", dr * w, dr)
        hinv_diag = np.sum(np.linalg.inv(upper) ** 2, axis=2)  # (H⁻¹)_ii, H⁻¹ = R⁻¹R⁻ᵀ

    def axis_major(a: np.ndarray) -> np.ndarray:  # (R, P, ...) → (P·R, ...), row i·R + r
        return np.swapaxes(a, 0, 1).reshape(p * r, *a.shape[2:])

    gain = np.concatenate([axis_major(gu), axis_major(gv), gw]).T
    offset = np.concatenate([axis_major(ou), axis_major(ov), ow])
    maps = None
    if p <= ENUMERATE_MAX_P:
        fm = unconstrained_faces(H, lo, hi, jw)  # (R, K, 2P, P + 1)
        fm[:, :, :p, p] -= mid[:, None]
        fm[:, :, :p] /= half[:, None, :, None]  # t = (α − mid) / half
        kk = fm.shape[1]
        maps = fm.reshape(r, kk, 2, p, p + 1).transpose(0, 4, 2, 3, 1).reshape(r, p + 1, -1)
    out = Screen(
        np.ascontiguousarray(gain),
        offset,
        axis_major(lo).copy(),
        axis_major(hi).copy(),
        axis_major(0.5 / hinv_diag).copy(),
        np.ascontiguousarray(maps) if maps is not None else None,
        mid,
        half,
        polish if maps is not None else None,
        ref,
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
    if sc.ref is not None:
        g = g - sc.ref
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
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Exact box optima of the regions (C,) from their unconstrained minimisers u (C, P).

    Returns:
        The optimum scaled to its box, t = (α − mid) / half in [−1, 1], shape (C, P), its
        excess over φ, ½(α − u)ᵀH(α − u), shape (C,), and beyond P = 5 whether the
        active-set method converged, shape (C,) (None: face enumeration, always exact).
    """
    if sc.maps is None:
        H = pb.H[regions]
        sol = solve_box_qp(H, -np.einsum("cpq,cq->cp", H, u), pb.lo[regions], pb.hi[regions])
        excess = sol.value + 0.5 * np.einsum("cp,cpq,cq->c", u, H, u)
        return (sol.x - sc.mid[regions]) / sc.half[regions], excess, sol.converged
    c, p = u.shape
    u1 = np.ones((c, 1, p + 1))
    u1[:, 0, :p] = u
    return *_best_face((u1 @ sc.maps[regions])[:, 0], p), None


def _exact_one(pb: IKProblem, sc: Screen, r: int, u: np.ndarray) -> tuple[np.ndarray, float, bool]:
    """:func:`_exact` for one region r and u (P,), in as few numpy calls as it takes (the
    single-goal path): t (P,), the excess and whether the solve converged."""
    if sc.maps is None:
        t, e, ok = _exact(pb, sc, np.array([r]), u[None])
        return t[0], e.item(0), bool(ok[0])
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
    return y[best : p * k : k], val.item(best), True


def _exact_grouped(
    pb: IKProblem, sc: Screen, regions: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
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
    return t, val, None


def _alpha(sc: Screen, region: np.ndarray | int, t: np.ndarray) -> np.ndarray:
    """Motor positions [steps] from box-scaled t, clipped into the box."""
    return sc.mid[region] + sc.half[region] * np.minimum(np.maximum(t, -1.0), 1.0)


def screen_one(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    """One goal (N,): (α (P,), region, residual J α + c − g (N,), objective, converged: False
    only where the active-set method beyond P = 5 stopped at its iteration limit)."""
    sc: Screen = pb.data
    r, _, p = pb.J.shape
    u, phi, gap, lower = _bounds(sc, g, r, p)
    win, ok = int(lower.argmin()), True
    if gap.item(win) == 0.0:  # u lies in its box: its optimum is the lowest bound of all
        alpha = u[win::r].copy()
    else:
        t, e, ok = _exact_one(pb, sc, win, u[win::r])
        best = phi.item(win) + e
        if np.count_nonzero(lower < best) > 1:  # another region may beat it
            value = np.where(gap == 0.0, lower, np.inf)  # exact where known
            value[win] = best
            todo = np.flatnonzero((lower < value.min()) & (value == np.inf))
            solved = {win: t}
            if todo.size:
                tt, ee, oks = _exact(pb, sc, todo, u.reshape(p, r)[:, todo].T)
                value[todo] = phi[todo] + ee
                ok = ok and (oks is None or bool(oks.all()))
                solved.update(zip(todo.tolist(), tt, strict=True))
            win = int(value.argmin())
            t = solved.get(win)
        alpha = u[win::r].copy() if t is None else _alpha(sc, win, t)
    if sc.polish is not None and sc.polish.needed_at[win]:
        alpha = _polish_one(sc.polish, win, alpha, g)
    resid = pb.J[win] @ alpha
    resid += pb.c[win]
    resid -= g
    wr = resid if pb.unit_weights else pb.weights * resid
    return alpha, win, resid, 0.5 * float(resid @ wr), ok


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
    converged = np.ones(b, dtype=bool)  # False where an active-set solve hit its limit (P > 5)
    step = max(64, _PAIR_SCRATCH // (16 * p * 3**p))
    first = lower.argmin(axis=1)  # round 0: each goal's lowest bound, unless u solves it
    live = rows[value[rows, first] == np.inf]  # goals that may have a region below their best
    pairs = (live, first[live])
    for round_ in range(_ROUNDS + 1):
        for i in range(0, pairs[0].size, step):
            bb, kk = pairs[0][i : i + step], pairs[1][i : i + step]
            t[bb, kk], e, oks = _exact_grouped(pb, sc, kk, u[bb, :, kk])
            value[bb, kk] = phi[bb, kk] + e
            if oks is not None:
                converged[bb[~oks]] = False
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
    if sc.polish is not None:
        alpha = _polish(sc.polish, region, alpha, g)
    return pb.solution(g, alpha, region, converged)


def screen_regions(pb: IKProblem, sc: Screen, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every region's exact optimum for one goal (N,): α (R, P), objective − ½gᵀWg (R,)."""
    r, _, p = pb.J.shape
    u, phi, _, _ = _bounds(sc, g, r, p)
    every = np.arange(r)
    t, e, _ = _exact(pb, sc, every, u.reshape(p, r).T)
    if sc.ref is not None:  # φ is then relative to ½(g − ref)ᵀW(g − ref)
        gr = g - sc.ref
        phi = phi + 0.5 * float(gr @ (pb.weights * gr)) - 0.5 * float(g @ (pb.weights * g))
    return _alpha(sc, every, t), phi + e
