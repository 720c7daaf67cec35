"""Sub-cell pose refinement: observed segments fitted to the map segments they match."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.geometry import inverse, line_from_endpoints, transform_points
from fuzzyseg_cli.grid.refine import match_segments, refine_pose
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.records import FuzzySegments, Sensor

ROOM = LineMap(np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0]]),
               np.array([[6.0, 0.0], [6.0, 4.0], [0.0, 4.0], [0.0, 0.0]]),
               np.array(["wall"] * 4))


def _seen(pose: np.ndarray, line_map: LineMap, half_rho: float = 0.02,
          half_theta: float = math.radians(1.0)) -> FuzzySegments:
    """Each map segment as the robot at ``pose`` sees it (``base_link``), exactly."""
    to_robot = inverse(pose)
    s = transform_points(to_robot, line_map.starts)
    e = transform_points(to_robot, line_map.ends)
    rho, theta = line_from_endpoints(s, e)
    n = len(rho)
    t_rho = np.tile([-half_rho, -half_rho / 2, half_rho / 2, half_rho], (n, 1))
    t_theta = np.tile([-half_theta, -half_theta / 2, half_theta / 2, half_theta], (n, 1))
    return FuzzySegments(rho, theta, t_rho, t_theta, s, e, np.full(n, 100),
                         np.full(n, int(Sensor.LASER), np.int8), np.zeros(n, np.int64))


def test_refinement_recovers_a_pose_off_by_part_of_a_cell():
    true = np.array([2.3, 1.7, 0.4])
    obs = _seen(true, ROOM)
    off = true + np.array([0.06, -0.04, math.radians(2.0)])
    idx, *_ = match_segments(off, obs, ROOM)
    assert sorted(idx.tolist()) == [0, 1, 2, 3]
    got = refine_pose(off, obs, ROOM, GridConfig(refine_prior=1.0, refine_prior_deg=20.0))
    assert math.hypot(*(got[:2] - true[:2])) < 0.005
    assert abs(got[2] - true[2]) < math.radians(0.05)


def test_a_corridor_does_not_move_the_pose_along_it():
    """Two parallel walls fix the position across the corridor only; the prior keeps the
    grid's position along it."""
    corridor = LineMap(np.array([[0.0, 0.0], [0.0, 2.0]]), np.array([[20.0, 0.0], [20.0, 2.0]]),
                       np.array(["wall"] * 2))
    true = np.array([8.0, 1.2, 0.0])
    off = np.array([8.3, 1.1, 0.0])
    got = refine_pose(off, _seen(true, corridor), corridor, GridConfig())
    assert got[1] == pytest.approx(1.2, abs=0.01)
    assert got[0] == pytest.approx(8.3, abs=0.01)


def test_no_match_or_too_far_leaves_the_pose():
    true = np.array([2.3, 1.7, 0.4])
    obs = _seen(true, ROOM)
    far = true + np.array([0.0, 0.0, math.radians(30.0)])  # no segment matches at 30°
    assert np.allclose(refine_pose(far, obs, ROOM, GridConfig()), far)
    assert np.allclose(refine_pose(true, FuzzySegments.empty(), ROOM, GridConfig()), true)


def _match_reference(pose, obs, line_map):
    """match_segments as whole-array numpy (the compiled kernel must give the same bits)."""
    from fuzzyseg_cli.geometry import wrap_angle
    from fuzzyseg_cli.grid.refine import EXTENT_MARGIN, MATCH_RHO, MATCH_THETA

    n = len(obs)
    idx = np.full(n, -1, np.int64)
    p, phi = line_from_endpoints(line_map.starts, line_map.ends)
    x, y, th = (float(v) for v in pose)
    s = x * np.cos(phi) + y * np.sin(phi) - p
    psi = np.where(s > 0, phi + np.pi, phi)
    d = np.abs(s)
    e_rho = d[None, :] - obs.rho[:, None]
    e_th = wrap_angle(psi[None, :] - obs.theta[:, None] - th)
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


def test_compiled_matching_equals_the_numpy_reference_to_the_bit():
    rng = np.random.default_rng(5)
    starts = rng.uniform(0.0, 8.0, (40, 2))
    walls = LineMap(starts, starts + rng.uniform(-3.0, 3.0, (40, 2)), np.array(["wall"] * 40))
    for _ in range(30):
        true = np.array([*rng.uniform(1.0, 7.0, 2), rng.uniform(-math.pi, math.pi)])
        obs = _seen(true, walls)
        off = true + rng.normal(0.0, [0.1, 0.1, 0.05])
        got, want = match_segments(off, obs, walls), _match_reference(off, obs, walls)
        assert (got[0] >= 0).any()
        for a, b in zip(got, want, strict=True):
            assert a.tobytes() == b.tobytes()
