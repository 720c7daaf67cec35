"""Routes: the robot tours the world without touching anything."""

import json

import numpy as np
import pytest

from fuzzyseg_cli.config import SimConfig
from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.sim import route
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import WORLDS, load_world


def _tiny_world() -> LineMap:
    """A 6 x 4 m room split by a wall with a 1.3 m doorway, and a crate."""
    segs = [((0, 0), (6, 0)), ((6, 0), (6, 4)), ((6, 4), (0, 4)), ((0, 4), (0, 0)),
            ((3, 0), (3, 1.4)), ((3, 2.7), (3, 4)),
            ((4.3, 2.8), (5.0, 2.8)), ((5.0, 2.8), (5.0, 3.4)), ((5.0, 3.4), (4.3, 3.4)),
            ((4.3, 3.4), (4.3, 2.8))]
    return LineMap(np.array([a for a, _ in segs], float), np.array([b for _, b in segs], float),
                   np.array(["wall"] * len(segs)))


def _dense(path, step=0.02):
    return np.vstack([a + np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / step)))[:, None]
                      * (b - a) for a, b in zip(path[:-1], path[1:], strict=True)])


@pytest.mark.parametrize("name,seed", [("office", 0), ("corridor", 1), ("lab", 2), ("tiny", 3)])
def test_robot_never_touches_a_wall(name, seed):
    world = _tiny_world() if name == "tiny" else load_world(name)
    cfg = SimConfig(duration=20.0, seed=seed)
    log = simulate(world, cfg)
    d = route.distance_to_segments(log.ground_truth.poses[:, :2], world.starts, world.ends)
    assert d.min() > cfg.robot_radius
    assert np.linalg.norm(np.diff(log.ground_truth.poses[:, :2], axis=0), axis=1).sum() > 3.0


@pytest.mark.parametrize("name", [*WORLDS, "tiny"])
def test_whole_tour_keeps_clearance_and_visits_the_world(name):
    world = _tiny_world() if name == "tiny" else load_world(name)
    cfg = SimConfig()
    path = route.auto_route(world, cfg, np.random.default_rng(7), 120.0)
    pts = _dense(path)
    d = route.distance_to_segments(pts, world.starts, world.ends)
    assert d.min() > cfg.robot_radius + cfg.clearance_margin - 0.06
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() >= 120.0
    # the tour spreads: it passes within 1.5 m of most of the free space
    grid = route.planning_grid(world, cfg)
    free = grid.centres(np.flatnonzero(grid.free.ravel()))[::7]
    near = np.array([np.min(np.hypot(*(pts[::5] - p).T)) for p in free])
    assert np.mean(near < 1.5) > 0.8


def test_office_rooms_are_all_reachable():
    grid = route.planning_grid(load_world("office"), SimConfig())
    rooms = [(1.8, 2.5), (5.4, 3.0), (8.6, 2.5), (2.6, 6.2), (7.9, 7.0), (11.2, 6.0)]
    idx = grid.flat_index(np.array(rooms))
    assert np.all(grid.free.ravel()[idx])


def test_user_route_starts_at_first_waypoint_and_ends_at_last(tmp_path):
    f = tmp_path / "route.json"
    f.write_text(json.dumps({"waypoints": [[1.5, 4.7], [8.0, 4.7], [8.6, 2.2]]}))
    wps = route.load_route(f)
    log = simulate(load_world("office"), SimConfig(duration=120.0, seed=0), route=wps)
    gt = log.ground_truth.poses
    assert gt[0, :2] == pytest.approx([1.5, 4.7])
    assert np.hypot(*(gt[-1, :2] - [8.6, 2.2])) < 0.2
    assert (log.end_ns - log.start_ns) / 1e9 < 100.0  # the log ends with the route


def test_load_route_csv_and_errors(tmp_path):
    f = tmp_path / "r.csv"
    f.write_text("x,y\n1.0,2.0\n3.5, 4\n")
    assert route.load_route(f) == pytest.approx(np.array([[1.0, 2.0], [3.5, 4.0]]))
    bad = tmp_path / "bad.csv"
    bad.write_text("1,2\n3\n")
    with pytest.raises(FuzzysegError):
        route.load_route(bad)
    with pytest.raises(FuzzysegError, match="no such"):
        route.load_route(tmp_path / "missing.json")
    j = tmp_path / "bad.json"
    j.write_text('{"points": []}')
    with pytest.raises(FuzzysegError, match="waypoints"):
        route.load_route(j)


def test_waypoint_inside_a_wall_is_refused():
    with pytest.raises(FuzzysegError, match="not in free space"):
        route.plan_route(load_world("office"), SimConfig(), np.array([[1.5, 4.7], [3.6, 1.0]]))
