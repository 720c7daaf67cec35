"""Trapezoidal fuzzy sets (docs/method.md §1), vectorised over a leading shape.

A trapezoid is an array ``(..., 4)`` holding ``(a, b, c, d)`` with ``a ≤ b ≤ c ≤ d``:
membership 0 outside ``[a, d]``, 1 on the core ``[b, c]``, linear in between.
Uncertainties are trapezoids of *deviations* centred on 0, ``(-v0, -v1, v1, v0)``;
a fuzzy number is ``centre + t`` (see :func:`shift`).

Angles live on a circle: the ``angular_*`` functions first move the second set by a
multiple of 2π so that the two centres are as close as possible, then work on the line.
This is exact for sets whose supports are shorter than π, and still never rules a
value out for wider ones.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .geometry import wrap_angle
from .quantiles import Z_CORE, Z_SUPPORT, t_quantiles

_EPS = 1e-12


def centred(v1: np.ndarray | float, v0: np.ndarray | float) -> np.ndarray:
    """The centred trapezoid ``(-v0, -v1, v1, v0)`` from core and support half-widths."""
    v1 = np.asarray(v1, dtype=float)
    v0 = np.maximum(np.asarray(v0, dtype=float), v1)  # broadcast with v1
    out = np.empty((*v0.shape, 4))  # filled column by column: cheaper than np.stack
    out[..., 0] = -v0
    out[..., 1] = -v1
    out[..., 2] = v1
    out[..., 3] = v0
    return out


def from_confidence(sigma: np.ndarray | float, dof: np.ndarray | float | None = None) -> np.ndarray:
    """Centred trapezoid from a standard error: 0.68 interval as core, 0.95 as support.

    With ``dof`` the Student-t quantiles are used (docs/method.md §2.1), else the normal ones.
    """
    sigma = np.asarray(sigma, dtype=float)
    if dof is None:
        q1, q0 = Z_CORE, Z_SUPPORT
    else:
        q1, q0 = t_quantiles(dof)
    return centred(q1 * sigma, q0 * sigma)


def tsum(*ts: np.ndarray) -> np.ndarray:
    """Extension-principle sum ``t1 ⊕ t2 ⊕ …`` (eq. 3): component-wise addition."""
    out = np.asarray(ts[0], dtype=float)
    for t in ts[1:]:
        out = out + np.asarray(t, dtype=float)
    return out


def shift(t: np.ndarray, centre: np.ndarray | float) -> np.ndarray:
    """The fuzzy number ``centre + t``."""
    return np.asarray(t, dtype=float) + np.asarray(centre, dtype=float)[..., None]


def area(t: np.ndarray) -> np.ndarray:
    """``A(T) = ((d − a) + (c − b)) / 2``."""
    t = np.asarray(t, dtype=float)
    return 0.5 * ((t[..., 3] - t[..., 0]) + (t[..., 2] - t[..., 1]))


def membership(t: np.ndarray, x: np.ndarray | float) -> np.ndarray:
    """Membership ``μ_T(x)`` (broadcast over the leading shape of ``t`` and ``x``)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    a, b, c, d = t[..., 0], t[..., 1], t[..., 2], t[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(b > a, (x - a) / (b - a), np.where(x >= a, 1.0, 0.0))
        down = np.where(d > c, (d - x) / (d - c), np.where(x <= d, 1.0, 0.0))
    return np.clip(np.minimum(up, down), 0.0, 1.0)


def alpha_cut(t: np.ndarray, alpha: np.ndarray | float) -> np.ndarray:
    """The interval ``[lo, hi]`` where ``μ_T ≥ α`` (α in (0, 1]), shape ``(..., 2)``."""
    t = np.asarray(t, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    lo = t[..., 0] + alpha * (t[..., 1] - t[..., 0])
    hi = t[..., 3] - alpha * (t[..., 3] - t[..., 2])
    return np.stack([lo, hi], axis=-1)


def intersection_area(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Exact area under ``min(μ_x, μ_y)`` (both piecewise linear).

    Between consecutive breakpoints of the two sets both memberships are linear, so the
    minimum is linear except where they cross; each piece is integrated exactly.
    """
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    shape = x.shape[:-1]
    out = _intersection_areas(np.ascontiguousarray(x.reshape(-1, 4)),
                              np.ascontiguousarray(y.reshape(-1, 4)))
    return out.reshape(shape) if shape else out[0]


@njit(cache=True)
def _mu(a: float, b: float, c: float, d: float, x: float) -> float:
    if x < a or x > d:
        return 0.0
    if x < b:
        return (x - a) / (b - a)
    if x > c:
        return (d - x) / (d - c)
    return 1.0


@njit(cache=True)
def _intersection_areas(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    n = x.shape[0]
    out = np.zeros(n)
    pts = np.empty(8)
    for i in range(n):
        for j in range(4):
            pts[j] = x[i, j]
            pts[4 + j] = y[i, j]
        pts.sort()
        total = 0.0
        for j in range(7):
            lo, hi = pts[j], pts[j + 1]
            w = hi - lo
            if w <= 0.0:
                continue
            # both memberships are linear inside the interval: evaluate at 1/4 and 3/4,
            # extrapolate to the ends (exact, and safe for vertical sides)
            q1, q3 = lo + 0.25 * w, lo + 0.75 * w
            f1 = _mu(x[i, 0], x[i, 1], x[i, 2], x[i, 3], q1)
            f3 = _mu(x[i, 0], x[i, 1], x[i, 2], x[i, 3], q3)
            g1 = _mu(y[i, 0], y[i, 1], y[i, 2], y[i, 3], q1)
            g3 = _mu(y[i, 0], y[i, 1], y[i, 2], y[i, 3], q3)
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
        out[i] = total
    return out


def matching_degree(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``M(x, y) = A(x ∩ y)·(A(x) + A(y)) / (2·A(x)·A(y))`` (eq. 10), in [0, 1].

    The intersection area over the harmonic mean of the two areas: 1 for identical
    sets, 0 for disjoint ones.
    """
    ax, ay = np.maximum(area(x), _EPS), np.maximum(area(y), _EPS)
    m = intersection_area(x, y) * (ax + ay) / (2.0 * ax * ay)
    return np.clip(m, 0.0, 1.0)


def intersect_envelope(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outer trapezoidal envelope of ``min(μ_x, μ_y)``: returns ``(T, h)``.

    ``h`` is the height of the intersection (its supremum) and ``T`` a normal trapezoid
    such that ``h·μ_T ≥ min(μ_x, μ_y)`` everywhere: ``h·μ_T = min(h, left side, right
    side)`` where the left side is that of the set starting later and the right side that
    of the set ending sooner. It may over-estimate the intersection, never rule a value
    out. Disjoint sets give ``h = 0``.
    """
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    left_x = (x[..., 0] > y[..., 0]) | ((x[..., 0] == y[..., 0]) & (x[..., 1] >= y[..., 1]))
    a = np.where(left_x, x[..., 0], y[..., 0])
    b = np.where(left_x, x[..., 1], y[..., 1])
    right_x = (x[..., 3] < y[..., 3]) | ((x[..., 3] == y[..., 3]) & (x[..., 2] <= y[..., 2]))
    c = np.where(right_x, x[..., 2], y[..., 2])
    d = np.where(right_x, x[..., 3], y[..., 3])
    h = _intersection_height(x, y)
    t = np.stack([a, a + h * (b - a), d - h * (d - c), d], axis=-1)
    empty = h <= 0.0  # disjoint: a crisp point between the two, with height 0
    t = np.where(empty[..., None], (0.5 * (a + d))[..., None], t)
    return t, h


def _intersection_height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``sup min(μ_x, μ_y)``: 1 where the cores overlap, else the crossing of the sides."""
    cores_overlap = np.maximum(x[..., 1], y[..., 1]) <= np.minimum(x[..., 2], y[..., 2])
    x_first = x[..., 2] < y[..., 1]  # core of x lies left of core of y
    # falling side (c1, d1) of the first set against the rising side (a2, b2) of the second
    c1 = np.where(x_first, x[..., 2], y[..., 2])
    d1 = np.where(x_first, x[..., 3], y[..., 3])
    a2 = np.where(x_first, y[..., 0], x[..., 0])
    b2 = np.where(x_first, y[..., 1], x[..., 1])
    gap = d1 - a2
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(gap > 0, gap / np.maximum((d1 - c1) + (b2 - a2), _EPS), 0.0)
    return np.where(cores_overlap, 1.0, np.clip(h, 0.0, 1.0))


def _align_to(cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """Shift of ``cy`` by a multiple of 2π that brings it nearest to ``cx``."""
    return cx + wrap_angle(np.asarray(cy, dtype=float) - cx) - cy


def angular_matching_degree(cx: np.ndarray | float, tx: np.ndarray,
                            cy: np.ndarray | float, ty: np.ndarray) -> np.ndarray:
    """Matching degree of the angle sets ``cx + tx`` and ``cy + ty`` on the circle [rad]."""
    cx, cy = np.asarray(cx, dtype=float), np.asarray(cy, dtype=float)
    cy = cy + _align_to(cx, cy)
    return matching_degree(shift(tx, cx), shift(ty, cy))


def angular_intersect_envelope(cx: np.ndarray | float, tx: np.ndarray,
                               cy: np.ndarray | float, ty: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`intersect_envelope` for angle sets; returns ``(centre, t, h)``.

    ``centre`` is wrapped into [-π, π) and ``t`` is the envelope relative to it
    (not necessarily symmetric).
    """
    cx, cy = np.asarray(cx, dtype=float), np.asarray(cy, dtype=float)
    cy = cy + _align_to(cx, cy)
    env, h = intersect_envelope(shift(tx, cx), shift(ty, cy))
    mid = 0.5 * (env[..., 1] + env[..., 2])
    return wrap_angle(mid), env - mid[..., None], h


def angular_membership(centre: np.ndarray | float, t: np.ndarray,
                       angle: np.ndarray | float) -> np.ndarray:
    """Membership of ``angle`` in the angle set ``centre + t`` on the circle."""
    diff = wrap_angle(np.asarray(angle, dtype=float) - np.asarray(centre, dtype=float))
    return membership(t, diff)
