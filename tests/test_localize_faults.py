"""Faults in the data: a laser dropout, a kidnapping, odometry jumps, odd stamps.

The run goes on, reports not converged while it does not know, and recovers
(docs/formats.md "Localization results": cycles during a gap).
"""

import copy

import numpy as np
import pytest

from fuzzyseg_cli.config import Config
from fuzzyseg_cli.geometry import interpolate_track
from fuzzyseg_cli.localize import gap_cycles, localize
from fuzzyseg_cli.records import LaserScans, PoseTrack
from fuzzyseg_cli.sim.faults import drop_sensors, kidnap
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world

GAP = (40.0, 50.0)  # s, the laser dropout
KIDNAP = (40.0, 70.0)  # s, carried away with sensors off and wheels still


@pytest.fixture(scope="module")
def office():
    cfg = Config().sim
    cfg.duration = 85.0
    return simulate(load_world("office"), cfg, world_name="office")


def _run(log):
    run = localize(log, log.line_map, Config())
    est = run.estimates
    gt, _, _ = interpolate_track(log.ground_truth.stamps_ns, log.ground_truth.poses,
                                 est.stamps_ns)
    err = np.hypot(*(est.poses[:, :2] - gt[:, :2]).T)
    t = (est.stamps_ns - log.start_ns) / 1e9
    assert np.isfinite(est.poses).all()
    return t, err, est.converged, est


def test_gap_cycles_fill_a_dropout_at_the_scan_period():
    scans = np.arange(0, 50, dtype=np.int64) * 100
    scans = np.concatenate([scans[:10], scans[30:]])  # 2 s missing
    stamps, index = gap_cycles(scans)
    assert np.all(np.diff(stamps) == 100) and len(stamps) == 50
    assert (index == -1).sum() == 20 and set(index[index >= 0]) == set(range(len(scans)))


@pytest.mark.slow
def test_laser_dropout_estimates_go_on_and_recover(office):
    log = copy.deepcopy(office)
    drop_sensors(log, *GAP)
    t, err, conv, est = _run(log)
    gap = (t >= GAP[0]) & (t < GAP[1])
    assert gap.sum() >= 95  # estimates at the scan period through the 10 s gap
    assert not conv[gap].any()  # not converged while unseen
    width = est.box_x[:, 1] - est.box_x[:, 0]
    assert width[gap][-1] > width[gap][0]  # the box grows
    back = (t >= GAP[1]) & conv & (err < 0.3)
    assert back.any() and t[back][0] - GAP[1] < 5.0  # localized again within 5 s
    assert not (conv & (err > 0.3)).any()


@pytest.mark.slow
def test_kidnapped_robot_is_never_converged_while_off(office):
    log = copy.deepcopy(office)
    kidnap(log, *KIDNAP)
    t, err, conv, _ = _run(log)
    assert err[t > KIDNAP[1]].max() > 2.0  # it was really carried away
    assert not (conv & (err > 0.3)).any()
    back = (t >= KIDNAP[1]) & conv & (err < 0.3)
    assert back.any()  # and found again


@pytest.mark.slow
def test_odometry_jump_and_odd_stamps(office):
    log = copy.deepcopy(office)
    o = log.odom
    poses = o.poses.copy()
    t = (o.stamps_ns - log.start_ns) / 1e9
    poses[t > 40.0, :2] += [1.5, -1.0]  # the odometry jumps 1.8 m
    # duplicate and backwards stamps
    stamps = o.stamps_ns.copy()
    stamps[500] = stamps[499]
    stamps[700], stamps[701] = stamps[701], stamps[700]
    log.odom = PoseTrack(stamps, poses, o.frame_id, o.child_frame_id, None)
    s = log.scans
    st = s.stamps_ns.copy()
    st[300] = st[299]
    log.scans = LaserScans(st, s.ranges, s.angle_min, s.angle_increment, s.range_min,
                           s.range_max, s.mount, s.frame_id)
    t, err, conv, _ = _run(log)
    assert not (conv & (err > 0.3)).any()
    assert conv[t > 60].mean() > 0.5  # recovered after the jump


def test_a_wall_split_into_pieces_is_indexed_as_one():
    from fuzzyseg_cli.linemap import LineMap
    t = np.linspace(0, 10, 1001)
    pieces = LineMap(np.column_stack([t[:-1], np.zeros(1000)]),
                     np.column_stack([t[1:], np.zeros(1000)]), ["wall"] * 1000)
    other = LineMap([[0, 1], [5, 1], [0, 2]], [[4, 1], [9, 1], [3, 2.5]],
                    ["wall", "wall", "glass"])
    merged = pieces.merged()
    assert len(merged) == 1
    np.testing.assert_allclose(np.sort(np.r_[merged.starts[0, 0], merged.ends[0, 0]]), [0, 10],
                               atol=1e-9)
    assert len(other.merged()) == 3  # a 1 m gap, another line: kept apart
