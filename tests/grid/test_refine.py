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
