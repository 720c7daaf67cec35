"""Simulated range sensors: a SICK LMS-like laser and a ring of sonar transducers.

Everything is batched ray casting against all segments of a line map (a compiled
numba kernel, cached). Poses are ``(x, y, yaw)`` in ``map``; sensor mounts ``(x, y, yaw)`` in
``base_link``; ranges in metres.

Materials (docs/formats.md): the laser passes through ``glass`` and gets no return from ``dark``;
sonar echoes from every material, but only where the incidence allows a direct echo.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..linemap import LineMap


@njit(cache=True)
def _cast_kernel(ox, oy, dx, dy, ax, ay, ex, ey, dist, index):  # pragma: no cover - numba
    for r in range(len(ox)):
        best = np.inf
        bj = -1
        for j in range(len(ax)):
            denom = dx[r] * ey[j] - dy[r] * ex[j]
            if abs(denom) < 1e-12:
                continue
            wx = ax[j] - ox[r]
            wy = ay[j] - oy[r]
            t = (wx * ey[j] - wy * ex[j]) / denom
            if t <= 1e-9 or t >= best:
                continue
            u = (wx * dy[r] - wy * dx[r]) / denom
            if 0.0 <= u <= 1.0:
                best = t
                bj = j
        dist[r] = best
        index[r] = bj


def cast_rays(origins: np.ndarray, angles: np.ndarray, starts: np.ndarray,
              ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest intersection of each ray with the segments.

    ``origins`` (R, 2) [m] and ``angles`` (R,) [rad] in the map frame; ``starts``, ``ends``
    (S, 2) [m]. Returns ``dist`` (R,) [m] (inf where nothing is hit) and ``index`` (R,) of
    the segment hit (-1 where nothing is hit).
    """
    origins = np.ascontiguousarray(np.asarray(origins, dtype=float).reshape(-1, 2))
    angles = np.asarray(angles, dtype=float).reshape(-1)
    n = len(origins)
    dist = np.full(n, np.inf)
    index = np.full(n, -1, dtype=np.int64)
    if len(starts) == 0 or n == 0:
        return dist, index
    a = np.asarray(starts, dtype=float).reshape(-1, 2)
    e = np.asarray(ends, dtype=float).reshape(-1, 2) - a
    _cast_kernel(np.ascontiguousarray(origins[:, 0]), np.ascontiguousarray(origins[:, 1]),
                 np.cos(angles), np.sin(angles), np.ascontiguousarray(a[:, 0]),
                 np.ascontiguousarray(a[:, 1]), np.ascontiguousarray(e[:, 0]),
                 np.ascontiguousarray(e[:, 1]), dist, index)
    return dist, index


def sensor_poses(poses: np.ndarray, mount: np.ndarray) -> np.ndarray:
    """Map-frame poses (N, 3) of a sensor with ``mount`` (x, y, yaw) on robots at ``poses``."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return np.column_stack([poses[:, 0] + c * mount[0] - s * mount[1],
                            poses[:, 1] + s * mount[0] + c * mount[1],
                            poses[:, 2] + mount[2]])


def laser_angles(beams: int, fov: float) -> np.ndarray:
    """Beam angles in the laser frame [rad], centred on its x axis, ``fov`` [rad] wide."""
    if beams < 2:
        return np.zeros(1)
    return np.linspace(-fov / 2.0, fov / 2.0, beams)


def laser_ranges(world: LineMap, laser_poses: np.ndarray, angles: np.ndarray,
                 range_max: float) -> np.ndarray:
    """Noise-free laser ranges (N, B) [m] from laser poses (N, 3) in ``map``.

    Glass is passed through (the beam hits what lies behind it); a beam ending on a dark
    surface, or with nothing within ``range_max``, has no return (inf).
    """
    laser_poses = np.asarray(laser_poses, dtype=float).reshape(-1, 3)
    keep = world.materials != "glass"
    starts, ends, mats = world.starts[keep], world.ends[keep], world.materials[keep]
    n, b = len(laser_poses), len(angles)
    origins = np.repeat(laser_poses[:, :2], b, axis=0)
    ray_angles = (laser_poses[:, 2:3] + np.asarray(angles)[None, :]).reshape(-1)
    dist, idx = cast_rays(origins, ray_angles, starts, ends)
    dark = (idx >= 0) & (mats[np.maximum(idx, 0)] == "dark")
    dist[dark | (dist > range_max)] = np.inf
    return dist.reshape(n, b)


def add_laser_noise(ranges: np.ndarray, rng: np.random.Generator, noise: float,
                    dropout: float, range_min: float, range_max: float) -> np.ndarray:
    """Gaussian range noise ``noise`` [m] and random dropouts (NaN), as float32 (N, B)."""
    out = ranges + rng.normal(0.0, noise, ranges.shape)
    out[~np.isfinite(ranges)] = np.inf
    out[np.isfinite(out) & (out >= range_max)] = np.inf
    out[np.isfinite(out) & (out < range_min)] = np.nan
    out[rng.random(ranges.shape) < dropout] = np.nan
    return out.astype(np.float32)


def sonar_mounts() -> np.ndarray:
    """The 17 transducer poses (x, y, yaw) in ``base_link`` [m, m, rad].

    Seven on the front face (0°, ±12°, ±25°, ±40°), two on the front corners (±60°), three
    on each side (±90°) and two on the rear corners (±150°): mostly forward and sideways,
    like the paper's ATRV Jr.
    """
    deg = np.deg2rad
    rows = [(0.39, 0.0, 0.0)]
    for a, y in ((12.0, 0.08), (25.0, 0.15), (40.0, 0.22)):
        rows += [(0.38, y, deg(a)), (0.38, -y, -deg(a))]
    rows += [(0.33, 0.26, deg(60.0)), (0.33, -0.26, -deg(60.0))]
    for x in (0.2, 0.0, -0.2):
        rows += [(x, 0.28, deg(90.0)), (x, -0.28, -deg(90.0))]
    rows += [(-0.36, 0.24, deg(150.0)), (-0.36, -0.24, -deg(150.0))]
    return np.array(rows)


def sonar_ranges(world: LineMap, sonar_poses: np.ndarray, cone: float, rays: int,
                 incidence_max: float, range_max: float, multipath: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Noise-free sonar readings (M,) [m] from transducer poses (M, 3) in ``map``.

    ``rays`` rays span the cone ``cone`` [rad]; a ray gives a direct echo when the angle
    between it and the normal of the surface it hits is below ``incidence_max`` [rad]. The
    reading is the nearest direct echo within ``range_max``. Without one (specular
    reflection) the reading is ``range_max`` (no echo) or, with probability ``multipath``,
    the length of the central ray's path bounced once off the surface: too long.
    """
    sonar_poses = np.asarray(sonar_poses, dtype=float).reshape(-1, 3)
    m = len(sonar_poses)
    offsets = np.linspace(-cone / 2.0, cone / 2.0, rays) if rays > 1 else np.zeros(1)
    origins = np.repeat(sonar_poses[:, :2], len(offsets), axis=0)
    ray_angles = (sonar_poses[:, 2:3] + offsets[None, :]).reshape(-1)
    dist, idx = cast_rays(origins, ray_angles, world.starts, world.ends)
    e = world.ends - world.starts
    seg_angle = np.arctan2(e[:, 1], e[:, 0])
    hit = idx >= 0
    # angle between the ray and the segment's normal = 90° - angle between ray and segment
    rel = np.abs(np.sin(ray_angles - seg_angle[np.maximum(idx, 0)]))
    direct = hit & (rel >= np.cos(incidence_max)) & (dist <= range_max)
    echo = np.where(direct, dist, np.inf).reshape(m, len(offsets)).min(axis=1)
    out = np.where(np.isfinite(echo), echo, range_max)
    # specular misses: sometimes a multipath echo along the central ray, bounced once
    centre = len(offsets) // 2
    c_dist = dist.reshape(m, -1)[:, centre]
    c_idx = idx.reshape(m, -1)[:, centre]
    cand = np.flatnonzero(~np.isfinite(echo) & (c_idx >= 0) & (c_dist < range_max)
                          & (rng.random(m) < multipath))
    if len(cand):
        ang = ray_angles.reshape(m, -1)[cand, centre]
        hit_pts = sonar_poses[cand, :2] + c_dist[cand, None] * np.column_stack(
            [np.cos(ang), np.sin(ang)])
        refl = 2.0 * seg_angle[c_idx[cand]] - ang  # mirror the direction about the surface
        back = hit_pts + 1e-6 * np.column_stack([np.cos(refl), np.sin(refl)])
        d2, _ = cast_rays(back, refl, world.starts, world.ends)
        total = c_dist[cand] + d2
        good = total < range_max
        out[cand[good]] = total[good]
    return out


def add_sonar_noise(ranges: np.ndarray, rng: np.random.Generator, noise: float,
                    range_min: float, range_max: float) -> np.ndarray:
    """Relative Gaussian noise ``noise`` on echoes; misses stay at ``range_max``."""
    echo = ranges < range_max
    out = np.where(echo, ranges * (1.0 + rng.normal(0.0, noise, ranges.shape)), range_max)
    return np.clip(out, range_min, range_max)
