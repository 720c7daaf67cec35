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

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid.belief import (
    FULL,
    PossibilityGrid,
    insert2,
    trap_intersect,
    trap_union,
    wrap,
)
from fuzzyseg_cli.grid.observe import SensorModel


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
    """``_update`` with two hypotheses per cell (``grid.belief = "hypotheses"``)."""
    n = h.size
    mark = np.zeros(n, np.bool_)
    for i in range(len(cells)):
        mark[cells[i]] = True
    m = 0.0
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            if not mark[q] and h[q] * f > m:
                m = h[q] * f
    for i in range(len(cells)):
        q = cells[i]
        a = _cell_product2(h[q], c[q], k[q], s[q], h2[q], c2[q], k2[q], s2[q], b[q],
                           oh[i], oc[i], ok[i], os_[i], oh2[i], oc2[i], ok2[i], os2[i],
                           low[i], f, kmin, smin)
        if a[0] > m:
            m = a[0]
    if m < gate:
        return m, False
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            if not mark[q]:
                h[q] = h[q] * f
                h2[q] = h2[q] * f
                b[q] = b[q] * f
    for i in range(len(cells)):
        q = cells[i]
        a = _cell_product2(h[q], c[q], k[q], s[q], h2[q], c2[q], k2[q], s2[q], b[q],
                           oh[i], oc[i], ok[i], os_[i], oh2[i], oc2[i], ok2[i], os2[i],
                           low[i], f, kmin, smin)
        h[q], c[q], k[q], s[q], h2[q], c2[q], k2[q], s2[q], b[q] = a
    if m <= 0.0:
        m = 1.0
    add = conflict * (1.0 - m)
    inv = 1.0 / m
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            h[q] = max(min(h[q] * inv, 1.0), h_floor)
            h2[q] = min(h2[q] * inv, 1.0)
            b[q] = max(min(max(b[q] * inv, add), 1.0), b_floor)
    if add > b_floor:
        for q in range(n):
            if b[q] < add:
                b[q] = add
    return m, True


@njit(cache=True)
def _update(h, c, k, s, b, cells, oh, oc, ok, os_, low, f, h_floor, b_floor, conflict,
            gate, cols, r0, r1, c0, c1, kmin, smin):  # noqa: ANN001, ANN202
    """The product update restricted to the window rows r0..r1-1, cols c0..c1-1 (every
    cell outside it is negligible: h and b at most the window threshold)."""
    n = h.size
    mark = np.zeros(n, np.bool_)
    for i in range(len(cells)):
        mark[cells[i]] = True
    # dry pass: the highest possibility after the product, before normalisation
    m = 0.0
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            if not mark[q] and h[q] * f > m:
                m = h[q] * f
    for i in range(len(cells)):
        q = cells[i]
        hh, _, _, _, _ = _cell_product(h[q], c[q], k[q], s[q], b[q], oh[i], oc[i], ok[i],
                                       os_[i], low[i], f, kmin, smin)
        if hh > m:
            m = hh
    if m < gate:
        return m, False  # the observation contradicts the whole belief: an outlier
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            if not mark[q]:  # untouched cells: h·f, b·f
                h[q] = h[q] * f
                b[q] = b[q] * f
    for i in range(len(cells)):
        q = cells[i]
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
        return float(m), bool(applied)
    m, applied = _update(grid.height.reshape(-1), grid.heading.reshape(-1),
                         grid.core.reshape(-1), grid.support.reshape(-1), grid.bias.reshape(-1),
                         model.cells, model.height, model.heading, model.core, model.support,
                         model.low, float(model.floor), float(config.height_floor),
                         float(config.bias_floor), float(config.conflict_to_bias),
                         float(config.outlier_gate) if gate else 0.0, cols, r0, r1, c0, c1,
                         math.radians(config.heading_core_min_deg),
                         math.radians(config.heading_support_min_deg))
    return float(m), bool(applied)


def moved_enough(delta: np.ndarray, config: GridConfig) -> bool:
    """True when the odometry ``delta`` (dx, dy, dθ) since the last update reaches
    ``update_min_d`` [m] or ``update_min_a_deg`` (AMCL's update_min_d / update_min_a)."""
    return bool(math.hypot(delta[0], delta[1]) >= config.update_min_d
                or abs(delta[2]) >= math.radians(config.update_min_a_deg))
