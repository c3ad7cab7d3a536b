"""Closed-form exact box least squares for two motors (P = 2), vectorised over goals and regions.

With H = JᵀWJ positive definite, the objective over region r splits as

    ½‖W^½(Jα + c − g)‖² = ½gᵀWg + φ_r(g) + ½ (α − u)ᵀ H (α − u),

where u = H⁻¹JᵀW(g − c) is the unconstrained minimiser and ½gᵀWg + φ_r(g) its objective.
If u violates bounds of the box, the optimum lies on the edge of one of the violated bounds
(a convex QP whose optimum kept every violated bound inactive would have u as its optimum).
So for each axis i (j the other one) take the point with α_i = clip(u_i) and the best α_j
along that line, x_j = clip(σ_j, lo_j, hi_j) with σ_j = u_j − (H_ij/H_jj)(α_i − u_i). Both
points are feasible, the one of a violated axis is optimal, and if u is inside the box both
are u. The smaller of their values

    ½ S_i (α_i − u_i)² + ½ H_jj (x_j − σ_j)²,   S_i = H_ii − H_ij²/H_jj > 0,

is therefore the exact box optimum, with no branch. Every quantity before a clip is affine in
the goal, so one matrix product gives them all, already scaled by √(S_i/2) and √(H_jj/2); the
rest is about twenty element-wise operations on (B, 2R) arrays, the same for every goal.

Here g is any parameter on which the linear term depends affinely (f = k − Mg); in IK it is
the goal. :func:`box_qp_2` is the same closed form for one problem given by its entries, written
once for Python floats and numpy arrays alike (Levenberg–Marquardt steps).

numpy and the standard library only; nothing here knows about IK.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

__all__ = ["PlaneTerms", "PlaneWork", "box_qp_2", "plane_terms", "solve_plane"]


@dataclass(frozen=True, eq=False)
class PlaneTerms:
    """Goal-independent terms of the P = 2 closed form, R regions, N shape entries.

    One product z = g @ gain + offset gives, in blocks of R (axis i = 0 then 1, j = 1 − i):

    * p_i = √(S_i/2) u_i (2R), clipped to √(S_i/2)·[lo_i, hi_i] by ``p_lo``, ``p_hi``;
    * m_i = √(H_jj/2) u_j (2R): the line's σ_j, scaled, is m_i − κ_i (clip(p_i) − p_i);
    * Lᵀu/√2 with H = LLᵀ (2R), whose squares sum to ½uᵀHu;
    * ½cᵀWc − gᵀWc per region (R).

    Attributes:
        gain: shape (N, 7R).  offset: shape (7R,).
        p_lo, p_hi: Clip bounds of p [m] (p is u in steps times √(S_i/2) in m/step), shape (2R,).
        kappa: κ_i = √(H_jj/2)·H_ij / (H_jj √(S_i/2)), shape (2R,).
        m_lo, m_hi: Clip bounds of the scaled σ_j, √(H_jj/2)·(lo_j, hi_j), shape (2R,).
        p_unscale, m_unscale: Back to steps: 1/√(S_i/2) and 1/√(H_jj/2), shape (2R,).
        lo, hi: Region bounds [steps], shape (R, 2).
        box: ((lo0, lo1), (hi0, hi1)) per region as Python floats, for the single-goal path.
    """

    gain: np.ndarray
    offset: np.ndarray
    p_lo: np.ndarray
    p_hi: np.ndarray
    kappa: np.ndarray
    m_lo: np.ndarray
    m_hi: np.ndarray
    p_unscale: np.ndarray
    m_unscale: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    box: tuple[tuple[tuple[float, float], tuple[float, float]], ...]
    _local: threading.local = field(default_factory=threading.local, repr=False)

    @cached_property
    def n_regions(self) -> int:
        """Number of regions R."""
        return int(self.lo.shape[0])

    def one_goal_work(self) -> PlaneWork:
        """This thread's scratch for single-goal solves (made on first use)."""
        work = getattr(self._local, "work", None)
        if work is None:
            work = self._local.work = PlaneWork(self.n_regions)
        return work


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
    i, j = np.array([0, 1]), np.array([1, 0])
    s = np.sqrt(0.5 * (diag[:, i] - (h01 * h01)[:, None] / diag[:, j]))  # √(S_i/2), (R, 2)
    t = np.sqrt(0.5 * diag[:, j])  # √(H_jj/2), (R, 2)
    kappa = t * h01[:, None] / (diag[:, j] * s)
    lt = np.swapaxes(np.linalg.cholesky(H), 1, 2) / np.sqrt(2.0)  # Lᵀ/√2, (R, 2, 2)
    gv, ov = lt @ gu, np.einsum("rpq,rq->rp", lt, ou)

    def blocks(per_axis: np.ndarray) -> np.ndarray:  # (R, 2, ...) → axis-major (2R, ...)
        return np.concatenate([per_axis[:, 0], per_axis[:, 1]])

    gains = [blocks(s[:, :, None] * gu), blocks(t[:, :, None] * gu[:, j]), blocks(gv), -wc]
    offsets = [blocks(s * ou), blocks(t * ou[:, j]), blocks(ov), 0.5 * cwc]
    out = PlaneTerms(
        gain=np.ascontiguousarray(np.concatenate(gains).T),
        offset=np.concatenate(offsets),
        p_lo=blocks(s * lo),
        p_hi=blocks(s * hi),
        kappa=blocks(kappa),
        m_lo=blocks(t * lo[:, j]),
        m_hi=blocks(t * hi[:, j]),
        p_unscale=blocks(1.0 / s),
        m_unscale=blocks(1.0 / t),
        lo=np.array(lo, dtype=float),
        hi=np.array(hi, dtype=float),
        box=tuple((tuple(a), tuple(b)) for a, b in zip(lo.tolist(), hi.tolist(), strict=True)),
    )
    for a in vars(out).values():
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    return out


_GEMM_SINGLE = 65536 * 4
"""OpenBLAS runs a matrix product on several threads above m·n·k = 262,144. On a busy machine
waiting for the second thread halved batch throughput, so batches multiply in row blocks
below that size (single-threaded, and as fast per row when the machine is idle)."""


class PlaneWork:
    """Scratch arrays for :func:`solve_plane`, with the named views its steps write through.

    For B goals (``b``) the arrays are (B, ·) and are reused from chunk to chunk, which keeps
    a long batch from allocating (and page-faulting) megabytes per chunk; for one goal
    (``b`` None) they are 1-D, and each thread keeps one set per problem, so a single solve
    allocates nothing but its answer. Never shared between threads.
    """

    def __init__(self, n_regions: int, b: int | None = None, _of: PlaneWork | None = None) -> None:
        r = n_regions
        self.n_regions, self.b = r, b
        lead = () if b is None else (b,)
        if _of is None:
            z = np.empty((*lead, 7 * r))
            pc, d, x, sigma = (np.empty((*lead, 2 * r)) for _ in range(4))
            total, best = np.empty((*lead, r)), np.empty((*lead, r))
        else:  # the first b rows of a larger work
            z, pc, d, x, sigma = (a[:b] for a in (_of.z, _of.pc, _of.d, _of.x, _of.sigma))
            total, best = _of.total[:b], _of.best[:b]
        self.z, self.pc, self.d, self.x, self.sigma = z, pc, d, x, sigma
        self.total, self.best = total, best
        self.p, self.m, self.v = (z[..., k * r : (k + 2) * r] for k in (0, 2, 4))
        self.w = z[..., 6 * r :]
        self.v0, self.v1 = z[..., 4 * r : 5 * r], z[..., 5 * r : 6 * r]
        self.d0, self.d1 = d[..., :r], d[..., r:]

    @staticmethod
    def bytes_per_goal(n_regions: int) -> int:
        """Scratch one goal of a batch takes: z (7R), pc, d, x, sigma (2R each), total, best (R)."""
        return 8 * 17 * n_regions

    def rows(self, b: int) -> PlaneWork:
        """The same scratch for the first b ≤ B goals."""
        return self if b == self.b else PlaneWork(self.n_regions, b, _of=self)


def _values(t: PlaneTerms, g: np.ndarray, work: PlaneWork) -> tuple[np.ndarray, ...]:
    """The closed form's arrays for goals g, shape (B, N) (B ≤ the work's) or (N,) (one goal).

    Returns:
        Views into ``work``: pc, x, each axis's point, scaled (clip(p_i), x_j), shape
        (…, 2R); val, its value ½(α − u)ᵀH(α − u), shape (…, 2R); total, each region's exact
        optimum − ½gᵀWg, shape (…, R).
    """
    o = work if g.ndim == 1 else work.rows(g.shape[0])
    z = o.z
    if g.ndim == 1:
        np.matmul(g, t.gain, out=z)
    else:
        step = max(8, _GEMM_SINGLE // t.gain.size)
        for i in range(0, g.shape[0], step):
            np.matmul(g[i : i + step], t.gain, out=z[i : i + step])
    np.add(z, t.offset, out=z)  # (…, 7R)
    pc, d, x, sigma = o.pc, o.d, o.x, o.sigma
    np.maximum(o.p, t.p_lo, out=pc)
    np.minimum(pc, t.p_hi, out=pc)  # α_i = clip(u_i), scaled
    np.subtract(pc, o.p, out=d)
    np.multiply(t.kappa, d, out=sigma)
    np.subtract(o.m, sigma, out=sigma)  # σ_j, scaled
    np.maximum(sigma, t.m_lo, out=x)
    np.minimum(x, t.m_hi, out=x)  # x_j, scaled
    e = np.subtract(x, sigma, out=sigma)
    val = np.multiply(d, d, out=d)
    np.add(val, np.multiply(e, e, out=e), out=val)  # (…, 2R)
    np.multiply(o.v, o.v, out=o.v)
    total = np.subtract(o.w, o.v0, out=o.total)
    np.subtract(total, o.v1, out=total)  # φ_r = ½cᵀWc − gᵀWc − ½uᵀHu
    np.add(total, np.minimum(o.d0, o.d1, out=o.best), out=total)
    return pc, x, val, total


def solve_plane(
    t: PlaneTerms, g: np.ndarray, work: PlaneWork | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Best region and its exact box minimiser for one goal or a batch.

    Args:
        t: From :func:`plane_terms`.
        g: Goals (weight-masked entries set to 0) [m], shape (N,) or (B, N).
        work: Scratch for at least B goals (None: made here; one goal uses the thread's own).

    Returns:
        alpha [steps], shape (2,) or (B, 2), and the winning region, shape () or (B,).
    """
    r = t.n_regions
    if g.ndim == 1:
        work = t.one_goal_work()
    elif work is None:
        work = PlaneWork(r, g.shape[0])
    pc, x, val, total = _values(t, g, work)
    if g.ndim == 1:
        k = int(total.argmin())
        c = k + r if val.item(k + r) < val.item(k) else k  # the better axis's point
        a_i, a_j = pc.item(c) * t.p_unscale.item(c), x.item(c) * t.m_unscale.item(c)
        a0, a1 = (a_j, a_i) if c >= r else (a_i, a_j)
        (lo0, lo1), (hi0, hi1) = t.box[k]
        return np.array((min(max(a0, lo0), hi0), min(max(a1, lo1), hi1))), k
    region = total.argmin(axis=1)  # (B,)
    rows = np.arange(g.shape[0])
    second = val[rows, region + r] < val[rows, region]  # axis 1's point is the better one
    col = region + r * second
    a_i = pc[rows, col] * t.p_unscale[col]
    a_j = x[rows, col] * t.m_unscale[col]
    alpha = np.stack([np.where(second, a_j, a_i), np.where(second, a_i, a_j)], axis=1)
    return np.minimum(np.maximum(alpha, t.lo[region]), t.hi[region]), region


def _clip_float(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _pick_float(c: bool, a: float, b: float) -> float:
    return a if c else b


def box_qp_2(
    h00,
    h01,
    h11,
    f0,
    f1,
    lo0,
    hi0,
    lo1,
    hi1,
    clip: Callable = _clip_float,
    pick: Callable = _pick_float,
):
    """The exact minimiser of ½xᵀHx + fᵀx on the box [lo0, hi0] × [lo1, hi1], H positive definite.

    Every argument is a Python float (the default ``clip`` and ``pick``) or, with
    ``clip=np.clip`` and ``pick=np.where``, an array of one shape (a stack of problems).

    Returns:
        (x0, x1), floats or arrays.
    """
    det = h00 * h11 - h01 * h01
    u0, u1 = (h01 * f1 - h11 * f0) / det, (h01 * f0 - h00 * f1) / det
    # axis 0 clipped, axis 1 at its best along that line, then clipped; and the mirror case
    a0 = clip(u0, lo0, hi0)
    s1 = u1 - h01 / h11 * (a0 - u0)
    a1 = clip(s1, lo1, hi1)
    b1 = clip(u1, lo1, hi1)
    s0 = u0 - h01 / h00 * (b1 - u1)
    b0 = clip(s0, lo0, hi0)
    va = (det / h11) * (a0 - u0) ** 2 + h11 * (a1 - s1) ** 2
    vb = (det / h00) * (b1 - u1) ** 2 + h00 * (b0 - s0) ** 2
    first = va <= vb
    return pick(first, a0, b0), pick(first, a1, b1)
