"""Fuzzy segments from one laser scan (docs/method.md §3.1), in ``base_link``.

1. Drop invalid ranges; split the scan into runs where consecutive points are further
   apart than the adaptive breakpoint distance of Borges & Aldon (2004),
   ``D = r·sin(Δφ)/sin(λ − Δφ) + 3σ``: the gap a wall seen at incidence λ would leave
   between beams ``Δφ`` apart (it grows with the range and the beam spacing, so dropped
   beams widen it), plus the range noise.
2. Iterative end-point fit of each run (``δmax``, ``N_min``); an end point further than
   ``end_trim`` from its group's fitted line is dropped (the split point at a corner often
   belongs to the next wall) and the group refitted.
3. Eigenvector fit of each group, segments shorter than ``min_length`` dropped;
   ``tρ = t1 ⊕ t3`` with ``t3`` for ``a = 0``: at extraction no odometry has been used
   yet (the local map inflates segments with the distance travelled later).

The per-scan loop runs in one numba kernel (cached on disk) so that a 181-beam scan
takes a few microseconds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..config import LaserSegmentConfig
from ..records import FuzzySegments, Sensor
from .fit import build_segments, end_point_groups, fit_group, t1_trapezoids


@njit(cache=True)
def _scan_groups(xs: np.ndarray, ys: np.ndarray, r: np.ndarray, phi: np.ndarray,
                 lam: float, sigma: float, delta_max: float, n_min: int,
                 min_length: float, end_trim: float) -> tuple:
    """Breakpoint split, iterative end-point fit and eigenvector fit of one scan.

    ``xs``, ``ys`` (N,) the valid points in the output frame [m], ``r``, ``phi`` their
    ranges [m] and beam angles [rad] (in scan order, either direction). Returns
    ``(out, count)``: rows ``(ρ, θ, s, x0, y0, x1, y1, k)`` of the accepted segments.
    """
    n = len(xs)
    out = np.empty((n // 2 + 1, 8))
    count = 0
    run_start = 0
    n_min = max(n_min, 3)
    for i in range(1, n + 1):
        if i < n:
            dphi = abs(phi[i] - phi[i - 1])
            if dphi < lam:
                d_max = r[i - 1] * np.sin(dphi) / np.sin(lam - dphi) + 3.0 * sigma
                gap = np.hypot(xs[i] - xs[i - 1], ys[i] - ys[i - 1])
                if gap <= d_max:
                    continue
        # the run [run_start, i - 1] is complete: iterative end-point fit
        groups = end_point_groups(xs, ys, run_start, i - 1, delta_max, n_min)
        for g in range(len(groups)):
            i0 = groups[g, 0]
            i1 = groups[g, 1]
            rho, theta, s, x0, y0, x1, y1 = fit_group(xs, ys, i0, i1)
            # drop end points off the group's line (the corner point of the next wall)
            while i1 - i0 + 1 > n_min:
                nx = np.cos(theta)
                ny = np.sin(theta)
                r0 = abs(xs[i0] * nx + ys[i0] * ny - rho)
                r1 = abs(xs[i1] * nx + ys[i1] * ny - rho)
                if max(r0, r1) <= end_trim:
                    break
                if r0 >= r1:
                    i0 += 1
                else:
                    i1 -= 1
                rho, theta, s, x0, y0, x1, y1 = fit_group(xs, ys, i0, i1)
            if np.hypot(x1 - x0, y1 - y0) < min_length:
                continue
            out[count, 0] = rho
            out[count, 1] = theta
            out[count, 2] = s
            out[count, 3] = x0
            out[count, 4] = y0
            out[count, 5] = x1
            out[count, 6] = y1
            out[count, 7] = i1 - i0 + 1
            count += 1
        run_start = i
    return out, count


def extract_laser_segments(ranges: np.ndarray, angles: np.ndarray, mount: np.ndarray,
                           config: LaserSegmentConfig, stamp_ns: int = 0) -> FuzzySegments:
    """Fuzzy segments of one scan, in ``base_link``.

    ``ranges`` (B,) [m] (NaN / inf / ≤ 0 / ≥ ``config.range_max`` are invalid), ``angles``
    (B,) [rad] in the laser frame, in scan order; ``mount`` (3,) the laser pose in
    ``base_link``. Every segment gets ``oldest_ns = stamp_ns``.
    """
    r = np.asarray(ranges, dtype=float)
    phi = np.asarray(angles, dtype=float)
    ok = np.isfinite(r) & (r > 0.0) & (r < config.range_max)
    idx = np.flatnonzero(ok)
    r, phi = r[ok], phi[ok]
    if len(idx) > 1 and config.max_missing_beams >= 0:
        # a run of missing returns (a doorway into open space, glass, a dark surface) ends
        # the run: without this the adaptive threshold, computed over the whole angular gap,
        # would bridge it. The breakpoint test sees such a gap as a jump past λ.
        step = np.diff(phi)
        lam = np.deg2rad(config.breakpoint_lambda_deg)
        gap = np.diff(idx) > 1 + config.max_missing_beams
        step[gap] = np.where(step[gap] >= 0, 2.0, -2.0) * lam
        phi_break = np.concatenate([phi[:1], phi[0] + np.cumsum(step)])
    else:
        phi_break = phi
    if len(r) < max(config.n_min, 3):
        return FuzzySegments.empty()
    mount = np.asarray(mount, dtype=float)
    a = phi + mount[2]
    xs = mount[0] + r * np.cos(a)
    ys = mount[1] + r * np.sin(a)
    out, count = _scan_groups(xs, ys, r, phi_break, np.deg2rad(config.breakpoint_lambda_deg),
                              config.breakpoint_sigma, config.delta_max, config.n_min,
                              config.min_length, config.end_trim)
    if count == 0:
        return FuzzySegments.empty()
    out = out[:count]
    k = out[:, 7].astype(np.int64)
    # tρ = t1 ⊕ t3 with t3 = 0 at extraction (eq. 7: no travel yet; the local map grows it)
    t1 = t1_trapezoids(out[:, 2], k, config.rho_floor)
    return build_segments(out[:, 0], out[:, 1], t1, out[:, 3:5], out[:, 5:7], k, Sensor.LASER,
                          stamp_ns)
