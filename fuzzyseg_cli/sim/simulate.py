"""Simulate a robot log: drive an ATRV Jr-like base through a world and record its sensors.

The motion is integrated at ``sim_rate`` (100 Hz): a path follower, driven by the true
pose like a human driver, commands speed and yaw rate at ``control_rate``; the skid-steer
base follows with slip (:mod:`.robot`). Afterwards the recorded trajectory is sensed in
batches (:mod:`.sensors`): laser scans at ``laser_rate``, sonar firings in interleaved
groups, wheel odometry (frame ``odom``, starting at (0, 0, 0)) and ground truth (frame
``map``) at ``odom_rate``. Every random number comes from ``config.seed``, and stamps
start at the fixed :data:`EPOCH_NS`, so a seed gives the same log byte for byte.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from ..config import SimConfig
from ..errors import FuzzysegError
from ..geometry import wrap_angle
from ..linemap import LineMap
from ..records import LaserScans, Log, PoseTrack, SonarReadings
from . import robot, sensors
from . import route as route_mod

EPOCH_NS = 1_700_000_000_000_000_000  # ns, stamp of the first reading of every simulated log


def _check(config: SimConfig) -> None:
    positive = ("duration", "sim_rate", "odom_rate", "control_rate", "robot_radius", "track",
                "v_max", "w_max", "accel", "yaw_accel", "laser_range_max", "laser_rate",
                "sonar_range_max", "sonar_rate", "route_cell", "lookahead", "waypoint_area")
    for name in positive:
        if not getattr(config, name) > 0:
            raise FuzzysegError(f"parameter sim.{name} must be positive")
    if config.laser_beams < 2 or config.sonar_rays < 1 or config.sonar_groups < 1:
        raise FuzzysegError("parameters sim.laser_beams >= 2, sim.sonar_rays >= 1 and "
                            "sim.sonar_groups >= 1 are required")
    if len(config.laser_mount) != 3:
        raise FuzzysegError("parameter sim.laser_mount needs three numbers x, y, yaw")
    for name, rate in (("odom_rate", config.odom_rate), ("control_rate", config.control_rate),
                       ("laser_rate", config.laser_rate),
                       ("sonar_rate", config.sonar_rate * config.sonar_groups)):
        ratio = config.sim_rate / rate
        if abs(ratio - round(ratio)) > 1e-9:
            raise FuzzysegError(f"parameter sim.{name}: sim.sim_rate ({config.sim_rate:g} Hz) "
                                "must be a whole multiple of it")
    if not 0 < config.v_min <= config.v_max:
        raise FuzzysegError("parameters: need 0 < sim.v_min <= sim.v_max")


def simulate(world: LineMap, config: SimConfig, route: np.ndarray | None = None,
             progress: Callable[[int, int], None] | None = None, *,
             world_name: str = "custom") -> Log:
    """Drive through ``world`` for ``config.duration`` s and record a :class:`Log`.

    ``route``: waypoints (N, 2) [m] in ``map`` (the robot starts at the first and stops at
    the last, which may end the log early), or ``None`` for an automatic tour whose start
    is drawn from ``config.seed``. ``progress(done, total)`` is called as the work advances.
    ``world_name`` is recorded in the ``fuzzyseg.sim`` metadata.

    Four phases, each with its own random stream: the route and the drive along it (the
    true motion), wheel odometry, the laser, the sonar ring.
    """
    _check(config)
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(config.seed).spawn(6)]
    rng_route, rng_slip, rng_enc, rng_laser, rng_sonar, rng_mp = streams
    n_steps = int(round(config.duration * config.sim_rate))
    work = _Work(progress, 2 * n_steps)
    follower, start = _plan_route(world, config, route, rng_route)
    truth, twist, kin = _drive(follower, start, config, n_steps, rng_slip, work)
    odom, gt = _odometry(truth, twist, kin, config, rng_enc)
    scans = _laser(world, truth, config, rng_laser, work, n_steps)
    sonar = _sonar(world, truth, config, rng_sonar, rng_mp)
    work(work.total)
    meta = {"world": world_name, "seed": str(config.seed),
            "duration_s": f"{(len(truth) - 1) * (1.0 / config.sim_rate):.3f}",
            "route": "auto" if route is None else "waypoints",
            "route_length_m": f"{follower.total:.2f}",
            "start_pose": " ".join(f"{v:.6f}" for v in truth[0]),
            "robot": "skid-steer (ATRV Jr-like)",
            "laser": f"{config.laser_beams} beams over {config.laser_fov_deg:g} deg, "
                     f"{config.laser_rate:g} Hz",
            "sonar": f"{len(sonar.mounts)} transducers, {config.sonar_cone_deg:g} deg cone, "
                     f"{config.sonar_rate:g} Hz each"}
    meta.update({f"sim.{k}": str(v) for k, v in dataclasses.asdict(config).items()})
    return Log(odom=odom, scans=scans, sonar=sonar, ground_truth=gt, line_map=world,
               metadata={"fuzzyseg.sim": meta})


class _Work:
    """Progress over the simulation's work units (``progress(done, total)`` or nothing)."""

    def __init__(self, progress: Callable[[int, int], None] | None, total: int) -> None:
        self.progress, self.total = progress, total

    def __call__(self, done: int) -> None:
        if self.progress is not None:
            self.progress(done, self.total)


def _stamps(steps: np.ndarray, config: SimConfig) -> np.ndarray:
    """Stamps [ns] of simulation steps."""
    return EPOCH_NS + steps.astype(np.int64) * int(round(1e9 / config.sim_rate))


def _plan_route(world: LineMap, config: SimConfig, route: np.ndarray | None,
                rng: np.random.Generator) -> tuple[route_mod.PathFollower, tuple]:
    """The path follower and the start pose (x, y, yaw) in ``map``."""
    grid = route_mod.planning_grid(world, config)
    if route is None:
        path = route_mod.auto_route(world, config, rng,
                                    config.duration * config.v_max * 1.2 + 10.0, grid)
        yaw0 = float(rng.uniform(-math.pi, math.pi))
    else:
        path = route_mod.plan_route(world, config, route, grid)
        d = path[1] - path[0]
        yaw0 = math.atan2(d[1], d[0])
    return route_mod.PathFollower(path, config, grid), (float(path[0, 0]), float(path[0, 1]),
                                                        yaw0)


def _drive(follower: route_mod.PathFollower, start: tuple, config: SimConfig, n_steps: int,
           rng: np.random.Generator, work: _Work) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The true motion, closed loop on the true pose, until the route or the time ends:
    poses (n + 1, 3) in ``map``, the true twist (n, 3) (forward, lateral [m/s], yaw rate
    [rad/s]) and the kinematic (commanded to the wheels) v, w (n, 2) of each step."""
    dt = 1.0 / config.sim_rate
    slip = robot.slip_process(n_steps, dt, config.slip_mean, config.slip_std, config.slip_tau,
                              rng)
    ctrl_every = int(round(config.sim_rate / config.control_rate))
    truth = np.empty((n_steps + 1, 3))
    twist = np.zeros((n_steps, 3))
    kin = np.zeros((n_steps, 2))
    pose = start
    truth[0] = pose
    v_k = w_k = 0.0
    v_cmd = w_cmd = 0.0
    dv, dw = config.accel * dt, config.yaw_accel * dt
    half = 0.5 * config.track
    last = n_steps
    for i in range(n_steps):
        if i % ctrl_every == 0:
            if follower.done() and abs(v_k) < 1e-6 and abs(w_k) < 1e-6:
                last = i
                break
            v_cmd, w_cmd = follower.command(pose)
            if i % (ctrl_every * 100) == 0:
                work(i)
        v_k = robot.limit_rate(v_k, v_cmd, dv)
        w_k = robot.limit_rate(w_k, w_cmd, dw)
        vx, vy, w = robot.true_twist(v_k - half * w_k, v_k + half * w_k, config.track,
                                     float(slip[i]), config.forward_slip, config.lateral_skid)
        pose = robot.integrate_step(pose, vx, vy, w, dt)
        truth[i + 1] = pose
        twist[i] = (vx, vy, w)
        kin[i] = (v_k, w_k)
    if last < 10:
        raise FuzzysegError("simulation: the route ended before the robot moved")
    return truth[:last + 1], twist[:last], kin[:last]


def _odometry(truth: np.ndarray, twist: np.ndarray, kin: np.ndarray, config: SimConfig,
              rng: np.random.Generator) -> tuple[PoseTrack, PoseTrack]:
    """Wheel odometry (the differential-drive model on measured wheel speeds, ``odom``) and
    the ground truth (``map``), both at ``odom_rate``."""
    n = len(kin)
    dt = 1.0 / config.sim_rate
    v_left, v_right = robot.wheel_speeds(kin[:, 0], kin[:, 1], config.track)
    scale = 1.0 + config.wheel_scale_std * rng.standard_normal(2)
    ml, mr = robot.measured_wheel_speeds(v_left, v_right, scale, config.encoder_noise, rng)
    v_odo, w_odo = robot.odometry_twist(ml, mr, config.track, config.odom_slip)
    odo = robot.integrate_track(np.zeros(3), v_odo, w_odo, dt)
    every = int(round(config.sim_rate / config.odom_rate))
    pub = np.arange(0, n + 1, every)
    stamps = _stamps(pub, config)
    vel_idx = np.clip(pub - 1, 0, n - 1)  # the velocity of the step that ended at the stamp
    odom = PoseTrack(stamps, np.column_stack([odo[pub, :2], wrap_angle(odo[pub, 2])]), "odom",
                     "base_link", np.column_stack([v_odo[vel_idx], w_odo[vel_idx]]))
    gt = PoseTrack(stamps.copy(), np.column_stack([truth[pub, :2], wrap_angle(truth[pub, 2])]),
                   "map", "base_link", np.column_stack([twist[vel_idx, 0], twist[vel_idx, 2]]))
    return odom, gt


def _laser(world: LineMap, truth: np.ndarray, config: SimConfig, rng: np.random.Generator,
           work: _Work, n_steps: int) -> LaserScans:
    """The laser's scans along the true path, ray cast in batches of scans."""
    n = len(truth) - 1
    mount = np.asarray(config.laser_mount, dtype=float)
    fov = math.radians(config.laser_fov_deg)
    angles = sensors.laser_angles(config.laser_beams, fov)
    scan_idx = np.arange(0, n + 1, int(round(config.sim_rate / config.laser_rate)))
    ranges = np.empty((len(scan_idx), len(angles)), dtype=np.float32)
    batch = 100
    for lo in range(0, len(scan_idx), batch):
        idx = scan_idx[lo:lo + batch]
        clean = sensors.laser_ranges(world, sensors.sensor_poses(truth[idx], mount), angles,
                                     config.laser_range_max)
        ranges[lo:lo + batch] = sensors.add_laser_noise(
            clean, rng, config.laser_noise, config.laser_dropout,
            config.laser_range_min, config.laser_range_max)
        work(n_steps + int(0.7 * n_steps * min(lo + batch, len(scan_idx)) / len(scan_idx)))
    return LaserScans(_stamps(scan_idx, config), ranges, float(angles[0]),
                      float(angles[1] - angles[0]), config.laser_range_min,
                      config.laser_range_max, mount.copy(), "laser")


def _sonar(world: LineMap, truth: np.ndarray, config: SimConfig, rng: np.random.Generator,
           rng_multipath: np.random.Generator) -> SonarReadings:
    """The sonar ring along the true path: groups of interleaved transducers fire in turn."""
    n = len(truth) - 1
    mounts = sensors.sonar_mounts()
    fire_every = int(round(config.sim_rate / (config.sonar_rate * config.sonar_groups)))
    fire_idx = np.arange(0, n + 1, fire_every)
    groups = [np.flatnonzero(np.arange(len(mounts)) % config.sonar_groups == g)
              for g in range(config.sonar_groups)]
    f_step = np.concatenate([np.full(len(groups[k % len(groups)]), s)
                             for k, s in enumerate(fire_idx)])
    f_sensor = np.concatenate([groups[k % len(groups)] for k in range(len(fire_idx))])
    poses = np.empty((len(f_step), 3))
    for j in range(len(mounts)):
        sel = f_sensor == j
        poses[sel] = sensors.sensor_poses(truth[f_step[sel]], mounts[j])
    clean = sensors.sonar_ranges(world, poses, math.radians(config.sonar_cone_deg),
                                 config.sonar_rays, math.radians(config.sonar_incidence_deg),
                                 config.sonar_range_max, config.sonar_multipath, rng_multipath)
    return SonarReadings(_stamps(f_step, config), f_sensor.astype(np.int64),
                         sensors.add_sonar_noise(clean, rng, config.sonar_noise,
                                                 config.sonar_range_min, config.sonar_range_max),
                         mounts, math.radians(config.sonar_cone_deg), config.sonar_range_min,
                         config.sonar_range_max)
