"""Skid-steer motion and wheel odometry of the simulated ATRV Jr."""

import dataclasses

import numpy as np
import pytest

from fuzzyseg_cli.config import SimConfig
from fuzzyseg_cli.sim import robot
from fuzzyseg_cli.sim.simulate import simulate
from fuzzyseg_cli.sim.worlds import load_world


def _odom_in_map(log):
    """Odometry expressed in ``map`` from the true start pose, yaw unwrapped."""
    x0, y0, t0 = log.ground_truth.poses[0]
    od = log.odom.poses
    c, s = np.cos(t0), np.sin(t0)
    return np.column_stack([x0 + c * od[:, 0] - s * od[:, 1], y0 + s * od[:, 0] + c * od[:, 1],
                            np.unwrap(od[:, 2]) + t0])


def test_slip_process_statistics():
    s = robot.slip_process(200_000, 0.01, 0.87, 0.03, 6.0, np.random.default_rng(1))
    assert s.mean() == pytest.approx(0.87, abs=0.01)
    assert s.std() == pytest.approx(0.03, rel=0.3)
    assert np.abs(np.diff(s)).max() < 0.01  # slowly varying, not white
    assert s.min() >= 0.5 and s.max() <= 1.0


def test_vectorised_and_stepwise_integration_agree():
    rng = np.random.default_rng(2)
    v, w = rng.uniform(0, 0.6, 500), rng.uniform(-0.6, 0.6, 500)
    track = robot.integrate_track(np.array([1.0, 2.0, 0.3]), v, w, 0.01)
    pose = (1.0, 2.0, 0.3)
    for a, b in zip(v, w, strict=True):
        pose = robot.integrate_step(pose, a, 0.0, b, 0.01)
    assert track[-1] == pytest.approx(pose)


def test_odometry_is_exact_without_slip_or_noise():
    cfg = dataclasses.replace(SimConfig(duration=15.0, seed=4), slip_std=0.0, odom_slip=0.87,
                              slip_mean=0.87, lateral_skid=0.0, forward_slip=0.0,
                              encoder_noise=0.0, wheel_scale_std=0.0)
    log = simulate(load_world("office"), cfg)
    odo = _odom_in_map(log)
    gt = log.ground_truth.poses
    assert np.abs(odo[:, :2] - gt[:, :2]).max() < 1e-6
    assert np.abs(np.angle(np.exp(1j * (odo[:, 2] - gt[:, 2])))).max() < 1e-6


@pytest.mark.parametrize("world,seed", [("office", 0), ("corridor", 1)])
def test_odometry_drifts_realistically(world, seed):
    log = simulate(load_world(world), SimConfig(duration=20.0, seed=seed))
    gt = log.ground_truth.poses
    odo = _odom_in_map(log)
    dyaw = np.degrees(np.abs(odo[:, 2] - np.unwrap(gt[:, 2])))
    assert dyaw[-1] > 0.05  # odometry does drift ...
    assert dyaw.max() < 15.0  # ... but a few degrees in 20 s, not wildly
    true_len = np.linalg.norm(np.diff(gt[:, :2], axis=0), axis=1).sum()
    odo_len = np.linalg.norm(np.diff(log.odom.poses[:, :2], axis=0), axis=1).sum()
    assert true_len > 3.0
    assert 0.8 < odo_len / true_len < 1.2
    assert odo_len != pytest.approx(true_len, rel=1e-4)


def test_true_twist_slips_and_skids():
    v, lat, w = robot.true_twist(np.array([0.4]), np.array([0.6]), 0.5, np.array([0.85]),
                                 0.02, 0.08)
    assert w[0] == pytest.approx(0.85 * 0.2 / 0.5)  # less yaw than the kinematic model
    assert v[0] == pytest.approx(0.5 * 0.98)
    assert lat[0] < 0  # a left arc skids outward, to the right


def test_true_yaw_rate_differs_from_odometry_by_a_varying_slip():
    cfg = dataclasses.replace(SimConfig(duration=20.0, seed=5), encoder_noise=0.0,
                              wheel_scale_std=0.0)
    log = simulate(load_world("lab"), cfg)
    w_true = log.ground_truth.velocities[:, 1]
    w_odo = log.odom.velocities[:, 1]
    turning = np.abs(w_odo) > 0.2
    assert turning.sum() > 20
    ratio = w_true[turning] / w_odo[turning] * cfg.odom_slip  # = the slip factor
    assert np.median(ratio) == pytest.approx(cfg.slip_mean, abs=0.06)
    assert np.ptp(ratio) > 0.01  # it varies over time
    speed = log.ground_truth.velocities[:, 0]
    assert speed.max() <= cfg.v_max + 1e-9
