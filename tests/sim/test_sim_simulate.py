"""simulate(): the log's content, rates and determinism."""

import dataclasses

import numpy as np
import pytest

from fuzzyseg_cli.config import SimConfig
from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.sim.simulate import EPOCH_NS, simulate
from fuzzyseg_cli.sim.worlds import load_world


def _arrays(log):
    return [log.odom.stamps_ns, log.odom.poses, log.odom.velocities, log.ground_truth.poses,
            log.scans.stamps_ns, log.scans.ranges, log.sonar.stamps_ns, log.sonar.sensor,
            log.sonar.ranges]


def test_same_seed_same_log_and_different_seed_different_log():
    world = load_world("office")
    a = simulate(world, SimConfig(duration=10.0, seed=11))
    b = simulate(world, SimConfig(duration=10.0, seed=11))
    c = simulate(world, SimConfig(duration=10.0, seed=12))
    for x, y in zip(_arrays(a), _arrays(b), strict=True):
        np.testing.assert_array_equal(x, y)
    assert a.metadata == b.metadata
    assert not np.array_equal(a.ground_truth.poses[:, :2], c.ground_truth.poses[:, :2])
    assert not np.array_equal(a.scans.ranges, c.scans.ranges)


def test_log_content_and_rates():
    cfg = SimConfig(duration=12.0, seed=1)
    progress = []
    log = simulate(load_world("corridor"), cfg, progress=lambda d, t: progress.append((d, t)),
                   world_name="corridor")
    odom, gt, scans, son = log.odom, log.ground_truth, log.scans, log.sonar
    assert log.start_ns == EPOCH_NS
    assert (odom.frame_id, odom.child_frame_id, gt.frame_id) == ("odom", "base_link", "map")
    assert odom.poses[0] == pytest.approx([0.0, 0.0, 0.0])
    assert np.all(np.abs(odom.poses[:, 2]) <= np.pi) and np.all(np.abs(gt.poses[:, 2]) <= np.pi)
    np.testing.assert_array_equal(odom.stamps_ns, gt.stamps_ns)
    assert np.all(np.diff(odom.stamps_ns) == 20_000_000)  # 50 Hz
    assert np.all(np.diff(scans.stamps_ns) == 100_000_000)  # 10 Hz
    assert scans.ranges.shape == (121, 181) and scans.ranges.dtype == np.float32
    assert scans.angle_min == pytest.approx(-np.pi / 2)
    assert scans.angle_increment == pytest.approx(np.pi / 180)
    assert scans.mount == pytest.approx([0.2, 0.0, 0.0])
    assert np.all(np.diff(son.stamps_ns) >= 0)
    assert son.field_of_view == pytest.approx(np.radians(25.0))
    meta = log.metadata["fuzzyseg.sim"]
    assert meta["world"] == "corridor" and meta["seed"] == "1"
    assert all(isinstance(v, str) for v in meta.values())
    assert meta["sim.laser_range_max"] == "8.0"
    assert log.line_map is not None and len(log.line_map) > 50
    assert progress[-1][0] == progress[-1][1] and len(progress) > 2


def test_fine_laser_option():
    cfg = dataclasses.replace(SimConfig(duration=3.0, seed=0), laser_beams=361)
    log = simulate(load_world("lab"), cfg)
    assert log.scans.ranges.shape[1] == 361
    assert log.scans.angle_increment == pytest.approx(np.pi / 360)


@pytest.mark.parametrize("change", [{"duration": 0.0}, {"odom_rate": 33.0}, {"v_min": 0.9},
                                    {"laser_mount": (0.2, 0.0)}])
def test_bad_parameters_are_user_errors(change):
    with pytest.raises(FuzzysegError):
        simulate(load_world("office"), dataclasses.replace(SimConfig(duration=5.0), **change))
