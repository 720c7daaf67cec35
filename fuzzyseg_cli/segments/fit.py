"""Fuzzy segments from points (docs/method.md §2): the eigenvector line fit and the
trapezoidal uncertainty of a :class:`~fuzzyseg_cli.records.FuzzySegments` set.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from .. import fuzzy, geometry
from ..geometry import wrap
from ..quantiles import T_DOF_MAX, Z_CORE, Z_SUPPORT, t_table
from ..records import FuzzySegments, Sensor

_wrap = njit(cache=True, inline="always")(wrap)  # geometry.wrap, compiled for fit_group


def fit_line(points: np.ndarray) -> tuple[float, float, float]:
    """Eigenvector (orthogonal least-squares) line fit to points (k, 2), k ≥ 2.

    Returns ``(ρ, θ, λ_min)``: the line through the centroid along the principal
    eigenvector of the scatter matrix, with ρ ≥ 0, and the smaller eigenvalue (the sum of
    squared orthogonal residuals) [m²].
    """
    pts = np.asarray(points, dtype=float)
    centroid = pts.mean(axis=0)
    q = pts - centroid
    sxx, syy, sxy = float(q[:, 0] @ q[:, 0]), float(q[:, 1] @ q[:, 1]), float(q[:, 0] @ q[:, 1])
    # normal direction = eigenvector of the smaller eigenvalue of [[sxx, sxy], [sxy, syy]]
    theta = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
    nx, ny = np.cos(theta), np.sin(theta)
    lam_min = max(nx * nx * sxx + 2 * nx * ny * sxy + ny * ny * syy, 0.0)
    rho = centroid[0] * nx + centroid[1] * ny
    if rho < 0:
        rho, theta = -rho, theta + np.pi
    theta = wrap(theta)
    return float(rho), float(theta), float(lam_min)


@njit(cache=True)
def end_point_groups(xs: np.ndarray, ys: np.ndarray, i0: int, i1: int, delta_max: float,
                     min_points: int) -> np.ndarray:
    """Iterative end-point fit of the ordered points ``i0..i1`` (inclusive) of ``xs``, ``ys``
    [m] (docs/method.md §3.1 step 2).

    Join the first and last point; if the point farthest from that chord is more than
    ``delta_max`` [m] away, split there and recurse. Returns the inclusive index ranges
    ``(m, 2)`` of the groups with at least ``min_points`` points, in order.
    """
    out = np.empty((max(i1 - i0 + 2, 1), 2), dtype=np.int64)
    count = 0
    stack = np.empty((max(i1 - i0 + 2, 1), 2), dtype=np.int64)
    stack[0, 0] = i0
    stack[0, 1] = i1
    top = 1
    while top > 0:
        top -= 1
        a = stack[top, 0]
        b = stack[top, 1]
        if b - a + 1 < min_points:
            continue
        px = xs[a]
        py = ys[a]
        dx = xs[b] - px
        dy = ys[b] - py
        norm = np.hypot(dx, dy)
        j_best = 0
        d_best = -1.0
        for j in range(a, b + 1):
            if norm < 1e-12:
                d = np.hypot(xs[j] - px, ys[j] - py)
            else:
                d = abs((xs[j] - px) * dy - (ys[j] - py) * dx) / norm
            if d > d_best:
                d_best = d
                j_best = j
        if d_best > delta_max and a < j_best < b:
            stack[top, 0] = j_best  # right part below, so the left part comes first
            stack[top, 1] = b
            stack[top + 1, 0] = a
            stack[top + 1, 1] = j_best
            top += 2
            continue
        out[count, 0] = a
        out[count, 1] = b
        count += 1
    return out[:count]


def iterative_end_point_fit(points: np.ndarray, delta_max: float,
                            n_min: int) -> list[tuple[int, int]]:
    """Split an ordered run of points (N, 2) [m] into collinear groups (docs/method.md §3.1
    step 2; :func:`end_point_groups`). Returns ``[(i0, i1), ...]``, the inclusive index
    ranges of the groups with at least ``n_min`` points, in order."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    xs, ys = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    groups = end_point_groups(xs, ys, 0, len(pts) - 1, float(delta_max), max(int(n_min), 2))
    return [(int(g[0]), int(g[1])) for g in groups]


# --------------------------------------------------------------------------------------
# Fuzzy segments from points (docs/method.md §2)

@njit(cache=True)
def fit_group(xs: np.ndarray, ys: np.ndarray, i0: int, i1: int) -> tuple:
    """Eigenvector line fit of the points ``i0..i1`` (inclusive) of ``xs``, ``ys`` [m].

    Returns ``(ρ, θ, s, x0, y0, x1, y1)``: the line (ρ ≥ 0), the standard error ``s`` [m]
    of its offset ρ (eq. 5) and the endpoints, the projections of the two extreme points
    on the line. ``s`` is the regression standard error of the offset measured at the
    origin: ``σ·sqrt(1/k + t_c²/S_tt)`` with ``σ = sqrt(λ_min/(k − 2))``, ``t_c`` the
    position of the centroid along the line from the foot of the normal and ``S_tt = λ_max``
    the spread of the points along the line. It is the paper's ``σ/sqrt(k)`` when the centroid
    lies at the foot of the normal, and adds what the orientation error does to ρ when
    the points lie off to one side (a wall seen obliquely), which ``σ/sqrt(k)`` misses.
    """
    k = i1 - i0 + 1
    cx = 0.0
    cy = 0.0
    for i in range(i0, i1 + 1):
        cx += xs[i]
        cy += ys[i]
    cx /= k
    cy /= k
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for i in range(i0, i1 + 1):
        dx = xs[i] - cx
        dy = ys[i] - cy
        sxx += dx * dx
        syy += dy * dy
        sxy += dx * dy
    theta = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)  # normal = minor eigenvector
    nx = np.cos(theta)
    ny = np.sin(theta)
    lam_min = max(nx * nx * sxx + 2.0 * nx * ny * sxy + ny * ny * syy, 0.0)
    lam_max = max(sxx + syy - lam_min, 1e-12)
    rho = cx * nx + cy * ny
    if rho < 0.0:
        rho = -rho
        theta += np.pi
        nx = -nx
        ny = -ny
    theta = _wrap(theta)
    # direction along the line and the extreme projections
    ux = -ny
    uy = nx
    tmin = np.inf
    tmax = -np.inf
    for i in range(i0, i1 + 1):
        t = xs[i] * ux + ys[i] * uy
        tmin = min(tmin, t)
        tmax = max(tmax, t)
    t_c = cx * ux + cy * uy
    sigma = np.sqrt(lam_min / max(k - 2, 1))
    s = sigma * np.sqrt(1.0 / k + t_c * t_c / lam_max)
    return (rho, theta, s, rho * nx + tmin * ux, rho * ny + tmin * uy,
            rho * nx + tmax * ux, rho * ny + tmax * uy)


def t1_trapezoids(s: np.ndarray, k: np.ndarray, rho_floor: float = 0.0) -> np.ndarray:
    """``t1`` (eq. 5) for standard errors ``s`` (n,) [m] of segments of ``k`` points, (n, 4).

    Core and support are the Student-t 0.68 and 0.95 intervals with ``k − 1`` degrees of
    freedom. ``rho_floor`` [m] is the std of a systematic sensor error that no scatter
    shows; when positive its normal 0.68 / 0.95 trapezoid is added (⊕).
    """
    s = np.asarray(s, dtype=float)
    dof = np.clip(np.asarray(k, dtype=np.int64) - 1, 1, T_DOF_MAX)
    t_core, t_support = t_table()
    v1 = t_core[dof] * s
    v0 = t_support[dof] * s
    if rho_floor > 0.0:
        v1 = v1 + Z_CORE * rho_floor
        v0 = v0 + Z_SUPPORT * rho_floor
    return fuzzy.centred(v1, v0)


def build_segments(rho: np.ndarray, theta: np.ndarray, t_rho: np.ndarray, start: np.ndarray,
                   end: np.ndarray, k: np.ndarray, source: Sensor | np.ndarray,
                   oldest_ns: int | np.ndarray) -> FuzzySegments:
    """Assemble :class:`FuzzySegments` from the fitted lines and their complete ``tρ``.

    ``tθ = (−θ0, −θ1, θ1, θ0)`` with ``θ0 = atan(2ρ0/l)``, ``θ1 = atan(2ρ1/l)`` (eq. 4).
    """
    rho = np.asarray(rho, dtype=float)
    n = len(rho)
    t_rho = np.asarray(t_rho, dtype=float).reshape(n, 4)
    start = np.asarray(start, dtype=float).reshape(n, 2)
    end = np.asarray(end, dtype=float).reshape(n, 2)
    length = np.maximum(np.hypot(*(end - start).T), 1e-9)
    t_theta = fuzzy.centred(np.arctan(2.0 * t_rho[:, 2] / length),
                            np.arctan(2.0 * t_rho[:, 3] / length))
    return FuzzySegments(rho, np.asarray(theta, dtype=float), t_rho, t_theta.reshape(n, 4),
                         start, end, np.asarray(k, dtype=np.int64).reshape(n),
                         np.broadcast_to(np.asarray(source, dtype=np.int8), (n,)).copy(),
                         np.broadcast_to(np.asarray(oldest_ns, dtype=np.int64), (n,)).copy())


def fuzzy_segment_from_points(points: np.ndarray, t_extra: np.ndarray | None, config: Any,
                              source: Sensor, oldest_ns: int,
                              origin: np.ndarray | None = None) -> FuzzySegments:
    """One fuzzy segment fitted to ``points`` (k, 2) [m], k ≥ 3, in their frame.

    Eigenvector fit; endpoints = projections of the extreme points; ``tρ = t1 ⊕ t_extra``
    where ``t1`` comes from the scatter (eq. 5, plus ``config.rho_floor`` [m] if positive)
    and ``t_extra`` (4,) is the sum of the other sources (``t2 ⊕ t3``) or ``None``;
    ``tθ`` from eq. 4. ``config`` is a :class:`LaserSegmentConfig` or
    :class:`SonarSegmentConfig`; ``source`` is a :class:`Sensor`.

    ``origin`` (2,): the point from which the offset's standard error is measured (see
    :func:`fit_group`), by default the frame's origin. Give the robot's position when the
    frame is ``odom``: the segment will be used as seen from the robot.
    """
    pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    if len(pts) < 3:
        raise ValueError("a fuzzy segment needs at least 3 points")
    xs, ys = pts[:, 0].copy(), pts[:, 1].copy()
    rho, theta, s, x0, y0, x1, y1 = fit_group(xs, ys, 0, len(pts) - 1)
    if origin is not None:
        o = np.asarray(origin, dtype=float)
        s = fit_group(xs - o[0], ys - o[1], 0, len(pts) - 1)[2]
    t_rho = t1_trapezoids(np.array([s]), np.array([len(pts)]),
                          float(getattr(config, "rho_floor", 0.0)))
    if t_extra is not None:
        t_rho = fuzzy.tsum(t_rho, np.asarray(t_extra, dtype=float).reshape(1, 4))
    return build_segments(np.array([rho]), np.array([theta]), t_rho, np.array([[x0, y0]]),
                          np.array([[x1, y1]]), np.array([len(pts)]), source, oldest_ns)


def transform_segments(segs: FuzzySegments, pose: np.ndarray) -> FuzzySegments:
    """Segments given in frame ``pose`` (x, y, yaw) expressed in its parent frame.

    Lines and endpoints move rigidly (ρ stays ≥ 0); the trapezoids are unchanged.
    """
    if len(segs) == 0:
        return FuzzySegments.empty()
    pose = np.asarray(pose, dtype=float)
    rho, theta = geometry.transform_lines(pose, segs.rho, segs.theta)
    return FuzzySegments(rho, theta, segs.t_rho.copy(), segs.t_theta.copy(),
                         geometry.transform_points(pose, segs.start),
                         geometry.transform_points(pose, segs.end), segs.k.copy(),
                         segs.source.copy(), segs.oldest_ns.copy())
