"""Compiled kernels of the fusion stage (docs/method.md §4): pair scores and pair fusion.

The same arithmetic as the numpy functions of :mod:`fuzzyseg_cli.fusion`
(``_candidates`` + ``_match_scores`` and ``_fuse_pairs``), operation by operation and in
the same order, so the results are equal to the last bit (tests/test_fusion_kernels.py
checks it on random inputs). The only transcendental functions here are ``sin`` and
``cos``, which numba takes from the same libm as numpy's float64 loops; ``arctan`` (eq. 4,
``theta_from_rho``) stays in numpy because the two differ in the last bit. A local map
holds a few tens of segments, so numpy's per-call overhead dominated the stage; these
loops visit each pair once.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .geometry import wrap

_wrap = njit(cache=True, inline="always")(wrap)  # geometry.wrap, compiled
_EPS = 1e-12  # fuzzy._EPS
_LASER = 0  # records.Sensor.LASER


@njit(cache=True, inline="always")
def _mu(a: float, b: float, c: float, d: float, x: float) -> float:
    # fuzzy._mu
    if x < a or x > d:
        return 0.0
    if x < b:
        return (x - a) / (b - a)
    if x > c:
        return (d - x) / (d - c)
    return 1.0


@njit(cache=True)
def _intersection_area(x: np.ndarray, y: np.ndarray, pts: np.ndarray) -> float:
    # one row of fuzzy._intersection_areas; ``pts`` (8,) scratch
    for j in range(4):
        pts[j] = x[j]
        pts[4 + j] = y[j]
    pts.sort()
    total = 0.0
    for j in range(7):
        lo, hi = pts[j], pts[j + 1]
        w = hi - lo
        if w <= 0.0:
            continue
        q1, q3 = lo + 0.25 * w, lo + 0.75 * w
        f1 = _mu(x[0], x[1], x[2], x[3], q1)
        f3 = _mu(x[0], x[1], x[2], x[3], q3)
        g1 = _mu(y[0], y[1], y[2], y[3], q1)
        g3 = _mu(y[0], y[1], y[2], y[3], q3)
        f_lo, f_hi = 1.5 * f1 - 0.5 * f3, 1.5 * f3 - 0.5 * f1
        g_lo, g_hi = 1.5 * g1 - 0.5 * g3, 1.5 * g3 - 0.5 * g1
        d_lo, d_hi = f_lo - g_lo, f_hi - g_hi
        m_lo, m_hi = min(f_lo, g_lo), min(f_hi, g_hi)
        if d_lo * d_hi < 0.0:
            t = d_lo / (d_lo - d_hi)
            v = f_lo + t * (f_hi - f_lo)
            area = 0.5 * (m_lo + v) * t * w + 0.5 * (v + m_hi) * (1.0 - t) * w
        else:
            area = 0.5 * (m_lo + m_hi) * w
        if area > 0.0:
            total += area
    return total


@njit(cache=True)
def _matching_degree(x: np.ndarray, y: np.ndarray, pts: np.ndarray) -> float:
    # fuzzy.matching_degree of one pair (eq. 10)
    ax = 0.5 * ((x[3] - x[0]) + (x[2] - x[1]))
    ay = 0.5 * ((y[3] - y[0]) + (y[2] - y[1]))
    ax = ax if ax > _EPS else _EPS
    ay = ay if ay > _EPS else _EPS
    m = _intersection_area(x, y, pts) * (ax + ay) / (2.0 * ax * ay)
    if m < 0.0:
        return 0.0
    if m > 1.0:
        return 1.0
    return m


@njit(cache=True)
def _geometry(rho: np.ndarray, theta: np.ndarray, start: np.ndarray, end: np.ndarray,
              k: np.ndarray, source: np.ndarray, i: int, j: int, laser_dominates: bool,
              out: np.ndarray) -> None:
    """fusion._pair_geometry of the pair (i, j) into ``out`` (10,): theta2, phi, w1,
    origin x, origin y, off1, off2, sep, gap, and the overlap's ``lo``."""
    th1 = theta[i]
    r1, r2 = rho[i], rho[j]
    d = _wrap(theta[j] - th1)
    if abs(d) > 0.5 * np.pi:
        d = _wrap(d + np.pi)
        r2 = -r2
    theta2 = th1 + d
    k1, k2 = float(k[i]), float(k[j])
    s = k1 + k2
    w1 = k1 / (s if s > 1e-12 else 1e-12)
    if laser_dominates:
        li, lj = source[i] == _LASER, source[j] == _LASER
        if li and not lj:
            w1 = 1.0
        elif lj and not li:
            w1 = 0.0
    phi = th1 + (1.0 - w1) * d
    cos_phi, sin_phi = math.cos(phi), math.sin(phi)
    ux, uy = -sin_phi, cos_phi
    a1 = start[i, 0] * ux + start[i, 1] * uy
    b1 = end[i, 0] * ux + end[i, 1] * uy
    a2 = start[j, 0] * ux + start[j, 1] * uy
    b2 = end[j, 0] * ux + end[j, 1] * uy
    lo = max(min(a1, b1), min(a2, b2))
    hi = min(max(a1, b1), max(a2, b2))
    sc = 0.5 * (lo + hi)
    mx = 0.25 * (start[i, 0] + end[i, 0] + start[j, 0] + end[j, 0])
    my = 0.25 * (start[i, 1] + end[i, 1] + start[j, 1] + end[j, 1])
    along = sc - (mx * ux + my * uy)
    ox = mx + along * ux
    oy = my + along * uy
    base1 = r1 - (ox * math.cos(th1) + oy * math.sin(th1))
    slope1, scale1 = math.sin(th1 - phi), math.cos(th1 - phi)
    base2 = r2 - (ox * math.cos(theta2) + oy * math.sin(theta2))
    slope2, scale2 = math.sin(theta2 - phi), math.cos(theta2 - phi)
    off1 = (base1 - 0.0 * slope1) / scale1
    off2 = (base2 - 0.0 * slope2) / scale2
    half = 0.5 * abs(hi - lo)
    e_hi = abs((base1 - half * slope1) / scale1 - (base2 - half * slope2) / scale2)
    e_lo = abs((base1 - (-half) * slope1) / scale1 - (base2 - (-half) * slope2) / scale2)
    sep = e_hi if e_hi > e_lo else e_lo
    out[0] = theta2
    out[1] = phi
    out[2] = w1
    out[3] = ox
    out[4] = oy
    out[5] = off1
    out[6] = off2
    out[7] = sep
    out[8] = lo - hi


@njit(cache=True)
def scored_pairs(rho: np.ndarray, theta: np.ndarray, t_rho: np.ndarray, t_theta: np.ndarray,
                 start: np.ndarray, end: np.ndarray, k: np.ndarray, source: np.ndarray,
                 active: np.ndarray, use_active: bool, max_angle: float, gap: float,
                 eps_theta: float, eps_rho: float, laser_dominates: bool
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Collinear pairs ``i < j`` (P, 2) in ``np.triu_indices`` order and their scores
    ``M_θ · M_ρ`` (P,): fusion._scored_pairs. ``max_angle`` [rad] (``np.radians`` of the
    config's degrees), ``gap`` [m]."""
    n = rho.shape[0]
    cap = 16
    pairs = np.empty((cap, 2), dtype=np.int64)
    scores = np.empty(cap)
    m = 0
    g = np.empty(10)
    x = np.empty(4)
    y = np.empty(4)
    pts = np.empty(8)
    for i in range(n):
        for j in range(i + 1, n):
            if use_active and not (active[i] or active[j]):
                continue
            d = abs(_wrap(theta[j] - theta[i]))
            d = min(d, np.pi - d)
            reach = t_theta[i, 3] + t_theta[j, 3]
            reach = reach if reach < max_angle else max_angle
            if not d < reach:
                continue
            slack = gap + t_rho[i, 3] + t_rho[j, 3]
            near = True
            for c in range(2):
                lo1, hi1 = min(start[i, c], end[i, c]), max(start[i, c], end[i, c])
                lo2, hi2 = min(start[j, c], end[j, c]), max(start[j, c], end[j, c])
                if not (lo1 <= hi2 + slack and lo2 <= hi1 + slack):
                    near = False
            if not near:
                continue
            _geometry(rho, theta, start, end, k, source, i, j, laser_dominates, g)
            # fuzzy.angular_matching_degree(θ_i, tθ_i, θ2, tθ_j)
            cx, cy = theta[i], g[0]
            cy = cy + (cx + _wrap(cy - cx) - cy)
            for c in range(4):
                x[c] = t_theta[i, c] + cx
                y[c] = t_theta[j, c] + cy
            m_th = _matching_degree(x, y, pts)
            for c in range(4):
                x[c] = t_rho[i, c] + g[5]
                y[c] = t_rho[j, c] + g[6]
            m_rho = _matching_degree(x, y, pts)
            if not (m_th > eps_theta and m_rho > eps_rho and g[8] <= gap):
                continue
            if m == cap:
                cap *= 2
                p2 = np.empty((cap, 2), dtype=np.int64)
                p2[:m] = pairs[:m]
                s2 = np.empty(cap)
                s2[:m] = scores[:m]
                pairs, scores = p2, s2
            pairs[m, 0] = i
            pairs[m, 1] = j
            scores[m] = m_th * m_rho
            m += 1
    return pairs[:m].copy(), scores[:m].copy()


@njit(cache=True)
def greedy_disjoint(pairs: np.ndarray, order: np.ndarray, n: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs taken in ``order`` when neither end is taken yet: ``(I, J, used (n,))``."""
    used = np.zeros(n, dtype=np.bool_)
    I = np.empty(len(order), dtype=np.int64)
    J = np.empty(len(order), dtype=np.int64)
    m = 0
    for p in order:
        i, j = pairs[p, 0], pairs[p, 1]
        if not (used[i] or used[j]):
            used[i] = True
            used[j] = True
            I[m] = i
            J[m] = j
            m += 1
    return I[:m].copy(), J[:m].copy(), used


@njit(cache=True)
def fuse_pairs(rho: np.ndarray, theta: np.ndarray, t_rho: np.ndarray, start: np.ndarray,
               end: np.ndarray, k: np.ndarray, source: np.ndarray, I: np.ndarray,
               J: np.ndarray, laser_dominates: bool, widen_gain: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                          np.ndarray]:
    """The fused lines of fusion._fuse_pairs: ``rho, theta, t_rho, start, end, length``
    (``tθ`` by eq. 4, ``k``, source and stamp are left to the caller)."""
    p_n = len(I)
    o_rho = np.empty(p_n)
    o_theta = np.empty(p_n)
    o_t_rho = np.empty((p_n, 4))
    o_start = np.empty((p_n, 2))
    o_end = np.empty((p_n, 2))
    o_len = np.empty(p_n)
    g = np.empty(10)
    s = np.empty(4)
    use = np.empty(4, dtype=np.bool_)
    for p in range(p_n):
        i, j = I[p], J[p]
        _geometry(rho, theta, start, end, k, source, i, j, laser_dominates, g)
        phi, w1 = g[1], g[2]
        w2 = 1.0 - w1
        n0, n1 = math.cos(phi), math.sin(phi)
        f = w1 * g[5] + w2 * g[6]
        px = g[3] + f * n0
        py = g[4] + f * n1
        r = px * n0 + py * n1
        u0, u1 = -n1, n0
        s[0] = start[i, 0] * u0 + start[i, 1] * u1
        s[1] = end[i, 0] * u0 + end[i, 1] * u1
        s[2] = start[j, 0] * u0 + start[j, 1] * u1
        s[3] = end[j, 0] * u0 + end[j, 1] * u1
        if laser_dominates:
            li, lj = source[i] == _LASER, source[j] == _LASER
            use[0] = use[1] = (not lj) or li
            use[2] = use[3] = (not li) or lj
        else:
            use[:] = True
        lo, hi = np.inf, -np.inf
        for c in range(4):
            if use[c]:
                lo = min(lo, s[c])
                hi = max(hi, s[c])
        pu = px * u0 + py * u1
        bx = px - pu * u0
        by = py - pu * u1
        o_start[p, 0] = bx + lo * u0
        o_start[p, 1] = by + lo * u1
        o_end[p, 0] = bx + hi * u0
        o_end[p, 1] = by + hi * u1
        o_theta[p] = _wrap(phi + np.pi if r < 0 else phi)
        o_rho[p] = abs(r)
        widen = widen_gain * 2.0 * w1 * w2 * g[7]
        o_t_rho[p, 0] = (w1 * t_rho[i, 0] + w2 * t_rho[j, 0]) + -widen
        o_t_rho[p, 1] = (w1 * t_rho[i, 1] + w2 * t_rho[j, 1]) + -widen
        o_t_rho[p, 2] = (w1 * t_rho[i, 2] + w2 * t_rho[j, 2]) + widen
        o_t_rho[p, 3] = (w1 * t_rho[i, 3] + w2 * t_rho[j, 3]) + widen
        o_len[p] = hi - lo
    return o_rho, o_theta, o_t_rho, o_start, o_end, o_len
