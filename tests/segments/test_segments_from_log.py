"""segments_from_log over a small synthetic log: frames, stamps and errors."""

import numpy as np
import pytest

from fuzzyseg_cli.config import Config
from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.records import LaserScans, Log, PoseTrack, SonarReadings
from fuzzyseg_cli.segments import segments_from_log
from fuzzyseg_cli.sim.sensors import cast_rays

T0 = 1_700_000_000_000_000_000
ANGLES = np.linspace(-np.pi / 2, np.pi / 2, 181)
# a corridor along x: walls at y = +1.5 and y = -1.2, an end wall at x = 8
STARTS = np.array([[-5.0, 1.5], [-5.0, -1.2], [8.0, -1.2]])
ENDS = np.array([[8.0, 1.5], [8.0, -1.2], [8.0, 1.5]])


def corridor_log(with_scans=True, seed=0):
    """The robot drives along y = 0 at 0.5 m/s for 6 s; odometry = truth."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, 6.0, 0.02)
    poses = np.column_stack([0.5 * t, np.zeros_like(t), np.zeros_like(t)])
    odom = PoseTrack(T0 + (t * 1e9).astype(np.int64), poses)
    scans = None
    if with_scans:
        ts = np.arange(0, 6.0, 0.1)
        rows = []
        for x in 0.5 * ts:
            d, _ = cast_rays(np.tile([x + 0.2, 0.0], (181, 1)), ANGLES, STARTS, ENDS)
            rows.append(d + rng.normal(0, 0.01, 181))
        scans = LaserScans(T0 + (ts * 1e9).astype(np.int64), np.array(rows, np.float32),
                           float(ANGLES[0]), float(ANGLES[1] - ANGLES[0]), 0.05, 8.0,
                           np.array([0.2, 0.0, 0.0]))
    # one left-looking transducer at 4 Hz
    tr = np.arange(0, 6.0, 0.25)
    ranges = (1.5 - 0.25) * (1 + rng.normal(0, 0.01, len(tr)))
    sonar = SonarReadings(T0 + (tr * 1e9).astype(np.int64), np.zeros(len(tr), np.int64), ranges,
                          np.array([[0.0, 0.25, np.pi / 2]]), np.deg2rad(25), 0.15, 5.0)
    return Log(odom=odom, scans=scans, sonar=sonar)


def test_laser_and_sonar_segments_in_base_link_at_each_scan():
    log = corridor_log()
    calls = []
    stamps, laser, sonar = segments_from_log(log, Config(),
                                             progress=lambda d, n: calls.append((d, n)))
    assert np.array_equal(stamps, log.scans.stamps_ns)
    assert len(laser) == len(sonar) == len(stamps)
    assert calls[-1] == (len(stamps), len(stamps))
    # the side walls stay at ρ = 1.5 (θ = 90°) and 1.2 (θ = −90°) in base_link
    last = laser[-1]
    assert np.any((np.abs(last.rho - 1.5) < 0.02) & (np.abs(last.theta - np.pi / 2) < 0.02))
    assert np.any((np.abs(last.rho - 1.2) < 0.02) & (np.abs(last.theta + np.pi / 2) < 0.02))
    # the end wall comes nearer as the robot drives: ρ = 8 − x in base_link
    x_last = 0.5 * 5.9
    assert np.any((np.abs(last.rho - (8.0 - x_last)) < 0.03) & (np.abs(last.theta) < 0.02))
    son = [s for s in sonar if len(s)]
    assert son, "the side sonar should trace the wall"
    for s in son:  # moved from odom into base_link: the wall is still 1.5 m to the left
        assert np.all(np.abs(s.rho - 1.5) < 0.06)
        assert np.all(np.abs(s.theta - np.pi / 2) < np.deg2rad(5))
    # the last extraction's sonar segment ends beside the robot (newest reading at x ≈ 0 in
    # base_link) and reaches back along the path (the buffer's 20 readings, 2.4 m)
    xs = sorted([son[-1].start[0, 0], son[-1].end[0, 0]])
    assert xs[1] == pytest.approx(0.0, abs=0.15)
    assert xs[0] == pytest.approx(-2.4, abs=0.2)


def test_sonar_only_log_is_extracted_on_a_fixed_period():
    log = corridor_log(with_scans=False)
    stamps, laser, sonar = segments_from_log(log, Config(), sensors=("sonar",))
    assert np.allclose(np.diff(stamps), 1e8)  # 10 Hz
    assert all(len(s) == 0 for s in laser)
    assert sum(len(s) for s in sonar) > 0


def test_unknown_or_missing_sensors_are_user_errors():
    with pytest.raises(FuzzysegError, match="unknown sensor"):
        segments_from_log(corridor_log(), Config(), sensors=("radar",))
    with pytest.raises(FuzzysegError, match="no laser scans"):
        segments_from_log(corridor_log(with_scans=False), Config(), sensors=("laser",))
    log = corridor_log()
    log.sonar = None
    with pytest.raises(FuzzysegError, match="no sonar"):
        segments_from_log(log, Config())
    stamps, laser, sonar = segments_from_log(log, Config(), sensors=("laser",))
    assert sum(len(s) for s in laser) > 0 and all(len(s) == 0 for s in sonar)


def test_median_scan_step_tells_dense_from_sparse_scans():
    """10 Hz scans at 0.5 m/s are 5 cm apart; every tenth of them is a sparse log (0.5 m),
    which the local map and the map builder treat as such (fusion.sparse_step)."""
    import dataclasses

    from fuzzyseg_cli.segments import median_scan_step

    log = corridor_log()
    assert median_scan_step(log) == pytest.approx(0.05, abs=1e-6)
    s = log.scans
    sparse = dataclasses.replace(log, scans=dataclasses.replace(
        s, stamps_ns=s.stamps_ns[::10], ranges=s.ranges[::10]))
    assert median_scan_step(sparse) == pytest.approx(0.5, abs=1e-6)
    assert median_scan_step(sparse) > Config().fusion.sparse_step > median_scan_step(log)
    assert median_scan_step(corridor_log(with_scans=False)) == 0.0
