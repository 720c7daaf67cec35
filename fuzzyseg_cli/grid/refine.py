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

import numpy as np

from ..config import GridConfig
from ..geometry import line_from_endpoints, wrap_angle
from ..linemap import LineMap
from ..records import FuzzySegments

RHO_SIGMA_MIN = 0.02  # m, floor of σ_ρ (map and pose imprecision beyond the segment's own)
THETA_SIGMA_MIN = math.radians(0.5)  # rad, floor of σ_θ
MATCH_RHO = 0.25  # m, a match's ρ residual must be below this
MATCH_THETA = math.radians(8.0)  # rad, ... and its heading residual below this
EXTENT_MARGIN = 0.5  # m, the observed midpoint may lie this far beyond the map segment


def match_segments(pose: np.ndarray, obs: FuzzySegments, line_map: LineMap
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For each observed segment, the map segment it fits at ``pose`` (``map``):
    ``(index (n,) or -1, d (n,) [m] distance from the pose to the matched line,
    ψ (n,) [rad] direction of its normal from the pose, u (n, 2))``."""
    n = len(obs)
    idx = np.full(n, -1, np.int64)
    if n == 0 or len(line_map) == 0:
        return idx, np.zeros(n), np.zeros(n), np.zeros((n, 2))
    p, phi = line_from_endpoints(line_map.starts, line_map.ends)
    x, y, th = (float(v) for v in pose)
    s = x * np.cos(phi) + y * np.sin(phi) - p  # (S,)
    psi = np.where(s > 0, phi + np.pi, phi)
    d = np.abs(s)
    # residuals (n, S)
    e_rho = d[None, :] - obs.rho[:, None]
    e_th = wrap_angle(psi[None, :] - obs.theta[:, None] - th)
    # the observed midpoint, placed through the pose, projects onto the map segment
    mid = 0.5 * (obs.start + obs.end)
    c, sn = math.cos(th), math.sin(th)
    mx, my = x + c * mid[:, 0] - sn * mid[:, 1], y + sn * mid[:, 0] + c * mid[:, 1]
    seg = line_map.ends - line_map.starts
    length = np.linalg.norm(seg, axis=1)
    unit = seg / np.maximum(length, 1e-12)[:, None]
    t = ((mx[:, None] - line_map.starts[None, :, 0]) * unit[None, :, 0]
         + (my[:, None] - line_map.starts[None, :, 1]) * unit[None, :, 1])
    inside = (t >= -EXTENT_MARGIN) & (t <= length[None, :] + EXTENT_MARGIN)
    ok = (np.abs(e_rho) < MATCH_RHO) & (np.abs(e_th) < MATCH_THETA) & inside
    cost = np.where(ok, (e_rho / MATCH_RHO) ** 2 + (e_th / MATCH_THETA) ** 2, np.inf)
    best = np.argmin(cost, axis=1)
    found = np.isfinite(cost[np.arange(n), best])
    idx[found] = best[found]
    u = np.stack([np.cos(psi[best]), np.sin(psi[best])], axis=1)
    return idx, d[best], psi[best], u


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
    for _ in range(3):
        idx, d, psi, u = match_segments(pose, obs, line_map)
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
