"""Defuzzification (docs/method.md §5 "Output"): pose, reliability, convergence, uncertainty box.

Never changes the belief.

* Pose: centre of gravity (weights h, at each cell's mass position) of the region of
  highest possibility: the connected blob of cells with ``h ≥ peak_threshold · max h``
  holding the maximum; heading = circular mean of their trapezoid centres (weights h).
  **Tracking** (with a ``prior``, the previous estimate moved by odometry): the pose is
  the prior-consistent hypothesis instead, the cells within ``track_radius`` of the prior
  one of whose heading hypotheses reaches ``track_level`` of the peak with its core within
  ``track_angle_deg`` of the prior's heading (``_tracked``): their centre of gravity, the
  heading of each the core's nearest to the prior's. While the blob's pose agrees with the
  prior (within ``track_radius``, heading within ``track_angle_deg``) the position is the
  blob's, which does not lag along a plateau; the heading is always that hypothesis'.
  Along a corridor, whose walls say nothing of the position along it nor of which way
  along it the robot faces, the centre
  of the whole plateau can be metres from the robot (or face backwards), while the pose the
  motion leads to is one of its points; and one update that lifts another place above the
  prior's hypothesis does not move the estimate there while that hypothesis stands. Such a
  cycle is not converged (two comparable hypotheses); with no prior-consistent cell left
  the estimate jumps to the blob, not converged either (``_follow``). Along an elongated
  set of the prior's cells (``track_along_ratio``) their position along it is the prior's
  clamped into their extent (the observations do not say where along). The loop gives no
  prior while the observations stop fitting (lost): then the blob decides.
  Reliability and box are unchanged: they still report the plateau.
* Rival: the highest cell farther than ``rival_distance`` from that blob.
* Reliability = ``(max h − max(max b, rival)) · min(1, peak_area_ref / blob area)``: high
  only when the blob clearly beats the bias and every other place, *and* is small.
* Converged: reliability ≥ ``reliability_threshold``, the blob fits in a ``blob_size`` ×
  ``blob_size`` square, and no rival reaches ``rival_ratio · max h`` (two separated blobs, as
  in a symmetric building, are not converged, however high each is).
* Box: the x/y extent (cell edges, plus one cell) of the cells whose possibility
  ``max(b, h)`` reaches ``box_threshold``, and the smallest heading interval holding
  every heading whose possibility reaches it (the complement of the largest gap on the
  circle; 2π if any cell's bias reaches it, or the heading sets cover the circle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..config import GridConfig
from ..geometry import wrap_angle
from .belief import FULL, PossibilityGrid, wrap

_BINS = 720  # heading bins of the box's interval (0.5°)


@dataclass(frozen=True)
class Estimate:
    """The defuzzified belief at one cycle, in ``map``.

    ``pose`` (3,) (x [m], y [m], θ [rad]); ``reliability`` in [0, 1]; ``converged``;
    the uncertainty box ``box_x``, ``box_y`` (2,) [m] and ``box_theta`` (2,) [rad] (a
    heading interval ``[lo, hi]`` may wrap across ±π; ``hi − lo = 2π`` means any heading).
    """

    pose: np.ndarray
    reliability: float
    converged: bool
    box_x: np.ndarray
    box_y: np.ndarray
    box_theta: np.ndarray


def heading_interval(centres: np.ndarray, half_widths: np.ndarray) -> tuple[float, float]:
    """Smallest interval ``(lo, hi)`` [rad] on the circle holding every ``centre ± half_width``.

    ``hi − lo = 2π`` when they cover the circle. ``lo`` in [-π, π), ``hi`` may exceed π.
    The heading bins (0.5°) are counted in one compiled pass (:func:`_interval_bins`).
    """
    if len(centres) == 0:
        return -math.pi, math.pi
    lo, hi = _interval_bins(np.ascontiguousarray(centres, dtype=np.float64),
                            np.ascontiguousarray(half_widths, dtype=np.float64))
    return float(lo), float(hi)


@njit(cache=True)
def _interval_bins(centres, half_widths):  # noqa: ANN001, ANN202
    """:func:`heading_interval` of one or more headings: the bins each ``centre ±
    half_width`` covers, then the complement of the first largest run of uncovered bins."""
    n = len(centres)
    for i in range(n):
        if half_widths[i] >= FULL - 1e-6:
            return -math.pi, math.pi
    step = 2 * math.pi / _BINS
    lo_m = np.empty(n, np.int64)
    n_b = np.empty(n, np.int64)
    for i in range(n):
        lo = np.int64(math.floor((centres[i] - half_widths[i] + math.pi) / step))
        hi = np.int64(math.floor((centres[i] + half_widths[i] + math.pi) / step))
        lo_m[i], n_b[i] = lo % _BINS, hi - lo + 1
        if n_b[i] >= _BINS:
            return -math.pi, math.pi
    cover = np.zeros(_BINS + 1, np.int64)
    for i in range(n):
        end = lo_m[i] + n_b[i]
        cover[lo_m[i]] += 1
        cover[min(end, _BINS)] -= 1
        if end > _BINS:
            cover[0] += 1
            cover[end - _BINS] -= 1
    covered = np.empty(_BINS, np.bool_)
    run = 0
    for i in range(_BINS):
        run += cover[i]
        covered[i] = run > 0
    start0 = -1
    for i in range(_BINS):
        if covered[i]:
            start0 = i
            break
    if start0 < 0 or covered.all():  # (no heading covers no bin: n ≥ 1 covers one)
        return -math.pi, math.pi
    # the first longest run of free bins, the bins taken from a covered one on
    best_len, best_end, length = 0, 0, 0
    for i in range(_BINS):
        if not covered[(i + start0) % _BINS]:
            length += 1
            if length > best_len:
                best_len, best_end = length, i
        else:
            length = 0
    first_cov = ((best_end + start0) % _BINS + 1) % _BINS
    lo_a = -math.pi + first_cov * step
    width = (_BINS - best_len) * step
    return lo_a, lo_a + width


def _mass_positions(grid: PossibilityGrid, rr: np.ndarray, cc: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Where the mass of cells (rr, cc) sits [m]: cell centres plus sub-cell offsets."""
    xs, ys = grid.cell_centres()
    cs = grid.cell_size
    return xs[cc] + cs * grid.offset_x[rr, cc], ys[rr] + cs * grid.offset_y[rr, cc]


def _headings(grid: PossibilityGrid, rr: np.ndarray, cc: np.ndarray, ref: float,
              level: float) -> tuple[np.ndarray, np.ndarray]:
    """Per cell (rr, cc): the heading centre [rad] and core half-width of the hypothesis
    nearer ``ref`` among the first one and a second one reaching ``level``."""
    th = grid.heading[rr, cc].astype(float)
    core = grid.core[rr, cc].astype(float)
    alt = grid.height2[rr, cc] >= level
    if alt.any():
        th2 = grid.heading2[rr, cc].astype(float)
        closer = alt & (np.abs(wrap_angle(th2 - ref)) < np.abs(wrap_angle(th - ref)))
        th = np.where(closer, th2, th)
        core = np.where(closer, grid.core2[rr, cc].astype(float), core)
    return th, core


def _centre(grid: PossibilityGrid, rr: np.ndarray, cc: np.ndarray, px: np.ndarray,
            py: np.ndarray, theta_if_vague: float, level: float = 2.0
            ) -> tuple[float, float, float]:
    """Centre of gravity (weights h) of cells (rr, cc) at mass positions (px, py), and the
    circular mean of their heading centres leaving out vague cells (``theta_if_vague``
    when all are vague) [m, m, rad]. A cell whose second hypothesis reaches ``level`` gives
    the heading of the one nearer ``theta_if_vague``."""
    w = grid.height[rr, cc].astype(float)
    x, y = float((w * px).sum() / w.sum()), float((w * py).sum() / w.sum())
    th, core = _headings(grid, rr, cc, theta_if_vague, level)
    wt = w * (core < FULL)
    if wt.sum() <= 0:
        return x, y, theta_if_vague
    return x, y, float(math.atan2((wt * np.sin(th)).sum(), (wt * np.cos(th)).sum()))


def _toward(centre: np.ndarray, core: np.ndarray, ref: float) -> tuple[np.ndarray, np.ndarray]:
    """Per heading set (centre, core half-width) [rad]: the fully possible heading nearest
    ``ref`` (``ref`` clamped into the core) and how far ``ref`` lies outside the core."""
    off = wrap_angle(ref - centre)
    inside = np.clip(off, -core, core)
    return centre + inside, np.abs(off - inside)


def _tracked(grid: PossibilityGrid, prior: np.ndarray, radius: float, angle: float,
             level: float, top_share: float, along_ratio: float = 0.0
             ) -> tuple[float, float, float, float] | None:
    """The prior-consistent hypothesis: ``(x, y, θ, height)`` of the cells within ``radius``
    [m] of ``prior`` one of whose heading hypotheses reaches ``level`` and has its core
    within ``angle`` [rad] of the prior's heading; None when there are none.

    Per cell the hypothesis used is the highest such one, and its heading the fully
    possible one nearest the prior's (a core holding the prior's heading gives it: the tie
    broken as along a plateau). The pose is the centre of gravity (weights: that
    hypothesis' height) of the cells reaching ``top_share`` of the highest of them, the
    heading the circular mean of theirs, ``height`` that highest height; with
    ``along_ratio`` > 0, along an elongated set of them the prior's coordinate
    (:func:`_along_prior`)."""
    rows, cols = grid.shape
    r = int(math.ceil(radius / grid.cell_size))
    pr, pc = grid.cell_of(prior[0], prior[1])
    r0, r1, c0, c1 = max(0, pr - r), min(rows, pr + r + 1), max(0, pc - r), min(cols, pc + r + 1)
    if r0 >= r1 or c0 >= c1:
        return None
    rr, cc = np.nonzero((grid.height[r0:r1, c0:c1] >= level)
                        | (grid.height2[r0:r1, c0:c1] >= level))
    if len(rr) == 0:
        return None
    rr, cc = rr + r0, cc + c0
    ref = float(prior[2])
    th1, out1 = _toward(grid.heading[rr, cc].astype(float),
                        np.minimum(grid.core[rr, cc], math.pi).astype(float), ref)
    th2, out2 = _toward(grid.heading2[rr, cc].astype(float),
                        np.minimum(grid.core2[rr, cc], math.pi).astype(float), ref)
    w1 = np.where(out1 <= angle, grid.height[rr, cc], 0.0).astype(float)
    w2 = np.where(out2 <= angle, grid.height2[rr, cc], 0.0).astype(float)
    second = w2 > w1
    w = np.where(second, w2, w1)
    th = np.where(second, th2, th1)
    px, py = _mass_positions(grid, rr, cc)
    near = (np.hypot(px - prior[0], py - prior[1]) <= radius) & (w >= level)
    if not near.any():
        return None
    best = float(w[near].max())
    keep = near & (w >= top_share * best)
    w, px, py, th = w[keep], px[keep], py[keep], th[keep]
    x, y = float((w * px).sum() / w.sum()), float((w * py).sum() / w.sum())
    if along_ratio > 0:
        x, y = _along_prior(px, py, w, x, y, prior, along_ratio)
    return x, y, float(math.atan2((w * np.sin(th)).sum(), (w * np.cos(th)).sum())), best


def _along_prior(px: np.ndarray, py: np.ndarray, w: np.ndarray, x: float, y: float,
                 prior: np.ndarray, ratio: float) -> tuple[float, float]:
    """Along a plateau: cells at ``(px, py)`` [m] (weights ``w``) with centre of gravity
    ``(x, y)``; when their weighted spread along the principal axis is at least ``ratio``
    times the spread across it (a corridor's plateau, which the observations do not
    constrain along), the coordinate along that axis is the prior's clamped into the cells'
    extent along it, the one across it the centre's (docs/method.md §5.7 "Along the
    prior's plateau"). Otherwise ``(x, y)`` unchanged."""
    if len(px) < 2:
        return x, y
    dx, dy = px - x, py - y
    sw = float(w.sum())
    sxx, syy, sxy = float((w * dx * dx).sum()) / sw, float((w * dy * dy).sum()) / sw, \
        float((w * dx * dy).sum()) / sw
    half, mid = 0.5 * (sxx - syy), 0.5 * (sxx + syy)
    root = math.hypot(half, sxy)
    major, minor = mid + root, max(mid - root, 0.0)
    if major <= 0 or major < ratio * ratio * minor:
        return x, y
    a = 0.5 * math.atan2(2 * sxy, sxx - syy)  # the principal axis
    ux, uy = math.cos(a), math.sin(a)
    along = dx * ux + dy * uy
    t = min(max((prior[0] - x) * ux + (prior[1] - y) * uy, float(along.min())),
            float(along.max()))
    return x + t * ux, y + t * uy


def tracked_height(grid: PossibilityGrid, config: GridConfig, prior: np.ndarray,
                   window: tuple[int, int, int, int], angle_deg: float | None = None,
                   extra_radius: float = 0.0) -> float:
    """The height of the prior-consistent hypothesis (:func:`_tracked`, heading within
    ``angle_deg`` [deg], default ``track_angle_deg``, position within ``track_radius +
    extra_radius`` [m]) as a share of the highest height in
    ``window`` (rows r0..r1-1, cols c0..c1-1, holding every cell that matters); 0 when no
    cell holds it. The loop's tracking gate compares it before and after an observation."""
    r0, r1, c0, c1 = window
    if r0 >= r1 or c0 >= c1:
        return 0.0
    hmax = float(grid.height[r0:r1, c0:c1].max())
    if hmax <= 0.0:
        return 0.0
    angle = config.track_angle_deg if angle_deg is None else angle_deg
    return _tracked_best(grid, prior, config.track_radius + extra_radius, math.radians(angle),
                         config.track_level * hmax) / hmax


def tracked_share_compiled(grid: PossibilityGrid, config: GridConfig, prior: np.ndarray,
                           window: tuple[int, int, int, int], angle_deg: float | None = None,
                           extra_radius: float = 0.0) -> float:
    """:func:`tracked_height` by the compiled :func:`tracked_share` (the same digits)."""
    angle = config.track_angle_deg if angle_deg is None else angle_deg
    x0, y0 = grid.origin
    return tracked_share(
        grid.height.reshape(-1), grid.heading.reshape(-1), grid.core.reshape(-1),
        grid.height2.reshape(-1), grid.heading2.reshape(-1), grid.core2.reshape(-1),
        grid.offset_x.reshape(-1), grid.offset_y.reshape(-1), grid.shape[1], float(x0),
        float(y0), float(grid.cell_size), float(prior[0]), float(prior[1]), float(prior[2]),
        config.track_radius + extra_radius, math.radians(angle), float(config.track_level),
        *(int(v) for v in window))


@njit(cache=True)
def _outside_core(centre, core, ref, full32):  # noqa: ANN001, ANN202
    """How far [rad] heading ``ref`` lies outside the core (centre ± core, core capped at
    π in float32) of one heading set: ``_toward``'s second output, for one cell."""
    k = np.float64(min(core, full32))
    off = wrap(ref - np.float64(centre))
    inside = min(max(off, -k), k)
    return abs(off - inside)


@njit(cache=True)
def tracked_share(h, c, k, h2, c2, k2, ox, oy, cols, x0, y0, cs, px, py, pth, radius,
                  angle, track_level, r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """:func:`tracked_height` on flat (row-major, ``cols`` columns) float32 belief arrays:
    height, heading, core of both hypotheses and the sub-cell offsets [cells]; grid origin
    ``(x0, y0)`` [m] and cell size ``cs`` [m]; the prior ``(px, py, pth)`` [m, m, rad] in
    ``map``; ``radius`` [m], ``angle`` [rad]; ``track_level`` [-] of the highest height in
    the window rows r0..r1-1, cols c0..c1-1. The share [-], the same digits as the numpy
    :func:`tracked_height` (:func:`_tracked_best`)."""
    if r0 >= r1 or c0 >= c1:
        return 0.0
    hmax32 = h[r0 * cols + c0]
    for r in range(r0, r1):
        for q in range(r * cols + c0, r * cols + c1):
            if h[q] > hmax32:
                hmax32 = h[q]
    hmax = np.float64(hmax32)
    if hmax <= 0.0:
        return 0.0
    b0, b1, b2, b3 = tracked_box(len(h) // cols, cols, x0, y0, cs, px, py, radius)
    if b0 >= b1 or b2 >= b3:
        return 0.0
    return best_in_box(h, c, k, h2, c2, k2, 0, 0, cols, ox, oy, cols, b0, b1, b2, b3, x0, y0,
                       cs, px, py, pth, radius, angle, track_level * hmax) / hmax


@njit(cache=True)
def tracked_box(rows, cols, x0, y0, cs, px, py, radius):  # noqa: ANN001, ANN202
    """The square of cells (rows b0..b1-1, cols b2..b3-1) within ``radius`` [m] (in cells,
    rounded up) of the prior's cell ``(px, py)`` [m] that :func:`tracked_share` reads."""
    reach = int(math.ceil(radius / cs))
    pr = int(math.floor((py - y0) / cs))
    pc = int(math.floor((px - x0) / cs))
    return (max(0, pr - reach), min(rows, pr + reach + 1), max(0, pc - reach),
            min(cols, pc + reach + 1))


@njit(cache=True)
def best_in_box(h, c, k, h2, c2, k2, rb, cb, stride, ox, oy, cols, b0, b1, b2, b3, x0, y0,
                cs, px, py, pth, radius, angle, level):  # noqa: ANN001, ANN202
    """The highest height [-] of the prior-consistent hypothesis (:func:`tracked_share`) in
    the box rows b0..b1-1, cols b2..b3-1 reaching ``level`` (0 when none): the belief
    arrays ``h``…``k2`` hold cell (r, col) at ``(r - rb) * stride + col - cb`` (the whole
    grid: 0, 0, cols; a copy of the box: b0, b2, its width), the offsets ``ox``, ``oy`` at
    ``r * cols + col``."""
    full32 = np.float32(math.pi)
    cs32 = np.float32(cs)
    best = 0.0
    for r in range(b0, b1):
        yc = y0 + (r + 0.5) * cs
        for col in range(b2, b3):
            q = r * cols + col
            j = (r - rb) * stride + col - cb
            w1 = np.float64(h[j]) if _outside_core(c[j], k[j], pth, full32) <= angle else 0.0
            w2 = np.float64(h2[j]) if _outside_core(c2[j], k2[j], pth, full32) <= angle \
                else 0.0
            w = max(w1, w2)
            if w < level or w <= best:
                continue
            mx = (x0 + (col + 0.5) * cs) + np.float64(cs32 * ox[q])
            my = yc + np.float64(cs32 * oy[q])
            if math.hypot(mx - px, my - py) <= radius:
                best = w
    return best


def _tracked_best(grid: PossibilityGrid, prior: np.ndarray, radius: float, angle: float,
                  level: float) -> float:
    """The ``height`` of :func:`_tracked` (0 when it finds none), on the square of cells
    around the prior as a whole (no centre of gravity): the tracking gate asks it for
    every observation."""
    rows, cols = grid.shape
    r = int(math.ceil(radius / grid.cell_size))
    pr, pc = grid.cell_of(prior[0], prior[1])
    r0, r1, c0, c1 = max(0, pr - r), min(rows, pr + r + 1), max(0, pc - r), min(cols, pc + r + 1)
    if r0 >= r1 or c0 >= c1:
        return 0.0
    box = (slice(r0, r1), slice(c0, c1))
    ref = float(prior[2])
    _, out1 = _toward(grid.heading[box].astype(float),
                      np.minimum(grid.core[box], math.pi).astype(float), ref)
    _, out2 = _toward(grid.heading2[box].astype(float),
                      np.minimum(grid.core2[box], math.pi).astype(float), ref)
    w = np.maximum(np.where(out1 <= angle, grid.height[box], 0.0).astype(float),
                   np.where(out2 <= angle, grid.height2[box], 0.0).astype(float))
    xs, ys = grid.cell_centres()
    cs = grid.cell_size
    px = xs[c0:c1][None, :] + cs * grid.offset_x[box]
    py = ys[r0:r1][:, None] + cs * grid.offset_y[box]
    near = (np.hypot(px - prior[0], py - prior[1]) <= radius) & (w >= level)
    return float(w[near].max()) if near.any() else 0.0


def _follow(grid: PossibilityGrid, config: GridConfig, prior: np.ndarray,
            pose: tuple[float, float, float], converged: bool, hmax: float
            ) -> tuple[float, float, float, bool]:
    """Tracking (module docstring): the pose ``(x, y, θ)`` and converged flag once the
    previous estimate moved by odometry, ``prior``, is known, given the blob's ``pose``."""
    x, y, theta = pose
    tracked = _tracked(grid, prior, config.track_radius, math.radians(config.track_angle_deg),
                       config.track_level * max(hmax, 1e-12), config.peak_threshold,
                       config.track_along_ratio)
    if tracked is None:  # the belief left the tracked pose: no fix until it holds again
        return x, y, theta, False
    tx, ty, ttheta, best = tracked
    # the blob agrees with the prior (within track_radius, heading within track_angle_deg):
    # its position, which follows the observations without lagging along a plateau; the
    # heading, and the position once the blob jumps away, are the prior's hypothesis'
    if (math.hypot(x - prior[0], y - prior[1]) > config.track_radius
            or abs(wrap_angle(theta - prior[2])) > math.radians(config.track_angle_deg)):
        x, y = tx, ty
    # the prior's hypothesis still stands but another place beats it: two hypotheses
    return x, y, ttheta, converged and best >= config.peak_threshold * hmax


@njit(cache=True)
def _scan(h, b, h2, thr):  # noqa: ANN001, ANN202
    """One pass over the grid: ``(max h, its row, its col (the first in row-major order),
    max b, rows b0, b1 and cols b2, b3 of the cells with h or b ≥ thr, rows t0, t1 and
    cols t2, t3 of those with h or h2 ≥ thr)`` (rectangles half-open)."""
    rows, cols = h.shape
    hmax, bmax = h[0, 0], b[0, 0]
    rm, cm = 0, 0
    ex = np.array([rows, -1, cols, -1, rows, -1, cols, -1])
    for r in range(rows):
        for q in range(cols):
            v = h[r, q]
            if v > hmax:
                hmax, rm, cm = v, r, q
            if b[r, q] > bmax:
                bmax = b[r, q]
            if v >= thr or b[r, q] >= thr:
                ex[0], ex[1] = min(ex[0], r), max(ex[1], r)
                ex[2], ex[3] = min(ex[2], q), max(ex[3], q)
            if v >= thr or h2[r, q] >= thr:
                ex[4], ex[5] = min(ex[4], r), max(ex[5], r)
                ex[6], ex[7] = min(ex[6], q), max(ex[7], q)
    return (hmax, rm, cm, bmax, ex[0], ex[1] + 1, ex[2], ex[3] + 1, ex[4], max(ex[5] + 1, ex[4]),
            ex[6], max(ex[7] + 1, ex[6]))


_BLOB_FILL_MAX = 20_000  # cells: a larger blob (the global phase) is labelled by scipy


@njit(cache=True)
def _blob_fill(h, level, r0, c0, limit):  # noqa: ANN001, ANN202
    """Rows and cols (row-major order) of the cells with ``h ≥ level`` connected to
    (r0, c0) when each is grown by one cell (a 3 × 3 square) and the squares are joined
    8-connected: two such cells belong together when at most 3 cells apart in row and in
    col. A flood fill from (r0, c0); only the cells it reaches are visited. Returns
    ``(rr, cc, True)``, or ``(…, False)`` once more than ``limit`` cells are reached."""
    rows, cols = h.shape
    seen = np.zeros((rows, cols), np.bool_)
    stack = np.empty(limit + 1, np.int64)
    seen[r0, c0] = True
    stack[0] = r0 * cols + c0
    n, count = 1, 1
    lo_r, hi_r, lo_c, hi_c = r0, r0, c0, c0
    while n > 0:
        n -= 1
        r, q = stack[n] // cols, stack[n] % cols
        lo_r, hi_r, lo_c, hi_c = min(lo_r, r), max(hi_r, r), min(lo_c, q), max(hi_c, q)
        for t in range(max(0, r - 3), min(rows, r + 4)):
            for u in range(max(0, q - 3), min(cols, q + 4)):
                if h[t, u] >= level and not seen[t, u]:
                    if count >= limit:
                        return np.empty(0, np.int64), np.empty(0, np.int64), False
                    seen[t, u] = True
                    stack[n] = t * cols + u
                    n += 1
                    count += 1
    rr, cc = np.empty(count, np.int64), np.empty(count, np.int64)
    i = 0
    for r in range(lo_r, hi_r + 1):
        for q in range(lo_c, hi_c + 1):
            if seen[r, q]:
                rr[i], cc[i] = r, q
                i += 1
    return rr, cc, True


def _blob(h: np.ndarray, level: float, r0: int, c0: int) -> tuple[np.ndarray, np.ndarray]:
    """The blob of :func:`_blob_fill` (h ≥ ``level``, connected to the maximum at (r0, c0));
    a large one by dilating and labelling the whole grid (scipy), which gives the same."""
    rr, cc, ok = _blob_fill(h, np.float32(level), r0, c0, _BLOB_FILL_MAX)
    if ok:
        return rr, cc
    from scipy import ndimage

    top = h >= level
    labels, _ = ndimage.label(ndimage.binary_dilation(top, np.ones((3, 3), bool)),
                              structure=np.ones((3, 3), bool))
    return np.nonzero(top & (labels == labels[r0, c0]))


def _max_outside(h: np.ndarray, r0: int, r1: int, c0: int, c1: int) -> float:
    """The highest h outside rows r0..r1-1 × cols c0..c1-1 (0 when there is none)."""
    return float(_max_outside_kernel(h, r0, r1, c0, c1))


@njit(cache=True)
def _max_outside_kernel(h, r0, r1, c0, c1):  # noqa: ANN001, ANN202
    """:func:`_max_outside` in one pass over the cells outside the rectangle."""
    rows, cols = h.shape
    m = 0.0
    for r in range(rows):
        inside = r0 <= r < r1
        for q in range(cols):
            if inside and c0 <= q < c1:
                continue
            if h[r, q] > m:
                m = np.float64(h[r, q])
    return m


@njit(cache=True)
def _at_least(a, thr32):  # noqa: ANN001, ANN202
    """Rows and cols of the cells with ``a ≥ thr32`` (float32), in row-major order, as
    ``np.nonzero(a >= thr32)``."""
    rows, cols = a.shape
    n = 0
    for r in range(rows):
        for q in range(cols):
            if a[r, q] >= thr32:
                n += 1
    rr, cc = np.empty(n, np.int64), np.empty(n, np.int64)
    i = 0
    for r in range(rows):
        for q in range(cols):
            if a[r, q] >= thr32:
                rr[i], cc[i] = r, q
                i += 1
    return rr, cc


def _scan_live(grid: PossibilityGrid, thr: float) -> tuple:
    """``_scan`` of the grid (its bias maximum aside), reading only the rectangle
    ``grid.live`` when it holds every cell that matters: outside it every height and bias
    is at most its threshold, below ``thr`` and below the highest height inside."""
    h = grid.height
    if grid.live is not None:
        t_live, (a0, a1, a2, a3) = grid.live
        t32, box32 = np.float32(t_live), np.float32(thr)
        if a0 < a1 and a2 < a3 and box32 > t32 and float(box32) > t_live:
            sub = _scan(h[a0:a1, a2:a3], grid.bias[a0:a1, a2:a3], grid.height2[a0:a1, a2:a3],
                        box32)
            if sub[0] > t32 and sub[4] < sub[5]:  # the maximum and the box are inside
                off = (a0, a0, a2, a2, a0, a0, a2, a2)  # rows b0, b1, cols b2, b3, t0 …
                return (sub[0], sub[1] + a0, sub[2] + a2, sub[3],
                        *(int(v) + o for v, o in zip(sub[4:], off, strict=True)))
    return _scan(h, grid.bias, grid.height2, np.float32(thr))


def estimate(grid: PossibilityGrid, config: GridConfig, prior: np.ndarray | None = None
             ) -> Estimate:
    """The :class:`Estimate` of ``grid`` (frame ``map``).

    ``prior`` (3,): the previous estimate moved by odometry, for tracking (module docstring).
    """
    h = grid.height
    cs = grid.cell_size
    xs, ys = grid.cell_centres()
    thr = config.box_threshold
    # one pass: the highest height (and its first cell), the extents of the box's cells
    # and of the cells whose heights reach the box's threshold
    scan = _scan_live(grid, thr)
    hmax, bmax = float(scan[0]), float(grid.bias.max())
    r_max, c_max = int(scan[1]), int(scan[2])
    level = config.peak_threshold * max(hmax, 1e-12)  # a second hypothesis this high counts
    # the region of highest possibility: the connected blob of top cells (h ≥ level) holding
    # the maximum (cells up to one cell apart belong to one blob: a plateau one cell wide
    # along a corridor dips below the threshold here and there without being two
    # hypotheses), in row-major order
    rr, cc = _blob(h, level, r_max, c_max)
    px, py = _mass_positions(grid, rr, cc)
    x, y, theta = _centre(grid, rr, cc, px, py, float(grid.heading[r_max, c_max]), level)
    # a rival: the highest cell farther than rival_distance from the blob
    reach = int(math.ceil(config.rival_distance / cs))
    rows, cols = h.shape
    rival = _max_outside(h, max(0, rr.min() - reach), min(rows, rr.max() + reach + 1),
                         max(0, cc.min() - reach), min(cols, cc.max() + reach + 1))
    area = len(rr) * cs * cs
    reliability = max(0.0, hmax - max(bmax, rival)) * min(1.0, config.peak_area_ref
                                                           / max(area, 1e-12))
    compact = (px.max() - px.min() + cs <= config.blob_size + 1e-9
               and py.max() - py.min() + cs <= config.blob_size + 1e-9)
    converged = bool(reliability >= config.reliability_threshold and compact
                     and rival < config.rival_ratio * hmax)
    # box: the cells whose possibility max(b, h) reaches box_threshold (rows b0..b1-1,
    # cols b2..b3-1 hold them all)
    b0, b1, b2, b3 = (int(v) for v in scan[4:8])
    box_x = np.array([xs[b2] - 1.5 * cs, xs[b3 - 1] + 1.5 * cs])  # one cell of slack
    box_y = np.array([ys[b0] - 1.5 * cs, ys[b1 - 1] + 1.5 * cs])
    if bmax >= thr:
        box_t = (-math.pi, math.pi)
    else:  # every height reaching thr lies in rows t0..t1-1, cols t2..t3-1
        t0, t1, t2, t3 = (int(v) for v in scan[8:12])
        hr, hc = np.nonzero(h[t0:t1, t2:t3] >= thr)
        hr, hc = hr + t0, hc + t2
        hr2, hc2 = _at_least(grid.height2, np.float32(thr))
        hh = np.concatenate([h[hr, hc], grid.height2[hr2, hc2]]).astype(float)
        k = np.concatenate([grid.core[hr, hc], grid.core2[hr2, hc2]]).astype(float)
        s = np.concatenate([grid.support[hr, hc], grid.support2[hr2, hc2]]).astype(float)
        alpha = np.clip(thr / hh, 0.0, 1.0)
        half = np.where(k >= FULL, FULL, s - alpha * (s - k))
        box_t = heading_interval(np.concatenate([grid.heading[hr, hc], grid.heading2[hr2, hc2]]
                                                ).astype(float), half)
    if prior is not None and config.track_radius > 0:
        x, y, theta, converged = _follow(grid, config, np.asarray(prior, float), (x, y, theta),
                                         converged, hmax)
    return Estimate(np.array([x, y, theta]), float(min(reliability, 1.0)), converged, box_x,
                    box_y, np.array(box_t, float))
