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
def _shift2_rows(h, c, k, s, h2, c2, k2, s2, b, ox, oy, oh, oc, ok, os_, oh2, oc2, ok2, os2,
                 ob, nox, noy, skip, fill, rows, cols, cs, dx, dy, dth, h_floor, r0, r1, c0,
                 c1, w0, w1, v0, v1, q0, q1):  # noqa: ANN001, ANN202
    """The moves of ``_shift2`` from the source rows q0..q1-1 (of the moved rectangle rows
    r0..r1-1, cols c0..c1-1) into the block copies ``oh``… (rows w0..w1-1, cols v0..v1-1).
    Sources marked in ``skip`` land only on targets marked in ``fill`` (both over the moved
    rectangle), whose results ``_fill_uniform`` writes: landings there are left out.
    A full heading set's samples are those of the last such source with the same heading
    centre and sub-cell offset (``_ring_table``) when every one lands the same whole-cell
    step from any source. Returns True when a target falls outside the block."""
    dist = math.hypot(dx, dy)
    outside = False
    use = skip.shape[0] > 0
    nf = 1
    if FULL * dist > 0.25 * cs:
        nf = int(math.ceil(2.0 * FULL * dist / (0.5 * cs))) + 1
    tx, ty = np.empty(nf, np.int64), np.empty(nf, np.int64)
    tsx, tsy = np.empty(nf), np.empty(nf)
    key_c, key_x, key_y, exact = np.nan, np.nan, np.nan, False
    for r in range(q0, q1):
        for q in range(c0, c1):
            if use and skip[r - r0, q - c0]:
                continue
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
                if kq >= FULL:
                    x, y = float(ox[r, q]), float(oy[r, q])
                    if cq != key_c or x != key_x or y != key_y:
                        key_c, key_x, key_y = cq, x, y
                        exact = _ring_table(cq, x, y, dx, dy, cs, tx, ty, tsx, tsy)
                    if exact:  # every sample carries the whole height (μ = 1)
                        outside |= _full_moves(oh, oc, ok, os_, oh2, oc2, ok2, os2, ob, nox,
                                               noy, skip, fill, r, q, x, y, hq * 1.0, nc, kq,
                                               sq, tx, ty, tsx, tsy, h_floor, rows, cols, r0,
                                               r1, c0, c1, w0, w1, v0, v1)
                        continue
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
                    if use and r0 <= tr < r1 and c0 <= tc < c1 and fill[tr - r0, tc - c0]:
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
    return outside


@njit(cache=True)
def _full_moves(oh, oc, ok, os_, oh2, oc2, ok2, os2, ob, nox, noy, skip, fill, r, q, x, y, val,
                nc, kq, sq, tx, ty, tsx, tsy, h_floor, rows, cols, r0, r1, c0, c1, w0, w1, v0,
                v1):  # noqa: ANN001, ANN202
    """``_shift2_rows``' moves of the full heading set ``val``·T(nc, kq, sq) of source
    (r, q), sub-cell offset (x, y), by the samples of ``_ring_table``; True when a target
    falls outside the block."""
    use = skip.shape[0] > 0
    outside = False
    n = len(tx)
    for i in range(n):
        tc, tr = q + tx[i], r + ty[i]
        if tr < 0 or tr >= rows or tc < 0 or tc >= cols:
            continue
        if tr < w0 or tr >= w1 or tc < v0 or tc >= v1:
            outside = True
            continue
        if use and r0 <= tr < r1 and c0 <= tc < c1 and fill[tr - r0, tc - c0]:
            continue
        ex, ey = (q + x + tsx[i]) - tc, (r + y + tsy[i]) - tr
        tr -= w0
        tc -= v0
        t1 = oh[tr, tc]
        if t1 <= h_floor:
            oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = val, nc, kq, sq
            nox[tr, tc], noy[tr, tc] = ex, ey
            continue
        same = overlaps(oc[tr, tc], ok[tr, tc], os_[tr, tc], nc, kq, sq)
        if same and n == 1 and val > t1:
            oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = val, nc, kq, sq
            nox[tr, tc], noy[tr, tc] = ex, ey
            if oh2[tr, tc] > 0.0 and overlaps(nc, kq, sq, oc2[tr, tc], ok2[tr, tc],
                                              os2[tr, tc]):
                oh2[tr, tc] = 0.0
            continue
        a = insert2(t1, oc[tr, tc], ok[tr, tc], os_[tr, tc], oh2[tr, tc], oc2[tr, tc],
                    ok2[tr, tc], os2[tr, tc], val, nc, kq, sq, 0.0)
        if a[0] > t1:
            nox[tr, tc], noy[tr, tc] = ex, ey
        oh[tr, tc], oc[tr, tc], ok[tr, tc], os_[tr, tc] = a[0], a[1], a[2], a[3]
        oh2[tr, tc], oc2[tr, tc], ok2[tr, tc], os2[tr, tc] = a[4], a[5], a[6], a[7]
        if a[8] > ob[tr, tc]:
            ob[tr, tc] = a[8]
    return outside


@njit(cache=True, inline="always")
def _ring_table(cq, ox, oy, dx, dy, cs, tx, ty, tsx, tsy):  # noqa: ANN001, ANN202
    """The samples of a full heading set at centre ``cq`` with sub-cell offset (ox, oy)
    (``_shift2_rows``): per sample its whole-cell col and row steps ``tx``, ``ty`` and its
    col and row moves ``tsx``, ``tsy`` [cells]; True when every sample lands that whole-cell
    step from any source (no move within 1e-7 of a rounding boundary)."""
    n = len(tx)
    width = FULL
    exact = abs(ox) <= 1.0 and abs(oy) <= 1.0
    for i in range(n):
        th = cq if n == 1 else cq - width + 2.0 * width * i / (n - 1)
        ct, st = math.cos(th), math.sin(th)
        sx = (ct * dx - st * dy) / cs
        sy = (st * dx + ct * dy) / cs
        ux, uy = ox + sx + 0.5, oy + sy + 0.5
        if (abs(ux - math.floor(ux + 0.5)) < 1e-7 or abs(uy - math.floor(uy + 0.5)) < 1e-7
                or abs(sx) > 1e6 or abs(sy) > 1e6):
            exact = False
        tx[i], ty[i] = int(math.floor(ux)), int(math.floor(uy))
        tsx[i], tsy[i] = sx, sy
    return exact


@njit(cache=True, inline="always")
def _ring(cq, ox, oy, dx, dy, cs):  # noqa: ANN001, ANN202
    """Where a full heading set at heading centre ``cq`` with sub-cell offset (ox, oy)
    moves (``_shift2_rows``' samples): the number of samples, the sample that lands first
    on a target all of whose sources are alike (the one from the source earliest in
    row-major order: largest row step, then largest col step, then first), its whole-cell
    col and row steps and its col and row moves [cells], and whether every sample lands the
    same whole-cell step away from any source (no move within 1e-7 of a rounding
    boundary)."""
    dist = math.hypot(dx, dy)
    width = FULL
    n = 1
    if width * dist > 0.25 * cs:
        n = int(math.ceil(2.0 * width * dist / (0.5 * cs))) + 1
    best, bx, by, sx_, sy_ = -1, 0, 0, 0.0, 0.0
    exact = True
    for i in range(n):
        th = cq if n == 1 else cq - width + 2.0 * width * i / (n - 1)
        ct, st = math.cos(th), math.sin(th)
        sx = (ct * dx - st * dy) / cs
        sy = (st * dx + ct * dy) / cs
        ux, uy = ox + sx + 0.5, oy + sy + 0.5
        if (abs(ux - math.floor(ux + 0.5)) < 1e-7 or abs(uy - math.floor(uy + 0.5)) < 1e-7
                or abs(sx) > 1e6 or abs(sy) > 1e6):
            exact = False
        tx, ty = int(math.floor(ux)), int(math.floor(uy))
        if best < 0 or ty > by or (ty == by and tx > bx):
            best, bx, by, sx_, sy_ = i, tx, ty, sx, sy
    return n, best, bx, by, sx_, sy_, exact and abs(ox) <= 1.0 and abs(oy) <= 1.0


@njit(cache=True)
def _uniform_masks(h, c, k, s, h2, b, ox, oy, h_floor, dx, dy, cs, reach, r0, r1, c0, c1,
                   fill, skip):  # noqa: ANN001, ANN202
    """For ``_shift2``'s moved rectangle rows r0..r1-1, cols c0..c1-1: ``fill``, the cells
    every cell within ``reach`` of which (all inside the rectangle) is a plain full heading
    set alike (one hypothesis above its bias, full set, the same height, heading centre
    and sub-cell offset, moving the same whole-cell steps from anywhere); and ``skip``, the
    cells every cell within ``reach`` of which is in ``fill``. Every move landing on a
    ``fill`` cell comes from a plain cell like it (moves land within ``reach``), so its
    result is known (``_fill_uniform``); a ``skip`` cell lands on ``fill`` cells only.
    Both are marked in the given masks (all False, the rectangle's shape); returns the
    number of ``fill`` cells (0: use neither)."""
    nr, nc_ = r1 - r0, c1 - c0
    f32full = np.float32(FULL)
    plain = np.zeros((nr, nc_), np.bool_)
    many = 0
    for r in range(r0, r1):
        for q in range(c0, c1):
            hq = h[r, q]
            if (k[r, q] == f32full and s[r, q] == f32full and hq > b[r, q] and hq > h_floor
                    and (h2[r, q] <= b[r, q] or h2[r, q] <= h_floor)):
                plain[r - r0, q - c0] = True
                many += 1
    if many < (2 * reach + 1) ** 2:  # no cell can be in ``fill``
        return 0
    # rows: cells whose row neighbours within reach are plain and alike
    run = np.zeros((nr, nc_), np.int32)  # length of the alike run ending here (from the left)
    ahead = np.zeros((nr, nc_), np.int32)  # ... and starting here (to the right)
    for i in range(nr):
        r = r0 + i
        for j in range(nc_):
            if plain[i, j]:
                q = c0 + j
                if j > 0 and plain[i, j - 1] and _alike(h, c, ox, oy, r, q - 1, r, q):
                    run[i, j] = run[i, j - 1] + 1
                else:
                    run[i, j] = 1
        for j in range(nc_ - 1, -1, -1):
            if plain[i, j]:
                q = c0 + j
                if (j < nc_ - 1 and plain[i, j + 1]
                        and _alike(h, c, ox, oy, r, q + 1, r, q)):
                    ahead[i, j] = ahead[i, j + 1] + 1
                else:
                    ahead[i, j] = 1
    row_ok = np.zeros((nr, nc_), np.bool_)
    for i in range(nr):
        for j in range(nc_):
            row_ok[i, j] = run[i, j] > reach and ahead[i, j] > reach
    # cols: and so are the rows within reach, alike this one
    count = 0
    for j in range(nc_):
        q = c0 + j
        up = 0
        for i in range(nr):
            r = r0 + i
            if row_ok[i, j] and up > 0 and _alike(h, c, ox, oy, r - 1, q, r, q):
                up += 1
            elif row_ok[i, j]:
                up = 1
            else:
                up = 0
            run[i, j] = up
        down = 0
        for i in range(nr - 1, -1, -1):
            r = r0 + i
            if row_ok[i, j] and down > 0 and _alike(h, c, ox, oy, r + 1, q, r, q):
                down += 1
            elif row_ok[i, j]:
                down = 1
            else:
                down = 0
            if run[i, j] > reach and down > reach:
                fill[i, j] = True
                count += 1
    # every fill cell's samples must land the same whole-cell steps from any source (the
    # fill cells of one region share their heading centre and offset: few to check)
    last, lx, ly = np.nan, np.nan, np.nan
    for i in range(nr):
        for j in range(nc_):
            if fill[i, j]:
                r, q = r0 + i, c0 + j
                cq, x, y = float(c[r, q]), float(ox[r, q]), float(oy[r, q])
                if cq != last or x != lx or y != ly:
                    last, lx, ly = cq, x, y
                    if not _ring(cq, x, y, dx, dy, cs)[6]:
                        return 0
    _erode(fill, reach, skip)
    return count


@njit(cache=True, inline="always")
def _alike(h, c, ox, oy, r, q, t, u):  # noqa: ANN001, ANN202
    return (h[r, q] == h[t, u] and c[r, q] == c[t, u] and ox[r, q] == ox[t, u]
            and oy[r, q] == oy[t, u])


@njit(cache=True)
def _erode(m, reach, out):  # noqa: ANN001, ANN202
    """Mark in ``out`` (all False) the cells of ``m`` all of whose cells within ``reach``
    (Chebyshev) are in ``m``."""
    nr, nc_ = m.shape
    a = np.zeros((nr, nc_), np.bool_)
    for i in range(nr):
        run = 0
        for j in range(nc_):
            run = run + 1 if m[i, j] else 0
            if run > 2 * reach:
                a[i, j - reach] = True
    for j in range(nc_):
        run = 0
        for i in range(nr):
            run = run + 1 if a[i, j] else 0
            if run > 2 * reach:
                out[i - reach, j] = True


@njit(cache=True)
def _fill_uniform(h, c, k, s, ox, oy, oh, oc, ok, os_, oh2, nox, noy, fill, dx, dy, dth, cs,
                  r0, c0, w0, v0):  # noqa: ANN001, ANN202
    """The result of ``_shift2_rows`` on the ``fill`` cells (``_uniform_masks``): every
    move landing there carries the cell's own height and full set (the heading turned by
    ``dth``), the second slot stays empty and the bias as it was; the sub-cell offset is
    that of the first landing (``_ring``)."""
    nr, nc_ = fill.shape
    last, lx, ly = np.nan, np.nan, np.nan
    bx, by, sx, sy = 0, 0, 0.0, 0.0
    for i in range(nr):
        for j in range(nc_):
            if not fill[i, j]:
                continue
            r, q = r0 + i, c0 + j
            cq, x, y = float(c[r, q]), float(ox[r, q]), float(oy[r, q])
            if cq != last or x != lx or y != ly:
                last, lx, ly = cq, x, y
                _, _, bx, by, sx, sy, _ = _ring(cq, x, y, dx, dy, cs)
            tr, tc = r - w0, q - v0
            oh[tr, tc], oc[tr, tc] = h[r, q], wrap(cq + dth)
            ok[tr, tc], os_[tr, tc] = k[r, q], s[r, q]
            oh2[tr, tc] = 0.0
            # the first landing's source: (r - by, q - bx), offset as this cell's
            nox[tr, tc] = ((q - bx) + ox[r, q] + sx) - q
            noy[tr, tc] = ((r - by) + oy[r, q] + sy) - r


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
    # each row's result reads only that row: the rows go in chunks (a signal handler runs
    # between compiled calls)
    step = max(1, _CHUNK // (4 * (2 * radius + 1) * max(c1 - c0, r1 - r0, 1)))
    for q0 in range(r0, r1, step):
        rows_pass(*arrays, radius, q0, min(r1, q0 + step), c0, c1)
    # the columns: the rows pass on contiguous transposed copies of the rows within reach
    # (clipped at the grid's edges as the grid clips them), written back in place
    rows = arrays[0].shape[0]
    e0, e1 = max(0, r0 - radius), min(rows, r1 + radius)
    parts = tuple(np.ascontiguousarray(a[e0:e1, c0:c1].T) for a in arrays)
    for q0 in range(0, c1 - c0, step):
        rows_pass(*parts, radius, q0, min(c1 - c0, q0 + step), r0 - e0, r1 - e0)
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
        if not _shift2(grid, dx, dy, dth, hf, (r0, r1, c0, c1), block, reach):
            block = (0, rows, 0, cols)
            _shift2(grid, dx, dy, dth, hf, (r0, r1, c0, c1), block, reach)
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


_CHUNK = 2_000_000  # samples (moves of one heading) per compiled call: a SIGTERM waits
#   for at most one call (~0.1 s)
_UNIFORM_MIN = 10_000  # cells: a moved rectangle this large is searched for uniform regions


def _shift2(grid: PossibilityGrid, dx: float, dy: float, dth: float, h_floor: float,
            rect: tuple[int, int, int, int], block: tuple[int, int, int, int], reach: int
            ) -> bool:
    """Move the two-hypothesis belief's cells of ``rect`` (rows r0..r1-1, cols c0..c1-1)
    by the increment ``(dx, dy)`` [m] and turn ``dth`` [rad], in place; every target must
    lie in ``block``, which is computed aside and written back (cells outside keep what
    they hold). Returns False, changing nothing, when a target falls outside ``block``.

    Regions of alike full heading sets (total ignorance: every cell the same height, any
    heading, ``_uniform_masks``) move onto themselves: their inner cells are written
    directly. The source rows are moved in chunks of about ``_CHUNK`` samples, so that a
    signal handler runs between compiled calls."""
    r0, r1, c0, c1 = rect
    w0, w1, v0, v1 = block
    src = (grid.height, grid.heading, grid.core, grid.support, grid.height2, grid.heading2,
           grid.core2, grid.support2, grid.bias, grid.offset_x, grid.offset_y)
    h, c, k, s, h2, c2, k2, s2, b, ox, oy = src
    rows, cols = h.shape
    cs = grid.cell_size
    (oh, oc, ok, os_, oh2, oc2, ok2, os2, ob, nox, noy) = (
        a[w0:w1, v0:v1].copy() for a in (h, c, k, s, h2, c2, k2, s2, b, ox, oy))
    moved = (slice(r0 - w0, r1 - w0), slice(c0 - v0, c1 - v0))
    oh[moved], oc[moved], ok[moved], os_[moved] = h_floor, 0.0, FULL, FULL
    oh2[moved], nox[moved], noy[moved] = 0.0, 0.0, 0.0
    if r0 >= r1 or c0 >= c1:
        return True
    none = np.zeros((0, 0), np.bool_)
    fill, skip = none, none
    if (r1 - r0) * (c1 - c0) >= _UNIFORM_MIN:
        # (the masks are allocated here: a compiled call returns no new array, which a
        # signal handler raising while it is handed over could leave half-made)
        fill, skip = (np.zeros((r1 - r0, c1 - c0), np.bool_) for _ in range(2))
        count = _uniform_masks(h, c, k, s, h2, b, ox, oy, h_floor, dx, dy, cs, reach, r0, r1,
                               c0, c1, fill, skip)
        if count == 0:
            fill, skip = none, none
    dist = math.hypot(dx, dy)
    per_cell = 2.0 * (math.ceil(2.0 * FULL * dist / (0.5 * cs)) + 1)  # samples, at most
    step = max(1, int(_CHUNK / (per_cell * (c1 - c0))))
    for q0 in range(r0, r1, step):
        if _shift2_rows(h, c, k, s, h2, c2, k2, s2, b, ox, oy, oh, oc, ok, os_, oh2, oc2,
                        ok2, os2, ob, nox, noy, skip, fill, rows, cols, cs, dx, dy, dth,
                        h_floor, r0, r1, c0, c1, w0, w1, v0, v1, q0, min(r1, q0 + step)):
            return False
    if fill.size:
        _fill_uniform(h, c, k, s, ox, oy, oh, oc, ok, os_, oh2, nox, noy, fill, dx, dy, dth,
                      cs, r0, c0, w0, v0)
    for a, o in zip(src, (oh, oc, ok, os_, oh2, oc2, ok2, os2, ob, nox, noy), strict=True):
        a[w0:w1, v0:v1] = o
    return True


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]
           ) -> tuple[int, int, int, int]:
    """The bounding rectangle of two (half-open) rectangles; an empty one (r0 ≥ r1 or
    c0 ≥ c1) adds nothing."""
    if b[0] >= b[1] or b[2] >= b[3]:
        return a
    if a[0] >= a[1] or a[2] >= a[3]:
        return b
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])
