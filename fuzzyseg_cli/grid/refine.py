"""Sub-cell pose refinement once converged (beyond the paper; docs/method.md §5).

The grid's estimate is bounded by its cell (10 cm) and its heading sets. Once converged,
each observed fuzzy segment (``base_link``) is matched to the map segment it fits at the
estimated pose, and the pose is corrected by weighted least squares in ρ and θ:

* position: the distance from the robot to the matched line, ``d − u·δ`` (``u`` the unit
  normal from the robot towards the line, ``δ`` the shift), should equal the observed
  ``ρ_o``: one equation ``u·δ = d − ρ_o`` per match, weight ``1/σ_ρ²``;
* heading: the observed normal, turned by the pose's heading, should point along ``u``:
  ``Δθ = wrap(ψ − θ_o − θ)``, weight ``1/σ_θ²``;

``σ`` are the support half-widths of the segment's trapezoids (floored). A prior keeps the
shift near the grid's estimate (``refine_prior`` m, ``refine_prior_deg``), so a corridor,
whose walls say nothing along it, is not moved along it. The correction is capped at
``refine_max_shift`` and ``refine_max_turn_deg``; a refinement that needs more is not
applied. It never changes the belief.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..config import GridConfig
from ..geometry import line_from_endpoints, wrap, wrap_angle
from ..linemap import LineMap
from ..records import FuzzySegments

RHO_SIGMA_MIN = 0.02  # m, floor of σ_ρ (map and pose imprecision beyond the segment's own)
THETA_SIGMA_MIN = math.radians(0.5)  # rad, floor of σ_θ
MATCH_RHO = 0.25  # m, a match's ρ residual must be below this
MATCH_THETA = math.radians(8.0)  # rad, ... and its heading residual below this
EXTENT_MARGIN = 0.5  # m, the observed midpoint may lie this far beyond the map segment


_wrap = njit(cache=True, inline="always")(wrap)  # geometry.wrap, compiled for _best_matches


@dataclass(frozen=True)
class _MapLines:
    """What matching needs of a map's segments (S,), computed once per map: the lines
    ``(p, φ)`` (geometry.line_from_endpoints), ``cos φ``, ``sin φ``, the segments' starts
    (S, 2), lengths [m] and unit directions (S, 2)."""

    p: np.ndarray
    phi: np.ndarray
    cos_phi: np.ndarray
    sin_phi: np.ndarray
    starts: np.ndarray
    length: np.ndarray
    unit: np.ndarray


_LINES: dict[int, tuple[np.ndarray, np.ndarray, _MapLines]] = {}


def _map_lines(line_map: LineMap) -> _MapLines:
    """``line_map``'s :class:`_MapLines`, kept while its ``starts`` and ``ends`` arrays are
    the same objects (a map is not changed in place during a run)."""
    hit = _LINES.get(id(line_map))
    if hit is not None and hit[0] is line_map.starts and hit[1] is line_map.ends:
        return hit[2]
    p, phi = line_from_endpoints(line_map.starts, line_map.ends)
    seg = line_map.ends - line_map.starts
    length = np.linalg.norm(seg, axis=1)
    unit = seg / np.maximum(length, 1e-12)[:, None]
    lines = _MapLines(p, phi, np.cos(phi), np.sin(phi),
                      np.ascontiguousarray(line_map.starts), length, np.ascontiguousarray(unit))
    if len(_LINES) >= 8:
        _LINES.clear()
    _LINES[id(line_map)] = (line_map.starts, line_map.ends, lines)
    return lines


@njit(cache=True)
def _best_matches(x: float, y: float, th: float, c: float, sn: float, p: np.ndarray,
                  phi: np.ndarray, cos_phi: np.ndarray, sin_phi: np.ndarray,
                  starts: np.ndarray, length: np.ndarray, unit: np.ndarray,
                  rho: np.ndarray, theta: np.ndarray, mid: np.ndarray) -> tuple:
    """:func:`match_segments`'s residuals, gates and cheapest match per observed segment,
    compiled (the same arithmetic, element by element): ``(best (n,), found (n,), d (S,),
    ψ (S,))``; ``best`` is 0 where nothing matches (as ``argmin`` of all ``inf``)."""
    n_map = len(p)
    d = np.empty(n_map)
    psi = np.empty(n_map)
    for k in range(n_map):
        s = x * cos_phi[k] + y * sin_phi[k] - p[k]
        psi[k] = phi[k] + np.pi if s > 0 else phi[k]
        d[k] = abs(s)
    n = len(rho)
    best = np.zeros(n, np.int64)
    found = np.zeros(n, np.bool_)
    for i in range(n):
        mx = x + c * mid[i, 0] - sn * mid[i, 1]
        my = y + sn * mid[i, 0] + c * mid[i, 1]
        low = np.inf
        for k in range(n_map):
            e_rho = d[k] - rho[i]
            if not abs(e_rho) < MATCH_RHO:
                continue
            e_th = _wrap(psi[k] - theta[i] - th)
            if not abs(e_th) < MATCH_THETA:
                continue
            t = (mx - starts[k, 0]) * unit[k, 0] + (my - starts[k, 1]) * unit[k, 1]
            if not (t >= -EXTENT_MARGIN and t <= length[k] + EXTENT_MARGIN):
                continue
            a = e_rho / MATCH_RHO
            b = e_th / MATCH_THETA
            cost = a * a + b * b
            if cost < low:
                low = cost
                best[i] = k
                found[i] = np.isfinite(cost)
    return best, found, d, psi


def _match(pose: np.ndarray, rho: np.ndarray, theta: np.ndarray, mid: np.ndarray,
           lines: _MapLines) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`match_segments` of observed lines ``rho``, ``theta`` (n,) with midpoints
    ``mid`` (n, 2) (``base_link``), against the map's ``lines``."""
    n = len(rho)
    idx = np.full(n, -1, np.int64)
    x, y, th = (float(v) for v in pose)
    best, found, d, psi = _best_matches(x, y, th, math.cos(th), math.sin(th), lines.p,
                                        lines.phi, lines.cos_phi, lines.sin_phi, lines.starts,
                                        lines.length, lines.unit, rho, theta, mid)
    idx[found] = best[found]
    u = np.stack([np.cos(psi[best]), np.sin(psi[best])], axis=1)
    return idx, d[best], psi[best], u


def match_segments(pose: np.ndarray, obs: FuzzySegments, line_map: LineMap
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For each observed segment, the map segment it fits at ``pose`` (``map``):
    ``(index (n,) or -1, d (n,) [m] distance from the pose to the matched line,
    ψ (n,) [rad] direction of its normal from the pose, u (n, 2))``.

    A match: ``|d − ρ_o| < MATCH_RHO``, ``|wrap(ψ − θ_o − θ)| < MATCH_THETA`` and the
    observed midpoint, placed through the pose, projects onto the map segment (within
    ``EXTENT_MARGIN``); the cheapest ``(e_ρ/MATCH_RHO)² + (e_θ/MATCH_THETA)²`` wins, the
    first on a tie.
    """
    n = len(obs)
    if n == 0 or len(line_map) == 0:
        return np.full(n, -1, np.int64), np.zeros(n), np.zeros(n), np.zeros((n, 2))
    return _match(pose, np.ascontiguousarray(obs.rho, dtype=float),
                  np.ascontiguousarray(obs.theta, dtype=float), 0.5 * (obs.start + obs.end),
                  _map_lines(line_map))


def refine_pose(pose: np.ndarray, obs: FuzzySegments, line_map: LineMap, config: GridConfig
                ) -> np.ndarray:
    """``pose`` (3,) in ``map`` corrected by weighted least squares of the observed segments
    ``obs`` (``base_link``) against the map segments they match (module docstring)."""
    pose = np.asarray(pose, dtype=float).copy()
    if len(obs) == 0:
        return pose
    start = pose.copy()
    sig_rho = np.maximum(0.5 * (obs.t_rho[:, 3] - obs.t_rho[:, 0]), RHO_SIGMA_MIN)
    sig_th = np.maximum(0.5 * (obs.t_theta[:, 3] - obs.t_theta[:, 0]), THETA_SIGMA_MIN)
    lam = 1.0 / max(config.refine_prior, 1e-6) ** 2
    lam_th = 1.0 / max(math.radians(config.refine_prior_deg), 1e-9) ** 2
    if len(line_map) == 0:
        return start
    lines = _map_lines(line_map)
    rho_o = np.ascontiguousarray(obs.rho, dtype=float)
    theta_o = np.ascontiguousarray(obs.theta, dtype=float)
    mid = 0.5 * (obs.start + obs.end)
    for _ in range(3):
        idx, d, psi, u = _match(pose, rho_o, theta_o, mid, lines)
        m = idx >= 0
        if not m.any():
            return start
        w = 1.0 / sig_rho[m] ** 2
        a = u[m]
        # the prior pulls towards the grid's estimate, not towards the last iterate
        off = pose[:2] - start[:2]
        normal = (a * w[:, None]).T @ a + lam * np.eye(2)
        rhs = (a * w[:, None]).T @ (d[m] - obs.rho[m]) - lam * off
        pose[:2] += np.linalg.solve(normal, rhs)
        wt = 1.0 / sig_th[m] ** 2
        r = wrap_angle(psi[m] - obs.theta[m] - pose[2])
        turn = float(wrap_angle(pose[2] - start[2]))
        pose[2] += float((wt * r).sum() - lam_th * turn) / float(wt.sum() + lam_th)
    if (math.hypot(*(pose[:2] - start[:2])) > config.refine_max_shift
            or abs(wrap_angle(pose[2] - start[2])) > math.radians(config.refine_max_turn_deg)):
        return start
    pose[2] = float(wrap_angle(pose[2]))
    return pose
