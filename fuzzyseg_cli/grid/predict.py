"""The motion update G' = G ⊕ B (docs/method.md §5, eq. 13).

For an odometry increment ``(Δx, Δy, Δθ)`` in the robot frame (``base_link`` at the start
of the increment), every cell moves its height by the increment rotated by its own
heading hypothesis: a cell whose heading trapezoid is wide is moved along every heading
of its support (sampled finely enough that neighbouring samples land at most half a cell
apart), each sample carrying ``h·μ_T(θ)``. Where several land in one cell the union rule
applies (overlapping headings → envelope, else the higher). Each trapezoid is rotated by
``Δθ``. Then the blur ``B``: a flat square grey-scale dilation of the heights (carrying the
heading of the maximum) of radius ``blur_min + blur_per_m·distance + blur_per_rad·|Δθ|``
(the step's own translation and rotation, like AMCL's α3/α4), owed until it adds
up to whole cells and then applied as that many cells, and a widening of every heading
trapezoid by
``heading_*_per_rad·|Δθ| + heading_per_m_deg·distance + heading_blur_min_deg``.

Cells whose height does not exceed their bias carry no information beyond the bias and
are not moved (they keep the height floor); the bias itself is left in place.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..config import GridConfig
from .belief import FULL, PossibilityGrid, trap_mu, trap_union, wrap


@njit(cache=True)
def _shift(h, c, k, s, b, ox, oy, rows, cols, cs, dx, dy, dth, h_floor,
           r0, r1, c0, c1):  # noqa: ANN001, ANN202
    # cells outside the window (negligible belief) keep what they hold
    oh, oc, ok, os_, nox, noy = h.copy(), c.copy(), k.copy(), s.copy(), ox.copy(), oy.copy()
    oh[r0:r1, c0:c1] = h_floor
    oc[r0:r1, c0:c1] = 0.0
    ok[r0:r1, c0:c1] = FULL
    os_[r0:r1, c0:c1] = FULL
    nox[r0:r1, c0:c1] = 0.0
    noy[r0:r1, c0:c1] = 0.0
    ob = b.copy()
    dist = math.hypot(dx, dy)
    for r in range(r0, r1):
        for q in range(c0, c1):
            hq = h[r, q]
            if hq <= b[r, q] or hq <= h_floor:
                continue
            cq, kq, sq = float(c[r, q]), float(k[r, q]), float(s[r, q])
            width = FULL if kq >= FULL else sq
            n = 1
            if width * dist > 0.25 * cs:
                n = int(math.ceil(2.0 * width * dist / (0.5 * cs))) + 1
            nc = wrap(cq + dth)
            for i in range(n):
                th = cq if n == 1 else cq - width + 2.0 * width * i / (n - 1)
                mu = trap_mu(cq, kq, sq, th)
                val = hq * mu
                if val <= h_floor:
                    continue
                ct, st = math.cos(th), math.sin(th)
                # continuous target position [cells]: where the mass sits plus the increment
                fx = q + ox[r, q] + (ct * dx - st * dy) / cs
                fy = r + oy[r, q] + (st * dx + ct * dy) / cs
                tc = int(math.floor(fx + 0.5))
                tr = int(math.floor(fy + 0.5))
                if tr < 0 or tr >= rows or tc < 0 or tc >= cols:
                    continue
                if oh[tr, tc] <= h_floor or (val > oh[tr, tc] and n == 1):
                    if oh[tr, tc] > h_floor:
                        d = abs(wrap(nc - oc[tr, tc]))
                        if d >= sq + os_[tr, tc] and oh[tr, tc] > ob[tr, tc]:
                            ob[tr, tc] = oh[tr, tc]
                    oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = val, nc, kq, sq
                    nox[tr, tc], noy[tr, tc] = fx - tc, fy - tr
                else:
                    keep = oh[tr, tc] >= val
                    a1, a2, a3, a4, a5 = trap_union(oh[tr, tc], oc[tr, tc], ok[tr, tc],
                                                    os_[tr, tc], val, nc, kq, sq)
                    oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = a1, a2, a3, a4
                    if not keep:
                        nox[tr, tc], noy[tr, tc] = fx - tc, fy - tr
                    if a5 > ob[tr, tc]:
                        ob[tr, tc] = a5
    return oh, oc, ok, os_, ob, nox, noy


@njit(cache=True)
def _dilate_rows(h, c, k, s, ox, oy, radius, r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """Flat grey-scale dilation along each row, carrying the maximum's heading set; a cell
    that takes a neighbour's value is a new hypothesis at its own centre.
    Only cells in rows r0..r1-1, cols c0..c1-1 are computed."""
    cols = h.shape[1]
    oh, oc, ok, os_ = h.copy(), c.copy(), k.copy(), s.copy()
    nox, noy = ox.copy(), oy.copy()
    for r in range(r0, r1):
        for q in range(c0, c1):
            best = q
            for t in range(max(0, q - radius), min(cols, q + radius + 1)):
                if h[r, t] > h[r, best]:
                    best = t
            if best != q:
                oh[r, q], oc[r, q] = h[r, best], c[r, best]
                ok[r, q], os_[r, q] = k[r, best], s[r, best]
                nox[r, q], noy[r, q] = 0.0, 0.0
    return oh, oc, ok, os_, nox, noy


def _dilate(arrays: tuple[np.ndarray, ...], radius: int,
            window: tuple[int, int, int, int]) -> tuple[np.ndarray, ...]:
    """The separable square dilation: along rows, then along columns (on the transpose)."""
    r0, r1, c0, c1 = window
    arrays = _dilate_rows(*arrays, radius, r0, r1, c0, c1)
    cols_first = _dilate_rows(*(np.ascontiguousarray(a.T) for a in arrays), radius,
                              c0, c1, r0, r1)
    return tuple(np.ascontiguousarray(a.T) for a in cols_first)


@njit(cache=True)
def _widen(k, s, add_k, add_s):  # noqa: ANN001, ANN202
    kf, sf = k.reshape(-1), s.reshape(-1)
    for i in range(kf.size):
        if kf[i] >= FULL:
            continue
        kk = kf[i] + add_k
        ss = max(sf[i] + add_s, kk)
        if kk >= FULL:
            kk, ss = FULL, FULL
        kf[i] = kk
        sf[i] = min(ss, FULL)


def predict(grid: PossibilityGrid, delta: np.ndarray, config: GridConfig,
            window: tuple[int, int, int, int] | None = None) -> None:
    """Move the belief, in place, by the robot-frame odometry increment ``delta`` = (Δx [m],
    Δy [m], Δθ [rad]).

    Where two moved hypotheses with disjoint headings land in one cell,
    the lower one's height becomes that cell's bias (the union never rules a heading out).
    The position blur ``blur_min + blur_per_m·distance + blur_per_rad·|Δθ|`` is owed until
    it adds up to whole cells, then applied as a dilation of that many cells, so that frequent
    small updates do not blur more than the motion's uncertainty warrants. Only the cells in
    ``window`` (rows r0..r1-1, cols c0..c1-1, see
    :func:`~fuzzyseg_cli.grid.belief.active_window`) are moved; the rest hold negligible
    belief and keep it.
    """
    dx, dy, dth = (float(v) for v in delta)
    rows, cols = grid.shape
    cs = grid.cell_size
    dist = math.hypot(dx, dy)
    r0, r1, c0, c1 = window if window is not None else (0, rows, 0, cols)
    # the moved mass may land up to the increment (plus blur) outside the window
    blur = config.blur_min + config.blur_per_m * dist + config.blur_per_rad * abs(dth)
    grow = int(math.ceil((dist + blur) / cs)) + 1
    r0, r1 = max(0, r0 - grow), min(rows, r1 + grow)
    c0, c1 = max(0, c0 - grow), min(cols, c1 + grow)
    h, c, k, s, bias, ox, oy = _shift(grid.height, grid.heading, grid.core, grid.support,
                                      grid.bias, grid.offset_x, grid.offset_y, rows, cols, cs,
                                      dx, dy, dth, float(config.height_floor), r0, r1, c0, c1)
    debt = grid.blur_debt + blur
    radius = int(debt / cs)
    if radius >= 1:
        debt -= radius * cs
        h, c, k, s, ox, oy = _dilate((h, c, k, s, ox, oy), radius, (r0, r1, c0, c1))
    turn = abs(dth)
    base = math.radians(config.heading_blur_min_deg) + math.radians(config.heading_per_m_deg) * dist
    _widen(k, s, config.heading_core_per_rad * turn + base,
           config.heading_support_per_rad * turn + base)
    grid.height, grid.heading, grid.core, grid.support, grid.bias = h, c, k, s, bias
    grid.offset_x, grid.offset_y, grid.blur_debt = ox, oy, debt
