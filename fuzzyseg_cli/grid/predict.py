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
from .belief import FULL, PossibilityGrid, insert2, overlaps, trap_mu, trap_union, widen_live, wrap


@njit(cache=True)
def _shift(h, c, k, s, b, ox, oy, rows, cols, cs, dx, dy, dth, h_floor,
           r0, r1, c0, c1, w0, w1, v0, v1):  # noqa: ANN001, ANN202
    """Move the cells in rows r0..r1-1, cols c0..c1-1, in place. Every target must lie in
    the block rows w0..w1-1, cols v0..v1-1 (which holds the moved rectangle): the block is
    computed aside and written back, every cell outside it keeps what it holds. Returns
    False, changing nothing, when a target falls outside the block."""
    # cells outside the window (negligible belief) keep what they hold
    oh, oc = h[w0:w1, v0:v1].copy(), c[w0:w1, v0:v1].copy()
    ok, os_ = k[w0:w1, v0:v1].copy(), s[w0:w1, v0:v1].copy()
    nox, noy = ox[w0:w1, v0:v1].copy(), oy[w0:w1, v0:v1].copy()
    ob = b[w0:w1, v0:v1].copy()
    a0, a1, e0, e1 = r0 - w0, r1 - w0, c0 - v0, c1 - v0
    oh[a0:a1, e0:e1] = h_floor
    oc[a0:a1, e0:e1] = 0.0
    ok[a0:a1, e0:e1] = FULL
    os_[a0:a1, e0:e1] = FULL
    nox[a0:a1, e0:e1] = 0.0
    noy[a0:a1, e0:e1] = 0.0
    dist = math.hypot(dx, dy)
    outside = False  # a target outside the block: nothing is written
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
                if tr < w0 or tr >= w1 or tc < v0 or tc >= v1:
                    outside = True
                    continue
                tr -= w0
                tc -= v0
                if oh[tr, tc] <= h_floor or (val > oh[tr, tc] and n == 1):
                    if oh[tr, tc] > h_floor:
                        d = abs(wrap(nc - oc[tr, tc]))
                        if d >= sq + os_[tr, tc] and oh[tr, tc] > ob[tr, tc]:
                            ob[tr, tc] = oh[tr, tc]
                    oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = val, nc, kq, sq
                    nox[tr, tc], noy[tr, tc] = fx - (tc + v0), fy - (tr + w0)
                else:
                    keep = oh[tr, tc] >= val
                    a1_, a2, a3, a4, a5 = trap_union(oh[tr, tc], oc[tr, tc], ok[tr, tc],
                                                     os_[tr, tc], val, nc, kq, sq)
                    oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = a1_, a2, a3, a4
                    if not keep:
                        nox[tr, tc], noy[tr, tc] = fx - (tc + v0), fy - (tr + w0)
                    if a5 > ob[tr, tc]:
                        ob[tr, tc] = a5
    if outside:
        return False
    h[w0:w1, v0:v1], c[w0:w1, v0:v1], k[w0:w1, v0:v1], s[w0:w1, v0:v1] = oh, oc, ok, os_
    b[w0:w1, v0:v1], ox[w0:w1, v0:v1], oy[w0:w1, v0:v1] = ob, nox, noy
    return True


@njit(cache=True)
def _shift2(h, c, k, s, h2, c2, k2, s2, b, ox, oy, rows, cols, cs, dx, dy, dth, h_floor,
            r0, r1, c0, c1, w0, w1, v0, v1):  # noqa: ANN001, ANN202
    """``_shift`` for two hypotheses per cell: both slots move, each along its own headings,
    and land by :func:`~fuzzyseg_cli.grid.belief.insert2` (a disjoint one keeps the second
    slot instead of becoming the bias)."""
    oh, oc = h[w0:w1, v0:v1].copy(), c[w0:w1, v0:v1].copy()
    ok, os_ = k[w0:w1, v0:v1].copy(), s[w0:w1, v0:v1].copy()
    nox, noy = ox[w0:w1, v0:v1].copy(), oy[w0:w1, v0:v1].copy()
    oh2, oc2 = h2[w0:w1, v0:v1].copy(), c2[w0:w1, v0:v1].copy()
    ok2, os2 = k2[w0:w1, v0:v1].copy(), s2[w0:w1, v0:v1].copy()
    ob = b[w0:w1, v0:v1].copy()
    a0, a1, e0, e1 = r0 - w0, r1 - w0, c0 - v0, c1 - v0
    oh[a0:a1, e0:e1] = h_floor
    oc[a0:a1, e0:e1] = 0.0
    ok[a0:a1, e0:e1] = FULL
    os_[a0:a1, e0:e1] = FULL
    oh2[a0:a1, e0:e1] = 0.0
    nox[a0:a1, e0:e1] = 0.0
    noy[a0:a1, e0:e1] = 0.0
    dist = math.hypot(dx, dy)
    outside = False  # a target outside the block: nothing is written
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
                    if tr < w0 or tr >= w1 or tc < v0 or tc >= v1:
                        outside = True
                        continue
                    ex, ey = fx - tc, fy - tr
                    tr -= w0
                    tc -= v0
                    t1 = oh[tr, tc]
                    if t1 <= h_floor:
                        oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = val, nc, kq, sq
                        nox[tr, tc], noy[tr, tc] = ex, ey
                        continue
                    same = overlaps(oc[tr, tc], ok[tr, tc], os_[tr, tc], nc, kq, sq)
                    if same and n == 1 and val > t1:
                        # a sharper single move replaces the slot it overlaps (as ``_shift``)
                        oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = val, nc, kq, sq
                        nox[tr, tc], noy[tr, tc] = ex, ey
                        if oh2[tr, tc] > 0.0 and overlaps(nc, kq, sq, oc2[tr, tc],
                                                          ok2[tr, tc], os2[tr, tc]):
                            oh2[tr, tc] = 0.0
                        continue
                    a = insert2(t1, oc[tr, tc], ok[tr, tc], os_[tr, tc], oh2[tr, tc],
                                oc2[tr, tc], ok2[tr, tc], os2[tr, tc], val, nc, kq, sq, 0.0)
                    if a[0] > t1:
                        nox[tr, tc], noy[tr, tc] = ex, ey
                    oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = a[0], a[1], a[2], a[3]
                    oh2[tr, tc], oc2[tr, tc], ok2[tr, tc], os2[tr, tc] = a[4], a[5], a[6], a[7]
                    if a[8] > ob[tr, tc]:
                        ob[tr, tc] = a[8]
    if outside:
        return False
    h[w0:w1, v0:v1], c[w0:w1, v0:v1], k[w0:w1, v0:v1], s[w0:w1, v0:v1] = oh, oc, ok, os_
    h2[w0:w1, v0:v1], c2[w0:w1, v0:v1], k2[w0:w1, v0:v1] = oh2, oc2, ok2
    s2[w0:w1, v0:v1], b[w0:w1, v0:v1] = os2, ob
    ox[w0:w1, v0:v1], oy[w0:w1, v0:v1] = nox, noy
    return True


@njit(cache=True)
def _dilate_rows2(h, c, k, s, h2, c2, k2, s2, ox, oy, radius, r0, r1, c0, c1
                  ):  # noqa: ANN001, ANN202
    """``_dilate_rows`` for two hypotheses: slot 1 takes the highest first hypothesis in
    reach; slot 2 the highest hypothesis in reach (either slot) disjoint from it."""
    cols = h.shape[1]
    oh, oc = h[r0:r1, c0:c1].copy(), c[r0:r1, c0:c1].copy()
    ok, os_ = k[r0:r1, c0:c1].copy(), s[r0:r1, c0:c1].copy()
    oh2, oc2 = h2[r0:r1, c0:c1].copy(), c2[r0:r1, c0:c1].copy()
    ok2, os2 = k2[r0:r1, c0:c1].copy(), s2[r0:r1, c0:c1].copy()
    nox, noy = ox[r0:r1, c0:c1].copy(), oy[r0:r1, c0:c1].copy()
    for r in range(r0, r1):
        i = r - r0
        for q in range(c0, c1):
            j = q - c0
            lo, hi = max(0, q - radius), min(cols, q + radius + 1)
            best = q
            for t in range(lo, hi):
                if h[r, t] > h[r, best]:
                    best = t
            bc, bk, bs = c[r, best], k[r, best], s[r, best]
            if best != q:
                oh[i, j], oc[i, j], ok[i, j], os_[i, j] = h[r, best], bc, bk, bs
                nox[i, j], noy[i, j] = 0.0, 0.0
            v2, w2, x2, y2 = 0.0, 0.0, 0.0, 0.0
            for t in range(lo, hi):
                if h[r, t] > v2 and t != best and not overlaps(bc, bk, bs, c[r, t], k[r, t],
                                                               s[r, t]):
                    v2, w2, x2, y2 = h[r, t], c[r, t], k[r, t], s[r, t]
                if h2[r, t] > v2 and not overlaps(bc, bk, bs, c2[r, t], k2[r, t], s2[r, t]):
                    v2, w2, x2, y2 = h2[r, t], c2[r, t], k2[r, t], s2[r, t]
            oh2[i, j], oc2[i, j], ok2[i, j], os2[i, j] = v2, w2, x2, y2
    h[r0:r1, c0:c1], c[r0:r1, c0:c1], k[r0:r1, c0:c1], s[r0:r1, c0:c1] = oh, oc, ok, os_
    h2[r0:r1, c0:c1], c2[r0:r1, c0:c1], k2[r0:r1, c0:c1] = oh2, oc2, ok2
    s2[r0:r1, c0:c1], ox[r0:r1, c0:c1], oy[r0:r1, c0:c1] = os2, nox, noy


@njit(cache=True)
def _dilate_rows(h, c, k, s, ox, oy, radius, r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """Flat grey-scale dilation along each row, in place, carrying the maximum's heading
    set; a cell that takes a neighbour's value is a new hypothesis at its own centre.
    Only cells in rows r0..r1-1, cols c0..c1-1 change (computed aside, written back)."""
    cols = h.shape[1]
    oh, oc = h[r0:r1, c0:c1].copy(), c[r0:r1, c0:c1].copy()
    ok, os_ = k[r0:r1, c0:c1].copy(), s[r0:r1, c0:c1].copy()
    nox, noy = ox[r0:r1, c0:c1].copy(), oy[r0:r1, c0:c1].copy()
    for r in range(r0, r1):
        i = r - r0
        for q in range(c0, c1):
            j = q - c0
            best = q
            for t in range(max(0, q - radius), min(cols, q + radius + 1)):
                if h[r, t] > h[r, best]:
                    best = t
            if best != q:
                oh[i, j], oc[i, j] = h[r, best], c[r, best]
                ok[i, j], os_[i, j] = k[r, best], s[r, best]
                nox[i, j], noy[i, j] = 0.0, 0.0
    h[r0:r1, c0:c1], c[r0:r1, c0:c1], k[r0:r1, c0:c1], s[r0:r1, c0:c1] = oh, oc, ok, os_
    ox[r0:r1, c0:c1], oy[r0:r1, c0:c1] = nox, noy


def _dilate(arrays: tuple[np.ndarray, ...], radius: int,
            window: tuple[int, int, int, int]) -> None:
    """The separable square dilation, in place: along rows, then along columns (on the
    transposed views). Six arrays (h, c, k, s, ox, oy): one hypothesis per cell; ten (slot 2
    after slot 1): two."""
    r0, r1, c0, c1 = window
    rows_pass = _dilate_rows if len(arrays) == 6 else _dilate_rows2
    rows_pass(*arrays, radius, r0, r1, c0, c1)
    # the columns: the rows pass on contiguous transposed copies of the rows within reach
    # (clipped at the grid's edges as the grid clips them), written back in place
    rows = arrays[0].shape[0]
    e0, e1 = max(0, r0 - radius), min(rows, r1 + radius)
    parts = tuple(np.ascontiguousarray(a[e0:e1, c0:c1].T) for a in arrays)
    rows_pass(*parts, radius, 0, c1 - c0, r0 - e0, r1 - e0)
    for a, p in zip(arrays, parts, strict=True):
        a[r0:r1, c0:c1] = p[:, r0 - e0:r1 - e0].T


@njit(cache=True)
def _widen(k, s, add_k, add_s, r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """Widen every heading trapezoid of rows r0..r1-1, cols c0..c1-1 (a full one stays
    full, so a cell outside that holds one is left alone). Returns the rectangle of the
    cells whose set is still not full: what the next call must cover."""
    d0, d1, e0, e1 = r1, r0, c1, c0
    for r in range(r0, r1):
        kr, sr = k[r], s[r]
        for q in range(c0, c1):
            if kr[q] < FULL:
                kr[q], sr[q] = _widened(kr[q], sr[q], add_k, add_s)
        lo, hi = _unfull_span(kr, c0, c1)
        if lo < hi:
            d0, d1, e0, e1 = min(d0, r), r + 1, min(e0, lo), max(e1, hi)
    return d0, d1, e0, e1


@njit(cache=True)
def _widen2(h, c, k, s, h2, c2, k2, s2, add_k, add_s, r0, r1, c0, c1
            ):  # noqa: ANN001, ANN202
    """``_widen`` for two hypotheses per cell, then ``_tidy2`` of each cell. A second slot's
    set is only ever read while its height is positive (a slot that becomes non-empty gets
    its set written with its height), so an empty one is not widened: a cell outside the
    rectangle with a full first set then has an empty second slot (the two would overlap
    and merge) and neither step changes it. Returns the rectangle of the cells whose first
    set is not full, and that of the cells whose slots the tidying changed."""
    d0, d1, e0, e1 = r1, r0, c1, c0
    g0, g1, g2, g3 = r1, r0, c1, c0
    for r in range(r0, r1):
        kr, sr, h2r, k2r, s2r = k[r], s[r], h2[r], k2[r], s2[r]
        for q in range(c0, c1):
            if kr[q] < FULL:
                kr[q], sr[q] = _widened(kr[q], sr[q], add_k, add_s)
        for q in range(c0, c1):
            if h2r[q] > 0.0:
                if k2r[q] < FULL:
                    k2r[q], s2r[q] = _widened(k2r[q], s2r[q], add_k, add_s)
                if _tidy_cell(h, c, k, s, h2, c2, k2, s2, r, q):
                    g0, g1, g2, g3 = min(g0, r), max(g1, r + 1), min(g2, q), max(g3, q + 1)
        lo, hi = _unfull_span(kr, c0, c1)
        if lo < hi:
            d0, d1, e0, e1 = min(d0, r), r + 1, min(e0, lo), max(e1, hi)
    return (d0, d1, e0, e1), (g0, g1, g2, g3)


@njit(cache=True, inline="always")
def _unfull_span(kr, c0, c1):  # noqa: ANN001, ANN202
    """First and one past the last col of c0..c1-1 whose set is not full (lo ≥ hi: none)."""
    lo, hi = c1, c0
    for q in range(c0, c1):
        if kr[q] < FULL:
            lo = q
            break
    for q in range(c1 - 1, lo, -1):
        if kr[q] < FULL:
            hi = q + 1
            break
    if lo < c1 and hi <= lo:
        hi = lo + 1
    return lo, hi


@njit(cache=True, inline="always")
def _widened(k, s, add_k, add_s):  # noqa: ANN001, ANN202
    kk = k + add_k
    ss = max(s + add_s, kk)
    if kk >= FULL:
        kk, ss = FULL, FULL
    return kk, min(ss, FULL)


@njit(cache=True, inline="always")
def _tidy_cell(h, c, k, s, h2, c2, k2, s2, r, q):  # noqa: ANN001, ANN202
    """Keep the two slots of one cell as the belief reads them: slot 2 lower, disjoint from
    slot 1 (widening may make them overlap: then they merge). True when the slots changed."""
    if overlaps(c[r, q], k[r, q], s[r, q], c2[r, q], k2[r, q], s2[r, q]):
        a, b, d, e, _ = trap_union(h[r, q], c[r, q], k[r, q], s[r, q], h2[r, q], c2[r, q],
                                   k2[r, q], s2[r, q])
        h[r, q], c[r, q], k[r, q], s[r, q] = a, b, d, e
        h2[r, q] = 0.0
        return True
    if h2[r, q] > h[r, q]:
        h[r, q], c[r, q], k[r, q], s[r, q], h2[r, q], c2[r, q], k2[r, q], s2[r, q] = (
            h2[r, q], c2[r, q], k2[r, q], s2[r, q], h[r, q], c[r, q], k[r, q], s[r, q])
        return True
    return False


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
    # every target lies within the increment plus one cell of its source (the sub-cell
    # offsets are within half a cell): only that block changes
    reach = int(math.ceil(dist / cs)) + 2
    block = (max(0, r0 - reach), min(rows, r1 + reach), max(0, c0 - reach), min(cols, c1 + reach))
    paper = config.belief == "paper"
    hf = float(config.height_floor)
    if paper:
        arrays = (grid.height, grid.heading, grid.core, grid.support, grid.offset_x,
                  grid.offset_y)
        args = (grid.height, grid.heading, grid.core, grid.support, grid.bias, grid.offset_x,
                grid.offset_y, rows, cols, cs, dx, dy, dth, hf, r0, r1, c0, c1)
        if not _shift(*args, *block):
            _shift(*args, 0, rows, 0, cols)
            block = (0, rows, 0, cols)
    else:
        arrays = (grid.height, grid.heading, grid.core, grid.support, grid.height2,
                  grid.heading2, grid.core2, grid.support2, grid.offset_x, grid.offset_y)
        args = (grid.height, grid.heading, grid.core, grid.support, grid.height2,
                grid.heading2, grid.core2, grid.support2, grid.bias, grid.offset_x,
                grid.offset_y, rows, cols, cs, dx, dy, dth, hf, r0, r1, c0, c1)
        if not _shift2(*args, *block):
            _shift2(*args, 0, rows, 0, cols)
            block = (0, rows, 0, cols)
    if radius >= 1:
        _dilate(arrays, radius, (r0, r1, c0, c1))
    # the heading widening: every cell whose set is not full (outside the moved block,
    # those of grid.unfull, kept up to date by predict and update)
    wide = (0, rows, 0, cols) if grid.unfull is None else _union(block, grid.unfull)
    widen_live(grid, block)  # heights and biases changed in the block only
    if paper:
        rect = _widen(grid.core, grid.support, add_k, add_s, *wide)
    else:
        rect, tidied = _widen2(grid.height, grid.heading, grid.core, grid.support,
                               grid.height2, grid.heading2, grid.core2, grid.support2, add_k,
                               add_s, *wide)
        widen_live(grid, tidied)  # and where the two slots merged or swapped
    grid.unfull = rect
    grid.blur_debt = debt


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]
           ) -> tuple[int, int, int, int]:
    """The bounding rectangle of two (half-open) rectangles; an empty one (r0 ≥ r1 or
    c0 ≥ c1) adds nothing."""
    if b[0] >= b[1] or b[2] >= b[3]:
        return a
    if a[0] >= a[1] or a[2] >= a[3]:
        return b
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])
