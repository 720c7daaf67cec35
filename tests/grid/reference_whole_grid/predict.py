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

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid.belief import (
    FULL,
    PossibilityGrid,
    insert2,
    overlaps,
    trap_mu,
    trap_union,
    wrap,
)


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
def _shift2(h, c, k, s, h2, c2, k2, s2, b, ox, oy, rows, cols, cs, dx, dy, dth, h_floor,
            r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """``_shift`` for two hypotheses per cell: both slots move, each along its own headings,
    and land by :func:`~fuzzyseg_cli.grid.belief.insert2` (a disjoint one keeps the second
    slot instead of becoming the bias)."""
    oh, oc, ok, os_, nox, noy = h.copy(), c.copy(), k.copy(), s.copy(), ox.copy(), oy.copy()
    oh2, oc2, ok2, os2 = h2.copy(), c2.copy(), k2.copy(), s2.copy()
    oh[r0:r1, c0:c1] = h_floor
    oc[r0:r1, c0:c1] = 0.0
    ok[r0:r1, c0:c1] = FULL
    os_[r0:r1, c0:c1] = FULL
    oh2[r0:r1, c0:c1] = 0.0
    nox[r0:r1, c0:c1] = 0.0
    noy[r0:r1, c0:c1] = 0.0
    ob = b.copy()
    dist = math.hypot(dx, dy)
    for r in range(r0, r1):
        for q in range(c0, c1):
            for slot in range(2):
                if slot == 0:
                    hq, cq, kq, sq = h[r, q], float(c[r, q]), float(k[r, q]), float(s[r, q])
                else:
                    hq, cq, kq, sq = h2[r, q], float(c2[r, q]), float(k2[r, q]), float(s2[r, q])
                if hq <= b[r, q] or hq <= h_floor:
                    continue
                width = FULL if kq >= FULL else sq
                n = 1
                if width * dist > 0.25 * cs:
                    n = int(math.ceil(2.0 * width * dist / (0.5 * cs))) + 1
                nc = wrap(cq + dth)
                for i in range(n):
                    th = cq if n == 1 else cq - width + 2.0 * width * i / (n - 1)
                    val = hq * trap_mu(cq, kq, sq, th)
                    if val <= h_floor:
                        continue
                    ct, st = math.cos(th), math.sin(th)
                    fx = q + ox[r, q] + (ct * dx - st * dy) / cs
                    fy = r + oy[r, q] + (st * dx + ct * dy) / cs
                    tc = int(math.floor(fx + 0.5))
                    tr = int(math.floor(fy + 0.5))
                    if tr < 0 or tr >= rows or tc < 0 or tc >= cols:
                        continue
                    t1 = oh[tr, tc]
                    if t1 <= h_floor:
                        oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = val, nc, kq, sq
                        nox[tr, tc], noy[tr, tc] = fx - tc, fy - tr
                        continue
                    same = overlaps(oc[tr, tc], ok[tr, tc], os_[tr, tc], nc, kq, sq)
                    if same and n == 1 and val > t1:
                        # a sharper single move replaces the slot it overlaps (as ``_shift``)
                        oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = val, nc, kq, sq
                        nox[tr, tc], noy[tr, tc] = fx - tc, fy - tr
                        if oh2[tr, tc] > 0.0 and overlaps(nc, kq, sq, oc2[tr, tc],
                                                          ok2[tr, tc], os2[tr, tc]):
                            oh2[tr, tc] = 0.0
                        continue
                    a = insert2(t1, oc[tr, tc], ok[tr, tc], os_[tr, tc], oh2[tr, tc],
                                oc2[tr, tc], ok2[tr, tc], os2[tr, tc], val, nc, kq, sq, 0.0)
                    if a[0] > t1:
                        nox[tr, tc], noy[tr, tc] = fx - tc, fy - tr
                    oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = a[0], a[1], a[2], a[3]
                    oh2[tr, tc], oc2[tr, tc], ok2[tr, tc], os2[tr, tc] = a[4], a[5], a[6], a[7]
                    if a[8] > ob[tr, tc]:
                        ob[tr, tc] = a[8]
    return oh, oc, ok, os_, oh2, oc2, ok2, os2, ob, nox, noy


@njit(cache=True)
def _dilate_rows2(h, c, k, s, h2, c2, k2, s2, ox, oy, radius, r0, r1, c0, c1
                  ):  # noqa: ANN001, ANN202
    """``_dilate_rows`` for two hypotheses: slot 1 takes the highest first hypothesis in
    reach; slot 2 the highest hypothesis in reach (either slot) disjoint from it."""
    cols = h.shape[1]
    oh, oc, ok, os_ = h.copy(), c.copy(), k.copy(), s.copy()
    oh2, oc2, ok2, os2 = h2.copy(), c2.copy(), k2.copy(), s2.copy()
    nox, noy = ox.copy(), oy.copy()
    for r in range(r0, r1):
        for q in range(c0, c1):
            lo, hi = max(0, q - radius), min(cols, q + radius + 1)
            best = q
            for t in range(lo, hi):
                if h[r, t] > h[r, best]:
                    best = t
            bc, bk, bs = c[r, best], k[r, best], s[r, best]
            if best != q:
                oh[r, q], oc[r, q], ok[r, q], os_[r, q] = h[r, best], bc, bk, bs
                nox[r, q], noy[r, q] = 0.0, 0.0
            v2, w2, x2, y2 = 0.0, 0.0, 0.0, 0.0
            for t in range(lo, hi):
                if h[r, t] > v2 and t != best and not overlaps(bc, bk, bs, c[r, t], k[r, t],
                                                               s[r, t]):
                    v2, w2, x2, y2 = h[r, t], c[r, t], k[r, t], s[r, t]
                if h2[r, t] > v2 and not overlaps(bc, bk, bs, c2[r, t], k2[r, t], s2[r, t]):
                    v2, w2, x2, y2 = h2[r, t], c2[r, t], k2[r, t], s2[r, t]
            oh2[r, q], oc2[r, q], ok2[r, q], os2[r, q] = v2, w2, x2, y2
    return oh, oc, ok, os_, oh2, oc2, ok2, os2, nox, noy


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
    """The separable square dilation: along rows, then along columns (on the transpose).
    Six arrays (h, c, k, s, ox, oy): one hypothesis per cell; ten (slot 2 after slot 1):
    two."""
    r0, r1, c0, c1 = window
    rows_pass = _dilate_rows if len(arrays) == 6 else _dilate_rows2
    arrays = rows_pass(*arrays, radius, r0, r1, c0, c1)
    cols_first = rows_pass(*(np.ascontiguousarray(a.T) for a in arrays), radius,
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
    debt = grid.blur_debt + blur
    radius = int(debt / cs)
    if radius >= 1:
        debt -= radius * cs
    turn = abs(dth)
    base = math.radians(config.heading_blur_min_deg) + math.radians(config.heading_per_m_deg) * dist
    add_k = config.heading_core_per_rad * turn + base
    add_s = config.heading_support_per_rad * turn + base
    if config.belief == "paper":
        h, c, k, s, bias, ox, oy = _shift(grid.height, grid.heading, grid.core, grid.support,
                                          grid.bias, grid.offset_x, grid.offset_y, rows, cols,
                                          cs, dx, dy, dth, float(config.height_floor),
                                          r0, r1, c0, c1)
        if radius >= 1:
            h, c, k, s, ox, oy = _dilate((h, c, k, s, ox, oy), radius, (r0, r1, c0, c1))
        _widen(k, s, add_k, add_s)
        grid.height, grid.heading, grid.core, grid.support, grid.bias = h, c, k, s, bias
        grid.offset_x, grid.offset_y, grid.blur_debt = ox, oy, debt
        return
    h, c, k, s, h2, c2, k2, s2, bias, ox, oy = _shift2(
        grid.height, grid.heading, grid.core, grid.support, grid.height2, grid.heading2,
        grid.core2, grid.support2, grid.bias, grid.offset_x, grid.offset_y, rows, cols, cs,
        dx, dy, dth, float(config.height_floor), r0, r1, c0, c1)
    if radius >= 1:
        h, c, k, s, h2, c2, k2, s2, ox, oy = _dilate((h, c, k, s, h2, c2, k2, s2, ox, oy),
                                                     radius, (r0, r1, c0, c1))
    _widen(k, s, add_k, add_s)
    _widen(k2, s2, add_k, add_s)
    _tidy2(h, c, k, s, h2, c2, k2, s2)
    grid.height, grid.heading, grid.core, grid.support, grid.bias = h, c, k, s, bias
    grid.height2, grid.heading2, grid.core2, grid.support2 = h2, c2, k2, s2
    grid.offset_x, grid.offset_y, grid.blur_debt = ox, oy, debt


@njit(cache=True)
def _tidy2(h, c, k, s, h2, c2, k2, s2):  # noqa: ANN001, ANN202
    """Keep the two slots as the belief reads them: slot 2 lower, disjoint from slot 1
    (widening may make them overlap: then they merge)."""
    hf, cf, kf, sf = h.reshape(-1), c.reshape(-1), k.reshape(-1), s.reshape(-1)
    h2f, c2f, k2f, s2f = h2.reshape(-1), c2.reshape(-1), k2.reshape(-1), s2.reshape(-1)
    for i in range(hf.size):
        if h2f[i] <= 0.0:
            continue
        if overlaps(cf[i], kf[i], sf[i], c2f[i], k2f[i], s2f[i]):
            a, b, d, e, _ = trap_union(hf[i], cf[i], kf[i], sf[i], h2f[i], c2f[i], k2f[i],
                                       s2f[i])
            hf[i], cf[i], kf[i], sf[i] = a, b, d, e
            h2f[i] = 0.0
        elif h2f[i] > hf[i]:
            hf[i], cf[i], kf[i], sf[i], h2f[i], c2f[i], k2f[i], s2f[i] = (
                h2f[i], c2f[i], k2f[i], s2f[i], hf[i], cf[i], kf[i], sf[i])
