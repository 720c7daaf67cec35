"""The simulated laser and sonar against independent geometry."""

import math

import numpy as np
import pytest

from fuzzyseg_cli.config import SimConfig
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.sim import sensors
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world


def _ray_hit(ox, oy, ang, a, b):
    """Independent scalar ray/segment intersection: distance or None."""
    dx, dy = math.cos(ang), math.sin(ang)
    ex, ey = b[0] - a[0], b[1] - a[1]
    den = dx * ey - dy * ex
    if abs(den) < 1e-12:
        return None
    t = ((a[0] - ox) * ey - (a[1] - oy) * ex) / den
    u = ((a[0] - ox) * dy - (a[1] - oy) * dx) / den
    return t if t > 1e-9 and 0 <= u <= 1 else None


@pytest.fixture(scope="module")
def office_log():
    return simulate(load_world("office"), SimConfig(duration=15.0, seed=3))


def test_laser_matches_independent_ray_cast(office_log):
    log, world = office_log, office_log.line_map
    scans, gt = log.scans, log.ground_truth
    checked = 0
    for k in range(0, len(scans), 15):
        pose = gt.poses[np.searchsorted(gt.stamps_ns, scans.stamps_ns[k])]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ox, oy = pose[0] + c * scans.mount[0], pose[1] + s * scans.mount[0]
        for i, beam in enumerate(scans.angles):
            best, mat = math.inf, None
            for a, b, m in zip(world.starts, world.ends, world.materials, strict=True):
                t = _ray_hit(ox, oy, pose[2] + beam, a, b)
                if t is not None and t < best and m != "glass":
                    best, mat = t, m
            expect = math.inf if (mat == "dark" or best > scans.range_max) else best
            got = float(scans.ranges[k, i])
            if math.isnan(got):  # a dropout
                continue
            if math.isinf(expect):
                assert math.isinf(got)
            else:
                assert abs(got - expect) < 5 * 0.01 + 1e-3
                checked += 1
    assert checked > 500


def test_laser_dropouts_are_rare_but_present(office_log):
    frac = np.isnan(office_log.scans.ranges).mean()
    assert 0.003 < frac < 0.03


def test_glass_is_passed_through_and_dark_gives_no_return():
    # a glass pane at x = 2 before a wall at x = 4, and a dark wall at y = 3
    world = LineMap(np.array([[2.0, -3.0], [4.0, -3.0], [-3.0, 3.0]]),
                    np.array([[2.0, 3.0], [4.0, 3.0], [3.0, 3.0]]),
                    np.array(["glass", "wall", "dark"]))
    angles = np.array([0.0, math.pi / 2])
    r = sensors.laser_ranges(world, np.array([[0.0, 0.0, 0.0]]), angles, 8.0)[0]
    assert r[0] == pytest.approx(4.0)
    assert np.isinf(r[1])
    # sonar echoes from both the glass and the dark surface
    rng = np.random.default_rng(0)
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi / 2]])
    echo = sensors.sonar_ranges(world, poses, math.radians(25), 7, math.radians(8), 5.0, 0.0, rng)
    assert echo == pytest.approx([2.0, 3.0])


def test_sonar_is_specular():
    wall = LineMap(np.array([[2.0, -10.0]]), np.array([[2.0, 10.0]]), np.array(["wall"]))
    rng = np.random.default_rng(0)
    yaws = np.radians([0.0, 15.0, 45.0])
    poses = np.column_stack([np.zeros(3), np.zeros(3), yaws])
    r = sensors.sonar_ranges(wall, poses, math.radians(25), 7, math.radians(8), 5.0, 0.0, rng)
    assert r[0] == pytest.approx(2.0)  # facing the wall
    assert r[1] == pytest.approx(2.0, abs=0.01)  # the normal is still inside the cone
    assert r[2] == 5.0  # 45° off the normal: the echo goes elsewhere, no reading


def _fan_echoes(world, son, poses, width, incidence_deg, steady=0):
    """Nearest surface of any kind, and nearest facing surface, over a fine fan of rays.

    With ``steady`` > 0 a facing ray counts only if the ``steady`` rays on each side hit
    the same segment (a surface well inside the fan, not an edge or an occluder's end).
    """
    fan = np.linspace(-0.5, 0.5, 81) * son.field_of_view * width
    near = np.full(len(poses), np.inf)
    facing_d = np.full(len(poses), np.inf)
    seg_angle = np.arctan2(*(world.ends - world.starts)[:, ::-1].T)
    for j in range(len(son.mounts)):
        sel = son.sensor == j
        sp = sensors.sensor_poses(poses[sel], son.mounts[j])
        rays = (sp[:, 2:3] + fan[None, :]).ravel()
        d, ix = sensors.cast_rays(np.repeat(sp[:, :2], len(fan), 0), rays, world.starts,
                                  world.ends)
        near[sel] = d.reshape(-1, len(fan)).min(axis=1)
        facing = (ix >= 0) & (np.abs(np.sin(rays - seg_angle[ix]))
                              >= math.cos(math.radians(incidence_deg)))
        if steady:
            grid = ix.reshape(-1, len(fan))
            same = np.zeros_like(grid, dtype=bool)
            same[:, steady:-steady] = True
            for k in range(1, steady + 1):
                same[:, steady:-steady] &= (grid[:, steady - k:len(fan) - steady - k]
                                            == grid[:, steady:-steady])
                same[:, steady:-steady] &= (grid[:, steady + k:len(fan) - steady + k]
                                            == grid[:, steady:-steady])
            facing &= same.ravel()
        facing_d[sel] = np.where(facing, d, np.inf).reshape(-1, len(fan)).min(axis=1)
    return near, facing_d


def test_sonar_readings_lie_within_cone_and_range(office_log):
    log, world = office_log, office_log.line_map
    son, gt = log.sonar, log.ground_truth
    assert len(son.mounts) == 17
    assert np.count_nonzero(np.abs(son.mounts[:, 2]) <= math.pi / 2 + 1e-9) >= 13
    assert np.all((son.ranges >= son.min_range) & (son.ranges <= son.max_range))
    # the true pose at each firing, interpolated
    t, tg = son.stamps_ns.astype(float), gt.stamps_ns.astype(float)
    poses = np.column_stack([np.interp(t, tg, gt.poses[:, 0]), np.interp(t, tg, gt.poses[:, 1]),
                             np.interp(t, tg, np.unwrap(gt.poses[:, 2]))])
    near, _ = _fan_echoes(world, son, poses, 1.1, 90.0)  # anything in (a bit more than) the cone
    # a surface squarely facing it, well inside the cone (±2.3° of rays hit it too)
    _, clear = _fan_echoes(world, son, poses, 0.8, 3.0, steady=9)
    _, loose = _fan_echoes(world, son, poses, 1.1, 10.0)
    got = son.ranges
    echo = got < son.max_range
    assert echo.mean() > 0.3
    # never nearer than any surface in the cone, never past a surface squarely facing it
    assert np.all(got[echo] >= near[echo] * (1 - 4 * 0.02) - 1e-6)
    facing = clear < son.max_range * 0.9
    assert np.all(got[facing] <= clear[facing] * (1 + 4 * 0.02) + 1e-6)
    # most echoes are direct ones; the rest are long (multipath)
    match = np.abs(got[echo] - loose[echo]) < 0.08 * loose[echo] + 0.02
    assert match.mean() > 0.75
    assert np.all(got[echo][~match] > near[echo][~match])


def test_each_sonar_fires_at_least_twice_a_second(office_log):
    son = office_log.sonar
    dur = (son.stamps_ns[-1] - son.stamps_ns[0]) / 1e9
    counts = np.bincount(son.sensor, minlength=17)
    assert counts.min() / dur >= 2.0

