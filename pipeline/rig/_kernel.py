"""Compiled shooting kernel: the same rod ODE, RK4 steps and strain jumps as the numpy shooter.

:mod:`pipeline.rig._shooting` integrates all shots of one Newton iteration as one numpy array;
that is clear but pays ~40 small-array numpy calls per ODE evaluation (≈ 0.2 ms), 25 ms per
pass. This module runs the identical arithmetic shot by shot in scalar loops compiled by numba
(``cache=True``: compiled once per machine, then loaded from ``__pycache__``), ≈ 50× faster.
The numpy shooter stays as the readable reference; tests check that both agree to round-off.

Layout of the per-step tables (S steps, P tendons), built by :class:`~pipeline.rig._shooting.Shooter`:
``hs`` (S,) step lengths, ``k6s`` (S, 6) stiffness diagonals, ``masks`` (S, P) tendon presence,
``junction`` (S,) strain jump at the step's first node, ``geo`` (S, 3, 3, P, 3): for the step's
start, middle and end, the tendon offsets r, ṙ and r̈ (body frame).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["shoot"]


@njit(cache=True)
def _solve6(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve a (6, 6) system by Gaussian elimination with partial pivoting (a, b are overwritten)."""
    n = 6
    for k in range(n):
        piv = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                piv = i
        if piv != k:
            for j in range(n):
                a[k, j], a[piv, j] = a[piv, j], a[k, j]
            b[k], b[piv] = b[piv], b[k]
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            f = a[i, k] * inv
            if f != 0.0:
                for j in range(k, n):
                    a[i, j] -= f * a[k, j]
                b[i] -= f * b[k]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= a[i, j] * x[j]
        x[i] = acc / a[i, i]
    return x


@njit(cache=True)
def _system(vu, tau, k6, wstar, r, rd, rdd, mat, load, asum, lens):
    """Tendon terms at strains ``vu`` (6,) for masked tensions ``tau`` (P,).

    Fills mat = K + Σ L_i A_i L_iᵀ (6, 6), load = (n + Σ τ h, m + Σ τ r × h) (6,),
    asum = Σ L_i A_i (û(p_i^b' + ṙ_i) + r̈_i) (6,) and lens = |p_i^b'| (P,).
    """
    for i in range(6):
        for j in range(6):
            mat[i, j] = 0.0
        mat[i, i] = k6[i]
        load[i] = k6[i] * (vu[i] - wstar[i])
        asum[i] = 0.0
    v0, v1, v2, u0, u1, u2 = vu[0], vu[1], vu[2], vu[3], vu[4], vu[5]
    a = np.empty((3, 3))
    ra = np.empty((3, 3))
    rh = np.empty((3, 3))
    for t in range(tau.shape[0]):
        r0, r1, r2 = r[t, 0], r[t, 1], r[t, 2]
        # p_i^b' = v + u × r + ṙ
        p0 = v0 + u1 * r2 - u2 * r1 + rd[t, 0]
        p1 = v1 + u2 * r0 - u0 * r2 + rd[t, 1]
        p2 = v2 + u0 * r1 - u1 * r0 + rd[t, 2]
        nrm = np.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
        lens[t] = nrm
        tt = tau[t]
        if tt == 0.0:
            continue
        h0, h1, h2 = p0 / nrm, p1 / nrm, p2 / nrm
        c = tt / nrm
        # total load: τ h and τ r × h
        load[0] += tt * h0
        load[1] += tt * h1
        load[2] += tt * h2
        load[3] += tt * (r1 * h2 - r2 * h1)
        load[4] += tt * (r2 * h0 - r0 * h2)
        load[5] += tt * (r0 * h1 - r1 * h0)
        hv = (h0, h1, h2)
        for i in range(3):
            for j in range(3):
                a[i, j] = -c * hv[i] * hv[j]
            a[i, i] += c
        rh[0, 0], rh[0, 1], rh[0, 2] = 0.0, -r2, r1
        rh[1, 0], rh[1, 1], rh[1, 2] = r2, 0.0, -r0
        rh[2, 0], rh[2, 1], rh[2, 2] = -r1, r0, 0.0
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += rh[i, k] * a[k, j]
                ra[i, j] = acc
        for i in range(3):
            for j in range(3):
                ar = 0.0
                rar = 0.0
                for k in range(3):
                    ar += a[i, k] * rh[k, j]
                    rar += ra[i, k] * rh[k, j]
                mat[i, j] += a[i, j]
                mat[i, 3 + j] -= ar
                mat[3 + i, j] += ra[i, j]
                mat[3 + i, 3 + j] -= rar
        # w = û (p_i^b' + ṙ) + r̈
        q0, q1, q2 = p0 + rd[t, 0], p1 + rd[t, 1], p2 + rd[t, 2]
        w0 = u1 * q2 - u2 * q1 + rdd[t, 0]
        w1 = u2 * q0 - u0 * q2 + rdd[t, 1]
        w2 = u0 * q1 - u1 * q0 + rdd[t, 2]
        aw0 = a[0, 0] * w0 + a[0, 1] * w1 + a[0, 2] * w2
        aw1 = a[1, 0] * w0 + a[1, 1] * w1 + a[1, 2] * w2
        aw2 = a[2, 0] * w0 + a[2, 1] * w1 + a[2, 2] * w2
        asum[0] += aw0
        asum[1] += aw1
        asum[2] += aw2
        asum[3] += r1 * aw2 - r2 * aw1
        asum[4] += r2 * aw0 - r0 * aw2
        asum[5] += r0 * aw1 - r1 * aw0


@njit(cache=True)
def _rhs(y, tau, k6, mask, wstar, weight, r, rd, rdd, dy, mat, load, asum, lens):
    """dy/ds of one shot's state y = (p, R row-major, v, u, ℓ_1..ℓ_P)."""
    vu = y[12:18]
    _system(vu, tau, k6, wstar, r, rd, rdd, mat, load, asum, lens)
    v0, v1, v2, u0, u1, u2 = vu[0], vu[1], vu[2], vu[3], vu[4], vu[5]
    n0, n1, n2 = k6[0] * (v0 - wstar[0]), k6[1] * (v1 - wstar[1]), k6[2] * (v2 - wstar[2])
    m0, m1, m2 = k6[3] * (u0 - wstar[3]), k6[4] * (u1 - wstar[4]), k6[5] * (u2 - wstar[5])
    # Rᵀ f, R row-major in y[3:12]
    g0 = y[3] * weight[0] + y[6] * weight[1] + y[9] * weight[2]
    g1 = y[4] * weight[0] + y[7] * weight[1] + y[10] * weight[2]
    g2 = y[5] * weight[0] + y[8] * weight[1] + y[11] * weight[2]
    rhs = np.empty(6)
    rhs[0] = -(u1 * n2 - u2 * n1) - g0 - asum[0]
    rhs[1] = -(u2 * n0 - u0 * n2) - g1 - asum[1]
    rhs[2] = -(u0 * n1 - u1 * n0) - g2 - asum[2]
    rhs[3] = -(u1 * m2 - u2 * m1) - (v1 * n2 - v2 * n1) - asum[3]
    rhs[4] = -(u2 * m0 - u0 * m2) - (v2 * n0 - v0 * n2) - asum[4]
    rhs[5] = -(u0 * m1 - u1 * m0) - (v0 * n1 - v1 * n0) - asum[5]
    dvu = _solve6(mat, rhs)
    for i in range(3):
        ri0, ri1, ri2 = y[3 + 3 * i], y[4 + 3 * i], y[5 + 3 * i]
        dy[i] = ri0 * v0 + ri1 * v1 + ri2 * v2
        # (R û)_ij with û = [[0,-u2,u1],[u2,0,-u0],[-u1,u0,0]]
        dy[3 + 3 * i] = ri1 * u2 - ri2 * u1
        dy[4 + 3 * i] = ri2 * u0 - ri0 * u2
        dy[5 + 3 * i] = ri0 * u1 - ri1 * u0
    for i in range(6):
        dy[12 + i] = dvu[i]
    for t in range(lens.shape[0]):
        dy[18 + t] = lens[t] * mask[t]


@njit(cache=True)
def _junction(vu, tau, mask_b, mask_a, k_b, k_a, wstar, r, rd, rdd, mat, load, asum, lens):
    """Strains after a node so that the total load (rod plus tendons) is continuous across it."""
    p = tau.shape[0]
    tb = np.empty(p)
    ta = np.empty(p)
    for t in range(p):
        tb[t] = tau[t] * mask_b[t]
        ta[t] = tau[t] * mask_a[t]
    _system(vu, tb, k_b, wstar, r, rd, rdd, mat, load, asum, lens)
    target = load.copy()
    # rod-only guess: K_a (x - w*) = target - (tendon part at the old strains)
    _system(vu, ta, k_a, wstar, r, rd, rdd, mat, load, asum, lens)
    x = np.empty(6)
    for i in range(6):
        x[i] = wstar[i] + (target[i] - (load[i] - k_a[i] * (vu[i] - wstar[i]))) / k_a[i]
    g = np.empty(6)
    for _ in range(8):
        _system(x, ta, k_a, wstar, r, rd, rdd, mat, load, asum, lens)
        for i in range(6):
            g[i] = load[i] - target[i]
        dx = _solve6(mat, g)
        big = 0.0
        for i in range(6):
            x[i] -= dx[i]
            big = max(big, abs(dx[i]))
        if big < 1e-14:
            break
    return x


@njit(cache=True)
def shoot(
    vu0, tau, p0, rot0, wstar, weight, hs, k6s, masks, junction, geo, traj, tip_load, tip_rot, paths
):
    """Integrate B shots from the base to the tip with fixed-step RK4.

    Args:
        vu0: Base strains (v, u) of every shot, shape (B, 6).
        tau: Tendon tensions [N], shape (B, P).
        p0, rot0: Base position (3,) and row-major frame (9,).
        wstar, weight: Rest strains (6,) and self-weight per length, cube frame (3,).
        hs, k6s, masks, junction, geo: Per-step tables (see the module docstring).
        traj: Output, centreline and row-major frame of shot 0 at every node, shape (S + 1, 12).
        tip_load: Output, total body-frame load at the tip, shape (B, 6).
        tip_rot: Output, row-major tip frame, shape (B, 9).
        paths: Output, tendon path lengths, shape (B, P).
    """
    nb, p = vu0.shape[0], tau.shape[1]
    ns = hs.shape[0]
    dim = 18 + p
    y = np.empty(dim)
    tmp = np.empty(dim)
    ks = np.empty((4, dim))
    mat = np.empty((6, 6))
    load = np.empty(6)
    asum = np.empty(6)
    lens = np.empty(p)
    tm = np.empty(p)
    for b in range(nb):
        y[0:3] = p0
        y[3:12] = rot0
        y[12:18] = vu0[b]
        y[18:] = 0.0
        if b == 0:
            traj[0, :] = y[:12]
        for s in range(ns):
            if junction[s] and s > 0:
                y[12:18] = _junction(
                    y[12:18].copy(),
                    tau[b],
                    masks[s - 1],
                    masks[s],
                    k6s[s - 1],
                    k6s[s],
                    wstar,
                    geo[s, 0, 0],
                    geo[s, 0, 1],
                    geo[s, 0, 2],
                    mat,
                    load,
                    asum,
                    lens,
                )
            for t in range(p):
                tm[t] = tau[b, t] * masks[s, t]
            h = hs[s]
            # RK4 stages: offsets 0, h/2, h/2, h; tendon geometry at start, middle, middle, end
            for q in range(4):
                if q == 0:
                    tmp[:] = y
                else:
                    frac = 1.0 if q == 3 else 0.5
                    for i in range(dim):
                        tmp[i] = y[i] + frac * h * ks[q - 1, i]
                g = geo[s, (q + 1) // 2]
                _rhs(
                    tmp,
                    tm,
                    k6s[s],
                    masks[s],
                    wstar,
                    weight,
                    g[0],
                    g[1],
                    g[2],
                    ks[q],
                    mat,
                    load,
                    asum,
                    lens,
                )
            for i in range(dim):
                y[i] = y[i] + (h / 6.0) * (ks[0, i] + 2.0 * (ks[1, i] + ks[2, i]) + ks[3, i])
            if b == 0:
                traj[s + 1, :] = y[:12]
        for t in range(p):
            tm[t] = tau[b, t] * masks[ns - 1, t]
        g = geo[ns - 1, 2]
        _system(y[12:18].copy(), tm, k6s[ns - 1], wstar, g[0], g[1], g[2], mat, load, asum, lens)
        tip_load[b, :] = load
        tip_rot[b, :] = y[3:12]
        paths[b, :] = y[18:]
