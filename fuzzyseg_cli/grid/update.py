"""The product update G = G' ⊗ S(·|r) (docs/method.md §5, eq. 14), and when to apply it.

Per cell, with the belief ``π = max(b, h·μ_T)`` and the observation
``S = max(f, s·μ_S)`` (``f`` = the sensor model's floor), the product has three
candidate parts that one trapezoid can hold:

1. ``h·s·H`` with the outer envelope of ``T ∩ S`` (``H`` its height) — pose and heading match;
2. ``h·f`` with ``T`` — the observation is not explained here;
3. ``b·s`` with ``S`` — the heading was unknown (bias) and the observation matches.

The higher of 1 and 2 becomes the new (height, trapezoid); part 3 widens it to the envelope
when its heading set overlaps and it reaches half that height; what does not fit (and
``b·f``) goes into the bias, so nothing the exact product allows is ruled out. Then the
grid is normalised so the highest cell is 1; the share the normalisation removed
(``1 − max``, the conflict between the observation and the belief) is carried into the
bias (times ``conflict_to_bias``).
An observation that matches nothing therefore leaves the heights as they were and raises
the bias: it never wipes the grid. ``bias_floor`` keeps every cell recoverable.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..config import GridConfig
from .belief import FULL, PossibilityGrid, insert2, trap_intersect, trap_union, widen_live, wrap
from .estimate import best_in_box, tracked_box, tracked_share
from .observe import ObservedRows, Observer, SensorModel, _sensor_model


@njit(cache=True)
def _marks(cells, cols, r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """Which cells of the window (rows r0..r1-1, cols c0..c1-1) the observation touches, and
    whether every touched cell lies in the window and is touched once (then a cell's product
    computed before the untouched cells are scaled is its product after: both read only
    the cell itself)."""
    mark = np.zeros((max(r1 - r0, 0), max(c1 - c0, 0)), np.bool_)
    once = True
    for i in range(len(cells)):
        r, q = cells[i] // cols, cells[i] % cols
        if r0 <= r < r1 and c0 <= q < c1:
            once = once and not mark[r - r0, q - c0]
            mark[r - r0, q - c0] = True
        else:
            once = False
    return mark, once


@njit(cache=True)
def _cell_product(hq, cq, kq, sq, bq, sh, sc, sk, ss_, low, f, kmin, smin):  # noqa: ANN001, ANN202
    """The product of one cell's belief with S(·|r) there: ``(h, c, k, s, b)``."""
    fq = max(f, low)  # this cell's floor of S: headings of dropped hypotheses
    H, ci, ki, si = trap_intersect(cq, kq, sq, sc, sk, ss_)
    # repeated intersections would shrink the heading set to a point (the same walls are
    # seen again and again): it keeps a minimum width, as tρ keeps a floor
    ki = min(max(ki, kmin), FULL)
    si = min(max(si, smin, ki), FULL)
    c1 = hq * sh * H
    c2 = hq * fq
    c3 = bq * sh
    # c2 holds the cell's own heading set T ⊇ T ∩ S: when it is higher it covers part 1;
    # when part 1 is higher, part 2 (the observation's floor on T) is the lower of two
    # products that both keep T's headings and is absorbed into the trapezoid's height
    # ordering rather than into the bias (the bias means "every heading").
    if c1 >= c2:
        hh, cc, kk, ss = c1, ci, ki, si
    else:
        hh, cc, kk, ss = c2, cq, kq, sq
    rest = 0.0
    # part 3 widens the trapezoid when its headings overlap and it is comparable;
    # otherwise it goes into the bias
    over = (kk >= FULL or sk >= FULL or abs(wrap(sc - cc)) < ss + ss_)
    if over and c3 >= 0.5 * hh:
        u0, u1, u2, u3, _ = trap_union(hh, cc, kk, ss, c3, sc, sk, ss_)
        hh, cc, kk, ss = u0, u1, u2, u3
    else:
        rest = c3
    return hh, cc, kk, ss, max(bq * fq, rest)


@njit(cache=True)
def _slot_product(hq, cq, kq, sq, sh, sc, sk, ss_, kmin, smin):  # noqa: ANN001, ANN202
    """Part 1 of one belief hypothesis with one observation hypothesis: ``(h, c, k, s)``."""
    if hq <= 0.0 or sh <= 0.0:
        return 0.0, cq, kq, sq
    H, ci, ki, si = trap_intersect(cq, kq, sq, sc, sk, ss_)
    ki = min(max(ki, kmin), FULL)
    si = min(max(si, smin, ki), FULL)
    return hq * sh * H, ci, ki, si


@njit(cache=True)
def _cell_product2(hq, cq, kq, sq, h2, c2, k2, s2, bq, sh, sc, sk, ss_, t1, u1, v1, w1,
                   low, f, kmin, smin):  # noqa: ANN001, ANN202
    """``_cell_product`` with two hypotheses in the cell (``hq``…, ``h2``…) and in the
    observation (``sh``…, ``t1``…): each belief hypothesis keeps its matches with either
    observation hypothesis that beat its floor (or the floor on its own set); the bias
    keeps the observation's sets as candidates. All go into two slots by ``insert2``;
    what does not fit goes into the bias. Returns ``(h, c, k, s, h2, c2, k2, s2, b)``."""
    fq = max(f, low)
    o = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    rest = bq * fq
    for slot in range(2):
        if slot == 0:
            h, c, k, s = hq, cq, kq, sq
        else:
            h, c, k, s = h2, c2, k2, s2
        if h <= 0.0:
            continue
        floor = h * fq
        m1 = _slot_product(h, c, k, s, sh, sc, sk, ss_, kmin, smin)
        m2 = _slot_product(h, c, k, s, t1, u1, v1, w1, kmin, smin)
        if m1[0] < floor and m2[0] < floor:
            o = insert2(o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], floor, c, k, s, 0.0)
            rest = max(rest, o[8])
            continue
        if m1[0] >= floor:
            o = insert2(o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7],
                        m1[0], m1[1], m1[2], m1[3], 0.0)
            rest = max(rest, o[8])
        if m2[0] >= floor:
            o = insert2(o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7],
                        m2[0], m2[1], m2[2], m2[3], 0.0)
            rest = max(rest, o[8])
    # part 3: the bias (every heading) times each observation hypothesis
    if sh > 0.0:
        o = insert2(o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], bq * sh, sc, sk, ss_, 0.5)
        rest = max(rest, o[8])
    if t1 > 0.0:
        o = insert2(o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], bq * t1, u1, v1, w1, 0.5)
        rest = max(rest, o[8])
    return o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], rest


@njit(cache=True)
def _update2(h, c, k, s, h2, c2, k2, s2, b, cells, oh, oc, ok, os_, oh2, oc2, ok2, os2, low,
             f, h_floor, b_floor, conflict, gate, cols, r0, r1, c0, c1, kmin, smin
             ):  # noqa: ANN001, ANN202
    """``_update`` with two hypotheses per cell (``grid.belief = "hypotheses"``): its dry
    pass :func:`_dry2`, then, when the peak reaches ``gate``, its write pass :func:`_write2`.
    Returns ``(m, applied)``: the peak used for the normalisation (the dry pass's peak when
    refused)."""
    m, mark, once, prod = _dry2(h, c, k, s, h2, c2, k2, s2, b, cells, oh, oc, ok, os_, oh2,
                                oc2, ok2, os2, low, f, cols, r0, r1, c0, c1, kmin, smin,
                                np.empty((9, 0), np.float32))
    if m < gate:
        return m, False
    mm = _write2(h, c, k, s, h2, c2, k2, s2, b, cells, oh, oc, ok, os_, oh2, oc2, ok2, os2,
                 low, f, h_floor, b_floor, conflict, cols, r0, r1, c0, c1, kmin, smin, m,
                 mark, once, prod)
    return mm, True


@njit(cache=True)
def _update(h, c, k, s, b, cells, oh, oc, ok, os_, low, f, h_floor, b_floor, conflict,
            gate, cols, r0, r1, c0, c1, kmin, smin):  # noqa: ANN001, ANN202
    """The product update restricted to the window rows r0..r1-1, cols c0..c1-1 (every
    cell outside it is negligible: h and b at most the window threshold)."""
    n = h.size
    mark, once = _marks(cells, cols, r0, r1, c0, c1)
    # dry pass: the highest possibility after the product, before normalisation
    m = 0.0
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            if not mark[r - r0, q - r * cols - c0] and h[q] * f > m:
                m = h[q] * f
    prod = np.empty((len(cells), 5))
    for i in range(len(cells)):
        q = cells[i]
        a = _cell_product(h[q], c[q], k[q], s[q], b[q], oh[i], oc[i], ok[i], os_[i], low[i], f,
                          kmin, smin)
        for j in range(5):
            prod[i, j] = a[j]
        if a[0] > m:
            m = a[0]
    if m < gate:
        return m, False  # the observation contradicts the whole belief: an outlier
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            if not mark[r - r0, q - r * cols - c0]:  # untouched cells: h·f, b·f
                h[q] = h[q] * f
                b[q] = b[q] * f
    for i in range(len(cells)):
        q = cells[i]
        if once:
            p = prod[i]
            h[q], c[q], k[q], s[q], b[q] = p[0], p[1], p[2], p[3], p[4]
            continue
        hh, cc, kk, ss, big = _cell_product(h[q], c[q], k[q], s[q], b[q], oh[i], oc[i], ok[i],
                                            os_[i], low[i], f, kmin, smin)
        h[q], c[q], k[q], s[q], b[q] = hh, cc, kk, ss, big
    if m <= 0.0:
        m = 1.0
    add = conflict * (1.0 - m)
    inv = 1.0 / m
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            h[q] = max(min(h[q] * inv, 1.0), h_floor)
            b[q] = max(min(max(b[q] * inv, add), 1.0), b_floor)
    if add > b_floor:  # the conflict raises the bias everywhere, window or not
        for q in range(n):
            if b[q] < add:
                b[q] = add
    return m, True


@njit(cache=True)
def _dry2(h, c, k, s, h2, c2, k2, s2, b, cells, oh, oc, ok, os_, oh2, oc2, ok2, os2, low, f,
          cols, r0, r1, c0, c1, kmin, smin, obuf):  # noqa: ANN001, ANN202
    """The dry pass of :func:`_update2`, writing nothing to the belief: ``(m, mark, once,
    prod)``, the product's peak before normalisation, the window's touched cells and whether
    each touched cell lies in the window and is touched once (:func:`_marks`), and each
    observed cell's product (:func:`_cell_product2`, 9 values, as float32: every consumer
    stores or rounds them to float32, the same digits).

    ``obuf`` (9, n) float32: the sensor model's rows ``oh``… themselves, or (9, 0). With
    ``once`` the products are written into it (row ``i`` of ``prod`` is its column ``i``,
    written after that column is read), since the write pass then reads only ``prod``: no
    new array per observation."""
    mark, once = _marks(cells, cols, r0, r1, c0, c1)
    m = 0.0
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            if not mark[r - r0, q - r * cols - c0] and h[q] * f > m:
                m = h[q] * f
    if once and obuf.shape[1] == len(cells):
        prod = obuf.T
    else:
        prod = np.empty((len(cells), 9), np.float32)
    for i in range(len(cells)):
        q = cells[i]
        a = _cell_product2(h[q], c[q], k[q], s[q], h2[q], c2[q], k2[q], s2[q], b[q],
                           oh[i], oc[i], ok[i], os_[i], oh2[i], oc2[i], ok2[i], os2[i],
                           low[i], f, kmin, smin)
        for j in range(9):
            prod[i, j] = a[j]
        if a[0] > m:
            m = a[0]
    return m, mark, once, prod


@njit(cache=True)
def _write2(h, c, k, s, h2, c2, k2, s2, b, cells, oh, oc, ok, os_, oh2, oc2, ok2, os2, low,
            f, h_floor, b_floor, conflict, cols, r0, r1, c0, c1, kmin, smin, m, mark, once,
            prod):  # noqa: ANN001, ANN202
    """The write pass of :func:`_update2` after its dry pass :func:`_dry2` (``m``, ``mark``,
    ``once``, ``prod``) let the observation in; the same values. With ``once`` each window
    cell is scaled (or takes its product) and normalised in one visit. Returns the peak
    used for the normalisation (1 when ``m`` ≤ 0)."""
    mm = m if m > 0.0 else 1.0
    add = conflict * (1.0 - mm)
    inv = 1.0 / mm
    if once:
        for r in range(r0, r1):
            for q in range(r * cols + c0, r * cols + c1):
                if not mark[r - r0, q - r * cols - c0]:
                    t, t2, tb = np.float32(h[q] * f), np.float32(h2[q] * f), np.float32(b[q] * f)
                    h[q] = max(min(t * inv, 1.0), h_floor)
                    h2[q] = min(t2 * inv, 1.0)
                    b[q] = max(min(max(tb * inv, add), 1.0), b_floor)
        for i in range(len(cells)):
            q = cells[i]
            p = prod[i]
            c[q], k[q], s[q], c2[q], k2[q], s2[q] = p[1], p[2], p[3], p[5], p[6], p[7]
            t, t2, tb = np.float32(p[0]), np.float32(p[4]), np.float32(p[8])
            h[q] = max(min(t * inv, 1.0), h_floor)
            h2[q] = min(t2 * inv, 1.0)
            b[q] = max(min(max(tb * inv, add), 1.0), b_floor)
    else:
        for r in range(r0, r1):
            for q in range(r * cols + c0, r * cols + c1):
                if not mark[r - r0, q - r * cols - c0]:
                    h[q] = h[q] * f
                    h2[q] = h2[q] * f
                    b[q] = b[q] * f
        for i in range(len(cells)):
            q = cells[i]
            a = _cell_product2(h[q], c[q], k[q], s[q], h2[q], c2[q], k2[q], s2[q], b[q],
                               oh[i], oc[i], ok[i], os_[i], oh2[i], oc2[i], ok2[i], os2[i],
                               low[i], f, kmin, smin)
            h[q], c[q], k[q], s[q], h2[q], c2[q], k2[q], s2[q], b[q] = a
        for r in range(r0, r1):
            for q in range(r * cols + c0, r * cols + c1):
                h[q] = max(min(h[q] * inv, 1.0), h_floor)
                h2[q] = min(h2[q] * inv, 1.0)
                b[q] = max(min(max(b[q] * inv, add), 1.0), b_floor)
    if add > b_floor:
        _lift_outside(b, add, cols, r0, r1, c0, c1)
    return mm


@njit(cache=True)
def _lift_outside(b, add, cols, r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """The conflict's lift of every bias to ``add`` after :func:`_write2`, whose window
    (rows r0..r1-1, cols c0..c1-1) it need not visit when ``add`` ≤ 1: a window cell's bias
    was stored as float32(v) with v ≥ add, which is float32(add) or more (rounding to the
    nearest float32 is monotone, and no float32 lies nearer add than float32(add)), so
    the lift would store what it holds. A whole-grid window leaves nothing to visit."""
    n = len(b)
    if add > 1.0 or r0 >= r1 or c0 >= c1:
        for q in range(n):
            if b[q] < add:
                b[q] = add
        return
    for q in range(r0 * cols):
        if b[q] < add:
            b[q] = add
    for r in range(r0, r1):
        for q in range(r * cols, r * cols + c0):
            if b[q] < add:
                b[q] = add
        for q in range(r * cols + c1, (r + 1) * cols):
            if b[q] < add:
                b[q] = add
    for q in range(r1 * cols, n):
        if b[q] < add:
            b[q] = add


@njit(cache=True)
def _share_after2(h, c, k, h2, c2, k2, ox, oy, cells, f, h_floor, cols, r0, r1, c0, c1, m,
                  mark, prod, x0, y0, cs, px, py, pth, radius, angle, track_level
                  ):  # noqa: ANN001, ANN202
    """The tracked share (:func:`~fuzzyseg_cli.grid.estimate.tracked_share`) the belief
    would have after :func:`_write2` with ``once`` (every observed cell in the window,
    touched once), computed from the dry pass without writing: the window's highest height
    after is the normalised ``m`` (scaling, rounding to float32 and normalising keep the
    order), and the box around the prior is filled with the values the write would store."""
    if r0 >= r1 or c0 >= c1:
        return 0.0
    mm = m if m > 0.0 else 1.0
    inv = 1.0 / mm
    hmax32 = np.float32(max(min(np.float32(m) * inv, 1.0), h_floor))
    hmax = np.float64(hmax32)
    if hmax <= 0.0:
        return 0.0
    b0, b1, b2, b3 = tracked_box(len(h) // cols, cols, x0, y0, cs, px, py, radius)
    if b0 >= b1 or b2 >= b3:
        return 0.0
    w = b3 - b2
    nb = (b1 - b0) * w
    hb, cb, kb = np.empty(nb, np.float32), np.empty(nb, np.float32), np.empty(nb, np.float32)
    h2b, c2b, k2b = np.empty(nb, np.float32), np.empty(nb, np.float32), np.empty(nb, np.float32)
    for r in range(b0, b1):
        for col in range(b2, b3):
            q = r * cols + col
            j = (r - b0) * w + col - b2
            cb[j], kb[j], c2b[j], k2b[j] = c[q], k[q], c2[q], k2[q]
            if r0 <= r < r1 and c0 <= col < c1 and not mark[r - r0, col - c0]:
                hb[j] = max(min(np.float32(h[q] * f) * inv, 1.0), h_floor)
                h2b[j] = min(np.float32(h2[q] * f) * inv, 1.0)
            else:  # outside the window (unchanged) or observed (set below)
                hb[j], h2b[j] = h[q], h2[q]
    for i in range(len(cells)):
        r, col = cells[i] // cols, cells[i] % cols
        if b0 <= r < b1 and b2 <= col < b3:
            j = (r - b0) * w + col - b2
            p = prod[i]
            hb[j] = max(min(np.float32(p[0]) * inv, 1.0), h_floor)
            h2b[j] = min(np.float32(p[4]) * inv, 1.0)
            cb[j], kb[j], c2b[j], k2b[j] = p[1], p[2], p[5], p[6]
    return best_in_box(hb, cb, kb, h2b, c2b, k2b, b0, b2, w, ox, oy, cols, b0, b1, b2, b3,
                       x0, y0, cs, px, py, pth, radius, angle, track_level * hmax) / hmax


APPLIED, OUTLIER, OFF_TRACK = 0, 1, 2  # what became of an observation offered to the gate


@njit(cache=True)
def _gated_update(h, c, k, s, h2, c2, k2, s2, b, ox, oy, cells, oh, oc, ok, os_, oh2, oc2,
                  ok2, os2, low, f, h_floor, b_floor, conflict, gate, cols, r0, r1, c0, c1,
                  kmin, smin, two, track, x0, y0, cs, px, py, pth, radius, angle,
                  track_level, track_gate, share, obuf):  # noqa: ANN001, ANN202
    """One observation through the tracking gate (docs/method.md §5.7), on the flat belief
    arrays: the product update (``_update2``, or ``_update`` for the paper's belief,
    ``two`` False) and, with ``track``, the tracked hypothesis' share of the peak
    (:func:`~fuzzyseg_cli.grid.estimate.tracked_share`, prior ``(px, py, pth)`` [m, m,
    rad] in ``map``) before and after; an update that brings it below ``track_gate`` times
    the share before is undone (the window's cells, the observed cells and every bias
    written back). ``share`` [-]: the share before when the caller knows it, else < 0.

    Returns ``(outcome, m, share)``: ``APPLIED``, ``OUTLIER`` (the outlier gate left it
    out) or ``OFF_TRACK`` (undone); ``m`` the product's peak before normalisation; the
    share now (< 0: none, without ``track`` or when an applied update was not gated)."""
    before = -1.0
    saved = False
    nr, nc = max(r1 - r0, 0), max(c1 - c0, 0)
    win = np.empty((8, 0), np.float32)
    at = np.empty((8, 0), np.float32)
    bias = np.empty(0, np.float32)
    arrays = (h, c, k, s, h2, c2, k2, s2)
    if track:
        before = share if share >= 0.0 else tracked_share(
            h, c, k, h2, c2, k2, ox, oy, cols, x0, y0, cs, px, py, pth, radius, angle,
            track_level, r0, r1, c0, c1)
    if two:  # dry pass first: the outcome is known before anything is written
        m, mark, once, prod = _dry2(h, c, k, s, h2, c2, k2, s2, b, cells, oh, oc, ok, os_,
                                    oh2, oc2, ok2, os2, low, f, cols, r0, r1, c0, c1, kmin,
                                    smin, obuf)
        if m < gate:
            return OUTLIER, m, before
        gated = track and before > 0.0
        after = -1.0
        if gated and once:  # the share after, from the dry pass: nothing to save or undo
            after = _share_after2(h, c, k, h2, c2, k2, ox, oy, cells, f, h_floor, cols, r0,
                                  r1, c0, c1, m, mark, prod, x0, y0, cs, px, py, pth, radius,
                                  angle, track_level)
            if after < track_gate * before:
                return OFF_TRACK, (m if m > 0.0 else 1.0), before
        if not gated or once:
            mm = _write2(h, c, k, s, h2, c2, k2, s2, b, cells, oh, oc, ok, os_, oh2, oc2, ok2,
                         os2, low, f, h_floor, b_floor, conflict, cols, r0, r1, c0, c1, kmin,
                         smin, m, mark, once, prod)
            return APPLIED, mm, after
        # gated with an observed cell outside the window or touched twice: saved and undone
    if track:
        if before > 0.0:  # what the update may write: the window, the cells, every bias
            saved = True
            win = np.empty((8, nr * nc), np.float32)
            at = np.empty((8, len(cells)), np.float32)
            for a in range(8):
                arr = arrays[a]
                for r in range(nr):
                    for q in range(nc):
                        win[a, r * nc + q] = arr[(r0 + r) * cols + c0 + q]
                for i in range(len(cells)):
                    at[a, i] = arr[cells[i]]
            bias = b.copy()
    if two:
        m, applied = _update2(h, c, k, s, h2, c2, k2, s2, b, cells, oh, oc, ok, os_, oh2,
                              oc2, ok2, os2, low, f, h_floor, b_floor, conflict, gate, cols,
                              r0, r1, c0, c1, kmin, smin)
    else:
        m, applied = _update(h, c, k, s, b, cells, oh, oc, ok, os_, low, f, h_floor,
                             b_floor, conflict, gate, cols, r0, r1, c0, c1, kmin, smin)
    if not applied:
        return OUTLIER, m, before
    if not saved:
        return APPLIED, m, -1.0
    after = tracked_share(h, c, k, h2, c2, k2, ox, oy, cols, x0, y0, cs, px, py, pth,
                          radius, angle, track_level, r0, r1, c0, c1)
    if after < track_gate * before:
        for a in range(8):
            arr = arrays[a]
            for r in range(nr):
                for q in range(nc):
                    arr[(r0 + r) * cols + c0 + q] = win[a, r * nc + q]
            for i in range(len(cells)):
                arr[cells[i]] = at[a, i]
        b[:] = bias
        return OFF_TRACK, m, before
    return APPLIED, m, after


@njit(cache=True)
def _observe_gated(model_args, grid, floor, params, track):  # noqa: ANN001, ANN202
    """Observe, gate and update in one call: the sensor model of one observation
    (``_sensor_model(*model_args)``, :meth:`~fuzzyseg_cli.grid.observe.Observer.kernel_args`)
    through :func:`_gated_update`. ``grid`` the flat belief arrays (h, c, k, s, h2, c2, k2,
    s2, b, offset x, offset y), ``floor`` [-] the observation's floor, ``params`` (height
    floor, bias floor, conflict to bias, outlier gate, cols, heading core and support
    minima [rad], two hypotheses), ``track`` (gated, x0, y0, cell size [m], prior x, y [m],
    θ [rad], radius [m], angle [rad], track level, track gate, the share before or < 0).
    Returns ``(outcome, m, share, rect)``, ``rect`` (r0, r1, c0, c1) the observed cells'
    bounding rectangle ((0, 0, 0, 0): none)."""
    window = model_args[3]
    cells, o = _sensor_model(*model_args)
    h, c, k, s, h2, c2, k2, s2, b, ox, oy = grid
    h_floor, b_floor, conflict, gate, cols, kmin, smin, two = params
    tracked, x0, y0, cs, px, py, pth, radius, angle, level, track_gate, share = track
    outcome, m, now = _gated_update(
        h, c, k, s, h2, c2, k2, s2, b, ox, oy, cells, o[0], o[1], o[2], o[3], o[5], o[6],
        o[7], o[8], o[4], floor, h_floor, b_floor, conflict, gate, cols, window[0],
        window[1], window[2], window[3], kmin, smin, two, tracked, x0, y0, cs, px, py, pth,
        radius, angle, level, track_gate, share, o)
    rect = _cells_rect(cells, cols) if len(cells) else (0, 0, 0, 0)
    return outcome, m, now, rect


def observe_gated(observer: Observer, rows: ObservedRows, i: int, grid: PossibilityGrid,
                  config: GridConfig, window: tuple[int, int, int, int], gate: bool,
                  prior: np.ndarray | None = None, angle_deg: float = 0.0,
                  extra_radius: float = 0.0, share: float | None = None
                  ) -> tuple[int, float | None]:
    """:func:`gated_update` of row ``i`` of ``rows`` (:meth:`Observer.prepare`), its
    sensor model evaluated in ``window`` from the cells' mass positions, in one compiled
    call (``_observe_gated``): the same outcome and share, the same belief."""
    model_args, floor = observer.kernel_args(rows, i, window, grid)
    cols = grid.shape[1]
    track = prior is not None
    px, py, pth = (float(prior[0]), float(prior[1]), float(prior[2])) if track else (
        0.0, 0.0, 0.0)
    flat = (grid.height.reshape(-1), grid.heading.reshape(-1), grid.core.reshape(-1),
            grid.support.reshape(-1), grid.height2.reshape(-1), grid.heading2.reshape(-1),
            grid.core2.reshape(-1), grid.support2.reshape(-1), grid.bias.reshape(-1),
            grid.offset_x.reshape(-1), grid.offset_y.reshape(-1))
    params = (float(config.height_floor), float(config.bias_floor),
              float(config.conflict_to_bias), float(config.outlier_gate) if gate else 0.0,
              cols, math.radians(config.heading_core_min_deg),
              math.radians(config.heading_support_min_deg), config.belief != "paper")
    gating = (track, float(grid.origin[0]), float(grid.origin[1]), float(grid.cell_size), px,
              py, pth, config.track_radius + extra_radius, math.radians(angle_deg),
              float(config.track_level), float(config.track_gate),
              -1.0 if share is None else float(share))
    outcome, m, now, rect = _observe_gated(model_args, flat, floor, params, gating)
    if outcome == APPLIED:  # an undone update wrote nothing (live, unfull as they were)
        _note_rect(grid, rect, model_args[3], _lifted(m, config))
    return int(outcome), (None if now < 0.0 else float(now))


def gated_update(grid: PossibilityGrid, model: SensorModel, config: GridConfig,
                 window: tuple[int, int, int, int], gate: bool,
                 prior: np.ndarray | None = None, angle_deg: float = 0.0,
                 extra_radius: float = 0.0, share: float | None = None
                 ) -> tuple[int, float | None]:
    """:func:`update` of one observation through the tracking gate, in one compiled call
    (``_gated_update``): with a ``prior`` (3,) (x [m], y [m], θ [rad] in ``map``), the
    update is undone when it lowers the prior's hypothesis (heading within ``angle_deg``
    [deg], position within ``track_radius + extra_radius`` [m]) below ``track_gate`` of its
    share of the peak before (``share``, when the caller knows it). Returns the outcome
    (``APPLIED``, ``OUTLIER``, ``OFF_TRACK``) and that share now (None without a prior, or
    when an applied update was not gated)."""
    rows, cols = grid.shape
    r0, r1, c0, c1 = window
    track = prior is not None
    px, py, pth = (float(prior[0]), float(prior[1]), float(prior[2])) if track else (
        0.0, 0.0, 0.0)
    two = config.belief != "paper"
    outcome, m, now = _gated_update(
        grid.height.reshape(-1), grid.heading.reshape(-1), grid.core.reshape(-1),
        grid.support.reshape(-1), grid.height2.reshape(-1), grid.heading2.reshape(-1),
        grid.core2.reshape(-1), grid.support2.reshape(-1), grid.bias.reshape(-1),
        grid.offset_x.reshape(-1), grid.offset_y.reshape(-1), model.cells, model.height,
        model.heading, model.core, model.support, model.height2, model.heading2,
        model.core2, model.support2, model.low, float(model.floor),
        float(config.height_floor), float(config.bias_floor), float(config.conflict_to_bias),
        float(config.outlier_gate) if gate else 0.0, cols, r0, r1, c0, c1,
        math.radians(config.heading_core_min_deg),
        math.radians(config.heading_support_min_deg), two, track, float(grid.origin[0]),
        float(grid.origin[1]), float(grid.cell_size), px, py, pth,
        config.track_radius + extra_radius, math.radians(angle_deg),
        float(config.track_level), float(config.track_gate),
        -1.0 if share is None else float(share), np.empty((9, 0), np.float32))
    if outcome == APPLIED:  # an undone update wrote nothing (live, unfull as they were)
        _note_written(grid, model.cells, cols, window, True, _lifted(m, config))
    return int(outcome), (None if now < 0.0 else float(now))


def update(grid: PossibilityGrid, model: SensorModel, config: GridConfig,
           window: tuple[int, int, int, int] | None = None, gate: bool = True
           ) -> tuple[float, bool]:
    """Apply one observation to ``grid`` in place, inside ``window`` (see
    :func:`~fuzzyseg_cli.grid.belief.active_window`; default the whole grid).

    Returns ``(m, applied)``: the highest possibility after the product, before
    normalisation, and whether the observation was applied. An observation whose product
    peaks below ``outlier_gate`` everywhere contradicts the whole belief (a segment no map
    segment explains where the robot may be, e.g. furniture missing from the map or a
    badly fused segment) and is left out, like a beam AMCL's mixture model calls random.
    ``gate=False`` applies it regardless (the loop does so once the belief has contradicted
    many observations in a row: then the belief, not the observations, is wrong).
    """
    rows, cols = grid.shape
    r0, r1, c0, c1 = window if window is not None else (0, rows, 0, cols)
    if config.belief != "paper":
        m, applied = _update2(
            grid.height.reshape(-1), grid.heading.reshape(-1), grid.core.reshape(-1),
            grid.support.reshape(-1), grid.height2.reshape(-1), grid.heading2.reshape(-1),
            grid.core2.reshape(-1), grid.support2.reshape(-1), grid.bias.reshape(-1),
            model.cells, model.height, model.heading, model.core, model.support,
            model.height2, model.heading2, model.core2, model.support2, model.low,
            float(model.floor), float(config.height_floor), float(config.bias_floor),
            float(config.conflict_to_bias), float(config.outlier_gate) if gate else 0.0,
            cols, r0, r1, c0, c1, math.radians(config.heading_core_min_deg),
            math.radians(config.heading_support_min_deg))
        _note_written(grid, model.cells, cols, (r0, r1, c0, c1), applied,
                  _lifted(m, config))
        return float(m), bool(applied)
    m, applied = _update(grid.height.reshape(-1), grid.heading.reshape(-1),
                         grid.core.reshape(-1), grid.support.reshape(-1), grid.bias.reshape(-1),
                         model.cells, model.height, model.heading, model.core, model.support,
                         model.low, float(model.floor), float(config.height_floor),
                         float(config.bias_floor), float(config.conflict_to_bias),
                         float(config.outlier_gate) if gate else 0.0, cols, r0, r1, c0, c1,
                         math.radians(config.heading_core_min_deg),
                         math.radians(config.heading_support_min_deg))
    _note_written(grid, model.cells, cols, (r0, r1, c0, c1), applied,
                  _lifted(m, config))
    return float(m), bool(applied)


def _note_written(grid: PossibilityGrid, cells: np.ndarray, cols: int,
                  window: tuple[int, int, int, int], applied: bool, lifted: bool) -> None:
    """Widen ``grid.unfull`` (the rectangle outside which every heading set is full, kept
    for predict) and ``grid.live`` (for active_window) by the cells the update wrote: the
    window and the observed cells, and every cell's bias when the conflict raised it."""
    if not applied:
        return
    # the observed cells: the only ones whose heading sets change
    _note_rect(grid, _cells_rect(cells, cols) if len(cells) else (0, 0, 0, 0), window, lifted)


def _note_rect(grid: PossibilityGrid, rect: tuple[int, int, int, int],
               window: tuple[int, int, int, int], lifted: bool) -> None:
    """:func:`_note_written` of an applied update whose observed cells lie in ``rect``."""
    from .predict import _union

    if grid.unfull is not None:
        grid.unfull = _union(grid.unfull, rect)
    rect = _union(window, rect)
    if lifted:  # the conflict raised the bias of every cell
        grid.live = None
    widen_live(grid, rect)


@njit(cache=True)
def _cells_rect(cells, cols):  # noqa: ANN001, ANN202
    """The bounding rectangle (r0, r1, c0, c1), half-open, of flat cell indices (≥ 1)."""
    r0, r1, c0, c1 = cells[0] // cols, cells[0] // cols, cells[0] % cols, cells[0] % cols
    for i in range(1, len(cells)):
        r, q = cells[i] // cols, cells[i] % cols
        r0, r1, c0, c1 = min(r0, r), max(r1, r), min(c0, q), max(c1, q)
    return int(r0), int(r1) + 1, int(c0), int(c1) + 1


def _lifted(m: float, config: GridConfig) -> bool:
    """Whether the update that peaked at ``m`` raised every cell's bias (as ``_update``)."""
    m = 1.0 if m <= 0.0 else m
    return config.conflict_to_bias * (1.0 - m) > config.bias_floor


def moved_enough(delta: np.ndarray, config: GridConfig) -> bool:
    """True when the odometry ``delta`` (dx, dy, dθ) since the last update reaches
    ``update_min_d`` [m] or ``update_min_a_deg`` (AMCL's update_min_d / update_min_a)."""
    return bool(math.hypot(delta[0], delta[1]) >= config.update_min_d
                or abs(delta[2]) >= math.radians(config.update_min_a_deg))
