"""Fault injection: a dropout removes exactly the readings in its window; a kidnapping
freezes the odometry there and keeps its shape after it."""

import numpy as np

from fuzzyseg_cli.config import Config
from fuzzyseg_cli.geometry import relative
from fuzzyseg_cli.sim.faults import drop_sensors, kidnap
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world


def _log():
    cfg = Config().sim
    cfg.duration = 12.0
    return simulate(load_world("office"), cfg, world_name="office")


def test_dropout_removes_the_window_only():
    log = _log()
    n_scans, n_sonar = len(log.scans), len(log.sonar)
    drop_sensors(log, 4.0, 6.0)
    for rec in (log.scans, log.sonar):
        t = (rec.stamps_ns - log.start_ns) / 1e9
        assert not ((t >= 4.0) & (t < 6.0)).any()
    assert n_scans - len(log.scans) == 20  # 10 Hz for 2 s
    assert 0 < n_sonar - len(log.sonar) < n_sonar


def test_kidnap_freezes_odometry_and_keeps_the_truth():
    log = _log()
    odom, truth = log.odom.poses.copy(), log.ground_truth.poses.copy()
    kidnap(log, 4.0, 6.0)
    t = (log.odom.stamps_ns - log.start_ns) / 1e9
    inside, after = (t >= 4.0) & (t < 6.0), np.flatnonzero(t >= 6.0)
    assert np.ptp(log.odom.poses[inside], axis=0).max() == 0.0
    np.testing.assert_array_equal(log.ground_truth.poses, truth)
    # the motion after the kidnapping is what the odometry recorded then
    np.testing.assert_allclose(relative(log.odom.poses[after[0]], log.odom.poses[after[-1]]),
                               relative(odom[after[0]], odom[after[-1]]), atol=1e-9)
