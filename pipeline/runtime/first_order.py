"""The exact first-order IK solvers: one adapter per kernel, vectorised over regions and goals.

Each adapter turns an :class:`~pipeline.runtime.problem.IKProblem` and goals into kernel calls
(:mod:`pipeline.runtime.kernels`); :mod:`pipeline.runtime.dispatch` picks one per problem.

* ``plane`` (P = 2, every H positive definite): the branch-free closed form of
  :mod:`~pipeline.runtime.kernels.plane`, in chunks of up to 1024 goals (fewer with many
  regions, to keep the scratch under 8 MB) that reuse one set of scratch arrays.
* ``screen`` (any P, every H positive definite): bound, then solve only the regions that can
  win. One product of the goal with a (N, R(2P+2)) matrix gives every region's unconstrained
  minimiser u_r, its objective φ_r, and so the lower bound

      φ_r + max_i ½ S_i dist(u_ri, [lo_ri, hi_ri])²,   S_i = 1 / (H_r⁻¹)_ii,

  the exact minimum over the slab lo_i ≤ α_i ≤ hi_i, which contains the box. A region whose
  u_r lies in its box is solved by it (the bound is its optimum); every other region whose
  bound is below the best such optimum is solved exactly by face enumeration in u
  (:func:`~pipeline.runtime.kernels.boxqp.unconstrained_faces`: P numbers per face, no product
  with the goal). Regions whose bound exceeds the best are skipped: pruning is exact.
* ``faces`` (P ≤ 5, some H singular, e.g. a tip goal with fewer coordinates than motors):
  every face's candidate as an affine map of the goal, α = a_rk + G_rk g, one product and an
  argmin over all R·K candidates.
* ``active_set`` (P > 5, some H singular): every region by the polytope active-set kernel.

Polytope regions (k-means cells) are solved exactly by branch and bound
(:func:`solve_polytope_regions`): the box kernel solves each cell's bounding box, which bounds
the cell's objective from below; cells are then solved exactly by the polytope kernel in order
of that bound until it exceeds the best found.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from pipeline.runtime.kernels import (
    ENUMERATE_MAX_P,
    PlaneTerms,
    PlaneWork,
    box_qp_2,
    face_operators,
    plane_terms,
    solve_box_qp,
    solve_plane,
    solve_polytope_qp,
    unconstrained_faces,
)
from pipeline.runtime.problem import IKProblem
from pipeline.runtime.result import Solution

__all__ = [
    "Screen",
    "Faces",
    "screen_terms",
    "face_terms",
    "first_order_start",
    "plane_data",
    "region_optima",
    "solve_polytope_regions",
    "SOLVERS",
]

_CHUNK = 128
"""Goals per chunk in enumerated and screened batch solves, so candidates stay in cache."""

_PAIRS = 8192

_SCREEN_CHUNK = 1024
"""Goals per chunk in screened batch solves: regions' pairs are solved one region at a time,
so long chunks amortise the per-region calls."""
"""Most (goal, region) pairs solved exactly at once by the screen (bounds the scratch)."""

_PLANE_CHUNK = 1024
"""Most goals per chunk in P = 2 closed-form batch solves, large enough that numpy's per-call
cost is small beside the arithmetic (about 6 MB of scratch for R = 46)."""

_PLANE_SCRATCH = 8 * 2**20
"""Bound on that scratch [bytes]: with many regions the chunks get shorter."""


@dataclass(frozen=True, eq=False)
class Screen:
    """Goal-independent terms of the ``screen`` kernel, R regions of P motors, N entries.

    Attributes:
        gain: shape (N, R(2P+2)); ``g @ gain + offset`` stacks (u_r, 1) (R(P+1)), Lᵀu_r/√2
            (RP, H = LLᵀ) and ½cᵀWc − gᵀWc (R), so φ_r = last − ‖Lᵀu_r/√2‖² (the common ½gᵀWg
            left out); the constant 1 after each u_r feeds the face maps.
        offset: shape (R(2P+2),).
        lo, hi: Region bounds [steps], each region's P followed by 1 (the constant, never
            clipped), flattened, shape (R(P+1),).
        half_s: ½ S_i = ½ / (H_r⁻¹)_ii, each region's P followed by 0, shape (R(P+1),).
        maps: Face maps of :func:`~pipeline.runtime.kernels.boxqp.unconstrained_faces`, laid
            out as (R, P + 1, 2·K·P) so that (u, 1) @ maps[r] gives every face's minimiser
            scaled to the box, t = (α − mid) / half (K·P), then its excess (K·P); None for
            P > 5 (regions then go to :func:`solve_box_qp`).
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


@dataclass(frozen=True, eq=False)
class Faces:
    """Every face's candidate as an affine map of the goal (the ``faces`` kernel).

    Attributes:
        a: Offsets, shape (R, K, P).
        G: Gains on the goal, shape (R, K, P, N): face k's minimiser is a_rk + G_rk g.
    """

    a: np.ndarray
    G: np.ndarray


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
    g1 = np.concatenate([gu, np.zeros((r, 1, n))], axis=1)  # (u, 1) per region: (R, P + 1, N)
    o1 = np.concatenate([ou, np.ones((r, 1))], axis=1)
    gain = np.concatenate([g1.reshape(-1, n), gv.reshape(r * p, n), -wc]).T
    offset = np.concatenate([o1.ravel(), ov.ravel(), 0.5 * cwc])
    one = np.ones((r, 1))
    half_s = 0.5 / np.diagonal(hinv, axis1=1, axis2=2)
    half = np.where(hi > lo, 0.5 * (hi - lo), 1.0)
    maps = None
    if p <= ENUMERATE_MAX_P:  # (R, P + 1, 2·K·P): (u, 1) @ maps[r] gives every face
        faces = unconstrained_faces(H, lo, hi)  # (R, K, 2P, P + 1)
        scaled = faces[:, :, :p].copy()
        scaled[..., p] -= 0.5 * (lo + hi)[:, None]
        scaled /= half[:, None, :, None]  # t = (α − mid) / half
        both = np.stack([scaled, faces[:, :, p:]], axis=1)  # (R, 2, K, P, P + 1)
        maps = np.ascontiguousarray(np.moveaxis(both, 4, 1)).reshape(r, p + 1, -1)
    out = Screen(
        np.ascontiguousarray(gain),
        offset,
        np.concatenate([lo, one], axis=1).ravel(),
        np.concatenate([hi, one], axis=1).ravel(),
        np.concatenate([half_s, 0 * one], axis=1).ravel(),
        maps,
        0.5 * (lo + hi),
        half,
    )
    for a in vars(out).values():
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    return out


def face_terms(
    H: np.ndarray, M: np.ndarray, k: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> Faces:
    """Each face's minimiser as an affine map of the goal: α = a + G g (f = k − M g)."""
    X, v = face_operators(H, lo, hi)  # (R, K, P, P), (R, K, P)
    a = v - np.einsum("rkpq,rkq->rkp", X, k[:, None] + np.einsum("rpq,rkq->rkp", H, v))
    out = Faces(np.ascontiguousarray(a), np.ascontiguousarray(X @ M[:, None]))
    for arr in (out.a, out.G):
        arr.setflags(write=False)
    return out


def plane_data(*terms: np.ndarray) -> tuple[PlaneTerms, Screen] | None:
    """The ``plane`` kernel's data (its closed form, and the screen for region optima)."""
    plane = plane_terms(*terms)
    return None if plane is None else (plane, screen_terms(*terms))


# --- the screen -------------------------------------------------------------------------


def _bounds(
    sc: Screen, g: np.ndarray, r: int, p: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(u, 1) (…, R, P + 1), φ (…, R), lower bound (…, R) and "u in its box" (…, R), goals (…, N)."""
    z = g @ sc.gain
    z += sc.offset
    rq, rp = r * (p + 1), r * p
    u1 = z[..., :rq]
    d = np.maximum(u1, sc.lo)
    np.minimum(d, sc.hi, out=d)
    d -= u1
    d *= d
    d *= sc.half_s
    lead = g.shape[:-1]
    gap = d.reshape(*lead, r, p + 1).max(axis=-1)
    v = z[..., rq : rq + rp]
    v *= v
    phi = z[..., rq + rp :] - v.reshape(*lead, r, p).sum(axis=-1)
    return u1.reshape(*lead, r, p + 1), phi, phi + gap, gap == 0.0


def _exact(
    pb: IKProblem, sc: Screen, regions: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact box optima of the given regions (C,) from their unconstrained minimisers u, given
    as (u, 1), shape (C, P + 1).

    Returns:
        The optimum scaled to its box, t = (α − mid) / half in [−1, 1], shape (C, P), and its
        excess over φ, ½(α − u)ᵀH(α − u), shape (C,).
    """
    c, p = u.shape[0], u.shape[1] - 1
    if sc.maps is None:
        u = u[:, :p]
        H = pb.H[regions]
        sol = solve_box_qp(H, -np.einsum("cpq,cq->cp", H, u), pb.lo[regions], pb.hi[regions])
        excess = sol.value + 0.5 * np.einsum("cp,cpq,cq->c", u, H, u)
        return (sol.x - sc.mid[regions]) / sc.half[regions], excess
    y = (u[:, None] @ sc.maps[regions]).reshape(c, 2, -1, p)  # (C, 2, K, P): scaled α, excess
    val = np.einsum("ckp,ckp->ck", y[:, 1], y[:, 1])
    val[np.abs(y[:, 0]).max(axis=2) > _FEASIBLE] = np.inf
    best = val.argmin(axis=1)
    rows = np.arange(c)
    return y[rows, 0, best], val[rows, best]


def _exact_grouped(
    pb: IKProblem, sc: Screen, regions: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_exact` for many (region, u) pairs of a batch: one product per region, so the
    face maps are read in place instead of gathered for every pair."""
    if sc.maps is None:
        return _exact(pb, sc, regions, u)
    c, p = u.shape[0], u.shape[1] - 1
    t, val = np.empty((c, p)), np.empty(c)
    order = np.argsort(regions, kind="stable")
    for idx in np.split(order, np.flatnonzero(np.diff(regions[order])) + 1):
        y = (u[idx] @ sc.maps[regions[idx[0]]]).reshape(idx.size, 2, -1, p)
        v = np.einsum("ckp,ckp->ck", y[:, 1], y[:, 1])
        v[np.abs(y[:, 0]).max(axis=2) > _FEASIBLE] = np.inf
        best = v.argmin(axis=1)
        rows = np.arange(idx.size)
        t[idx], val[idx] = y[rows, 0, best], v[rows, best]
    return t, val


_FEASIBLE = 1.0 + 1e-9
"""A face's minimiser counts as inside its box within 1e-9 of the half-width."""


def _alpha(sc: Screen, region: np.ndarray | int, t: np.ndarray) -> np.ndarray:
    """Motor positions [steps] from box-scaled t, clipped into the box."""
    return sc.mid[region] + sc.half[region] * np.minimum(np.maximum(t, -1.0), 1.0)


def _screen_one(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    sc = pb.data
    r, _, p = pb.J.shape
    u, phi, lower, inside = _bounds(sc, g, r, p)
    value = np.where(inside, lower, np.inf)  # exact where u lies in its box
    t = np.empty((r, p))
    todo = np.argsort(lower)[:p]  # the likeliest regions first, for a good bound
    todo = todo[~inside[todo]]
    if todo.size:
        t[todo], e = _exact(pb, sc, todo, u[todo])
        value[todo] = phi[todo] + e
    todo = np.flatnonzero((lower < value.min()) & (value == np.inf))
    if todo.size:
        t[todo], e = _exact(pb, sc, todo, u[todo])
        value[todo] = phi[todo] + e
    win = int(value.argmin())
    alpha = u[win, :p] if inside[win] else _alpha(sc, win, t[win])
    resid = pb.J[win] @ alpha
    resid += pb.c[win]
    resid -= g
    wr = resid if pb.unit_weights else pb.weights * resid
    return alpha, win, resid, 0.5 * float(resid @ wr), True


def _screen_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    sc = pb.data
    r, _, p = pb.J.shape
    b = g.shape[0]
    u, phi, lower, inside = _bounds(sc, g, r, p)
    value = np.where(inside, lower, np.inf)  # (B, R): exact where known
    t = np.zeros((b, r, p))
    k = min(r, p)
    first = np.argpartition(lower, k - 1, axis=1)[:, :k] if k < r else np.tile(np.arange(r), (b, 1))
    rows = np.repeat(np.arange(b), k)
    for pairs in ((rows, first.ravel()), None):
        if pairs is None:
            pairs = np.nonzero((lower < value.min(axis=1)[:, None]) & (value == np.inf))
        else:
            keep = value[pairs] == np.inf
            pairs = (pairs[0][keep], pairs[1][keep])
        for i in range(0, pairs[0].size, _PAIRS):
            bb, kk = pairs[0][i : i + _PAIRS], pairs[1][i : i + _PAIRS]
            t[bb, kk], e = _exact_grouped(pb, sc, kk, u[bb, kk])
            value[bb, kk] = phi[bb, kk] + e
    region = value.argmin(axis=1)
    rows = np.arange(b)
    held = inside[rows, region]
    alpha = np.where(held[:, None], u[rows, region, :p], _alpha(sc, region, t[rows, region]))
    return _finish(pb, g, alpha, region)


# --- the other kernels -------------------------------------------------------------------


def _finish(pb: IKProblem, g: np.ndarray, a: np.ndarray, region: np.ndarray) -> Solution:
    """The exact objective and residual at the chosen α, from the model itself."""
    resid, obj = pb.objective(region, a, g)
    return Solution(a, region, resid, obj, np.ones(g.shape[0], dtype=bool))


def _plane_batch(pb: IKProblem, g: np.ndarray, work: PlaneWork | None = None) -> Solution:
    a, region = solve_plane(pb.data[0], g, work)
    return _finish(pb, g, a, region)


def _plane_one(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    a, r = solve_plane(pb.data[0], g)
    resid = pb.J[r] @ a
    resid += pb.c[r]
    resid -= g
    return (
        a,
        r,
        resid,
        0.5 * float(resid @ (resid if pb.unit_weights else pb.weights * resid)),
        True,
    )


def _face_candidates(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each region's best face candidate: alpha (B, R, P) and objective − ½gᵀWg (B, R)."""
    fc: Faces = pb.data
    alpha = fc.a + np.einsum("rkpn,bn->brkp", fc.G, g)  # (B, R, K, P)
    tol = 1e-9 * (pb.hi - pb.lo)[:, None, :]  # (R, 1, P)
    feasible = np.all(
        (alpha >= pb.lo[:, None, :] - tol) & (alpha <= pb.hi[:, None, :] + tol), axis=-1
    )
    f = pb.k - np.einsum("rpn,bn->brp", pb.M, g)  # (B, R, P)
    # ½ αᵀHα + fᵀα + ½ cᵀWc − gᵀWc (the common ½ gᵀWg is left out)
    ha = np.einsum("rpq,brkq->brkp", pb.H, alpha)
    val = np.einsum("brkp,brkp->brk", alpha, 0.5 * ha + f[:, :, None, :])
    val += (0.5 * pb.cwc - g @ pb.wc.T)[:, :, None]
    val = np.where(feasible, val, np.inf)  # (B, R, K)
    k = np.argmin(val, axis=2)  # (B, R)
    best = np.take_along_axis(alpha, k[:, :, None, None], axis=2)[:, :, 0]  # (B, R, P)
    return np.clip(best, pb.lo, pb.hi), np.take_along_axis(val, k[:, :, None], axis=2)[:, :, 0]


def _faces_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    alpha, val = _face_candidates(pb, g)
    region = np.argmin(val, axis=1)
    return _finish(pb, g, alpha[np.arange(g.shape[0]), region], region)


def _active_set_regions(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sol = solve_box_qp(pb.H, pb.k - pb.M @ g, pb.lo, pb.hi)
    return sol.x, sol.value + 0.5 * pb.cwc - pb.wc @ g


def _active_set_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    parts = [_active_set_regions(pb, goal) for goal in g]
    region = np.array([int(np.argmin(v)) for _, v in parts], dtype=np.int64)
    alpha = np.array([x[k] for (x, _), k in zip(parts, region, strict=True)])
    return _finish(pb, g, alpha, region)


def first_order_start(pb: IKProblem, region: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Each goal's first-order optimum inside its own region: α [steps], shape (B, P).

    Args:
        pb: The problem (for a higher-order model: its linearisation).
        region: A region per goal, shape (B,).
        goals: Goal shapes [m], shape (B, N), zero where the weight is zero.
    """
    H, lo, hi = pb.H[region], pb.lo[region], pb.hi[region]
    f = pb.k[region] - np.einsum("bpn,bn->bp", pb.M[region], goals)
    if pb.kernel == "plane" and goals.shape[0] == 1:  # P = 2, positive definite: floats
        h = H[0].tolist()
        x = box_qp_2(
            h[0][0], h[0][1], h[1][1], *f[0].tolist(), lo[0, 0], hi[0, 0], lo[0, 1], hi[0, 1]
        )
        return np.array([x])
    if pb.kernel == "plane":
        x = box_qp_2(
            H[:, 0, 0], H[:, 0, 1], H[:, 1, 1], f[:, 0], f[:, 1], lo[:, 0], hi[:, 0], lo[:, 1],
            hi[:, 1], clip=np.clip, pick=np.where,
        )  # fmt: skip
        return np.stack(x, axis=1)
    return solve_box_qp(H, f, lo, hi).x


def region_optima(pb: IKProblem, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every region's own exact optimum for one goal (no winner taken).

    Args:
        pb: The problem.
        goal: Goal shape [m], shape (N,), zero where the weight is zero.

    Returns:
        alpha per region [steps], shape (R, P), and objective per region [m²], shape (R,).
    """
    g = np.asarray(goal, dtype=float)
    r, _, p = pb.J.shape
    sc = pb.data[1] if pb.kernel == "plane" else pb.data
    if isinstance(sc, Screen):
        u, phi, _, _ = _bounds(sc, g, r, p)
        every = np.arange(r)
        t, e = _exact(pb, sc, every, u)
        x, val = _alpha(sc, every, t), phi + e
    elif pb.kernel == "faces":
        xb, vb = _face_candidates(pb, g[None])
        x, val = xb[0], vb[0]
    else:
        x, val = _active_set_regions(pb, g)
    return x, val + 0.5 * float(g @ (pb.weights * g))


def _box_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    """Any box kernel on a batch, in chunks."""
    b = g.shape[0]
    if pb.kernel == "plane":
        r = pb.J.shape[0]
        chunk = max(64, min(_PLANE_CHUNK, _PLANE_SCRATCH // PlaneWork.bytes_per_goal(r)))
        one = partial(_plane_batch, work=PlaneWork(r, min(b, chunk)))
    else:
        one, chunk = _BATCH[pb.kernel], (_SCREEN_CHUNK if pb.kernel == "screen" else _CHUNK)
    if b <= chunk:
        return one(pb, g)
    parts = [one(pb, g[i : i + chunk]) for i in range(0, b, chunk)]
    return Solution(*(np.concatenate(f) for f in zip(*(s.fields() for s in parts), strict=True)))


_BATCH = {"screen": _screen_batch, "faces": _faces_batch, "active_set": _active_set_batch}


def _box_one(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    s = _box_batch(pb, g[None])
    return s.alpha[0], int(s.region[0]), s.residual[0], float(s.objective[0]), bool(s.converged[0])


# --- polytope regions --------------------------------------------------------------------


def solve_polytope_regions(
    pb: IKProblem, goal: np.ndarray
) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    """First-order IK over polytope regions for one goal, exact by branch and bound.

    Args:
        pb: A problem with ``polytope`` set (its box kernel solves the bounding boxes).
        goal: Goal shape [m], shape (N,), zero where the weight is zero.

    Returns:
        (α (P,), region, residual (N,), objective, converged).
    """
    A, b, interior = pb.polytope
    r, n, p = pb.J.shape
    g = np.asarray(goal, dtype=float)
    _, lower = region_optima(pb, g)  # (R,): each cell's bounding box bounds it below
    best, best_r, best_x, ok = np.inf, -1, np.full(p, np.nan), True
    for k in np.argsort(lower, kind="stable"):
        if lower[k] >= best:
            break
        sol = solve_polytope_qp(pb.H[k], pb.k[k] - pb.M[k] @ g, A[k], b[k], x0=interior[k])
        ok &= sol.converged
        e = pb.J[k] @ sol.x + pb.c[k] - g
        obj = 0.5 * float(e @ (pb.weights * e))
        if obj < best:
            best, best_r, best_x = obj, int(k), sol.x
    resid = pb.J[best_r] @ best_x + pb.c[best_r] - g
    return best_x, best_r, resid, best, ok


def _polytope_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    return Solution.stack([solve_polytope_regions(pb, goal) for goal in g])


SOLVERS = {
    "plane": (_plane_one, _box_batch),
    "screen": (_screen_one, _box_batch),
    "faces": (_box_one, _box_batch),
    "active_set": (_box_one, _box_batch),
    "polytope": (solve_polytope_regions, _polytope_batch),
}
"""Kernel name → (one goal (N,) → (α, region, residual, objective, converged), goals (B, N) →
:class:`~pipeline.runtime.result.Solution`)."""
