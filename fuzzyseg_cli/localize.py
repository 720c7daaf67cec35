"""The localization loop (SPEC §5): segments → local map → fuzzy grid → estimates.

One cycle per laser scan (at ``grid.cycle_rate`` when the log has no scans):

1. odometry at the cycle's stamp (``/odom`` interpolated); sonar readings up to it go into
   the :class:`~fuzzyseg_cli.segments.sonar.SonarRing`;
2. laser segments of the scan (``base_link``, placed in ``odom``) and the ring's new sonar
   segments are inserted into the :class:`~fuzzyseg_cli.fusion.LocalMap`;
3. once the robot has moved ``update_min_d`` or turned ``update_min_a_deg`` since the last
   update (and at the first cycle), the grid is predicted by the odometry increment since
   then and every local-map segment with new evidence is applied (product update);
4. the estimate of the grid, composed with the odometry increment not yet applied.

Between updates the grid does not change; the reported pose is the last estimate moved by
the pending odometry increment, and its box is moved and grown by it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from . import fusion
from .config import Config
from .errors import FuzzysegError
from .geometry import compose, relative, wrap_angle
from .grid.belief import PossibilityGrid, active_window
from .grid.estimate import estimate
from .grid.observe import Observer
from .grid.predict import predict
from .grid.update import moved_enough, update
from .linemap import LineMap
from .records import BeliefSnapshot, Estimates, FuzzySegments, LocalizationRun, Log, Sensor
from .segments import SonarFeed, check_sensors, interpolate_odometry, scan_segments
from .segments.fit import transform_segments


def clip_to_range(segs: FuzzySegments, radius: float) -> FuzzySegments:
    """Segments (``base_link``) cut to the part within ``radius`` [m] of the robot.

    A local-map segment fused along a long wall carries the odometric drift of that walk
    at its far end; only the part near the robot places its extent well. The line (ρ, θ,
    tρ, tθ) is kept; segments wholly beyond ``radius`` are dropped.
    """
    if radius <= 0 or len(segs) == 0:
        return segs
    s, e = segs.start, segs.end
    d = e - s
    a = (d * d).sum(axis=1)
    b = 2.0 * (s * d).sum(axis=1)
    c = (s * s).sum(axis=1) - radius * radius
    disc = b * b - 4.0 * a * c
    ok = (disc >= 0.0) & (a > 0.0)
    root = np.sqrt(np.where(ok, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = np.clip((-b - root) / (2.0 * a), 0.0, 1.0)
        t1 = np.clip((-b + root) / (2.0 * a), 0.0, 1.0)
    ok &= t1 > t0
    out = segs.select(ok)
    out.start = s[ok] + t0[ok, None] * d[ok]
    out.end = s[ok] + t1[ok, None] * d[ok]
    return out


PENDING_LENGTH_ERROR = 0.05  # -, odometric length error per metre not yet in the grid


def _moved_box(est: tuple, pending: np.ndarray) -> tuple:
    """The estimate moved by the robot-frame increment ``pending`` not yet in the grid."""
    pose, rel, conv, bx, by, bt = est
    dist = math.hypot(pending[0], pending[1])
    if dist == 0.0 and pending[2] == 0.0:
        return est
    moved = compose(pose, pending)
    shift = moved[:2] - pose[:2]
    half = 0.5 * (bt[1] - bt[0])
    # the heading interval swings the moved pose sideways; the length error is a share of
    # the distance
    grow = dist * math.sin(min(half, math.pi / 2)) + dist * PENDING_LENGTH_ERROR
    bx = np.array([bx[0] + shift[0] - grow, bx[1] + shift[0] + grow])
    by = np.array([by[0] + shift[1] - grow, by[1] + shift[1] + grow])
    if bt[1] - bt[0] < 2 * math.pi - 1e-9:
        lo = float(wrap_angle(bt[0] + pending[2]))
        bt = np.array([lo, lo + (bt[1] - bt[0])])
    return moved, rel, conv, bx, by, bt


def localize(log: Log, line_map: LineMap, config: Config,
             sensors: tuple[str, ...] = ("laser", "sonar"),
             progress: Callable[[int, int], None] | None = None) -> LocalizationRun:
    """Global localization of ``log`` in ``line_map`` (frame ``map``) from total ignorance.

    ``sensors``: any of ``"laser"``, ``"sonar"``. Returns one :class:`Estimates` row per
    cycle, a :class:`BeliefSnapshot` at most every ``grid.snapshot_period`` s, and
    ``run_info`` (``cycles``, ``cpu_s``, ``wall_s``, ``log_start_ns``, ``log_end_ns``,
    ``log_duration_s``, ms per cycle in the global and tracking phases, the config).
    """
    sensors = check_sensors(sensors)
    gcfg = config.grid
    use_laser = "laser" in sensors and log.scans is not None and len(log.scans) > 0
    use_sonar = "sonar" in sensors and log.sonar is not None and len(log.sonar) > 0
    if not (use_laser or use_sonar):
        raise FuzzysegError(f"log has no readings of the sensors {', '.join(sensors)}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    start_ns, end_ns = log.start_ns, log.end_ns
    if log.scans is not None and len(log.scans):
        stamps = np.asarray(log.scans.stamps_ns, dtype=np.int64)
    else:
        step = int(round(1e9 / gcfg.cycle_rate))
        stamps = np.arange(start_ns, end_ns + 1, step, dtype=np.int64)
    n = len(stamps)
    odom, odometer = interpolate_odometry(log.odom, stamps)

    grid = PossibilityGrid.ignorance(line_map, gcfg)
    observer = Observer(grid, line_map, gcfg,
                        laser_range=log.scans.range_max if use_laser else None,
                        sonar_range=log.sonar.max_range if use_sonar else None)
    local_map = fusion.LocalMap(config.fusion)
    sonar = SonarFeed(log, config.sonar) if use_sonar else None

    poses = np.zeros((n, 3))
    rel = np.zeros(n)
    conv = np.zeros(n, dtype=bool)
    box_x, box_y, box_t = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    beliefs: list[BeliefSnapshot] = []
    last_snap = None
    ref = None  # odometric pose at the last grid update
    est = None
    cycle_cpu = np.zeros(n)
    updates = 0
    rejected = 0
    recent: list[bool] = []  # whether each of the last observations was rejected
    tracking = False  # a converged estimate has been reported
    for i in range(n):
        c0 = time.process_time()
        t = int(stamps[i])
        pose_o = odom[i]
        if sonar is not None:
            sonar.feed(t)
        pending = np.zeros(3) if ref is None else relative(ref, pose_o)
        if ref is None or moved_enough(pending, gcfg):
            # Like AMCL, readings are processed only once the robot has moved or turned
            # enough: a standing robot adds no independent evidence, and skipping the scans
            # in between halves the work at walking speed.
            parts: list[FuzzySegments] = []
            if use_laser:
                parts.append(transform_segments(scan_segments(log.scans, i, config.laser),
                                                pose_o))
            if sonar is not None:
                parts.append(sonar.extract(float(odometer[i])))
            local_map.insert(FuzzySegments.concat(parts), float(odometer[i]))
            if ref is not None:
                window = active_window(grid, gcfg.window_threshold, gcfg.window_margin)
                grid = predict(grid, pending, gcfg, window)
            obs = local_map.observations(pose_o)
            # short sonar segments are mostly echoes off corners and door edges
            obs = obs.select((obs.source != Sensor.SONAR) | (obs.lengths >= gcfg.sonar_min_length))
            obs = clip_to_range(obs, gcfg.observation_range)
            if gcfg.strongest_first:
                obs = obs.select(np.argsort(-obs.k, kind="stable"))
            for j in range(len(obs)):
                window = active_window(grid, gcfg.window_threshold, gcfg.window_margin)
                _, applied = update(grid, observer.model(obs, j, window, grid), gcfg, window,
                                    gate=sum(recent) < gcfg.lost_after)
                rejected += not applied
                recent.append(not applied)
                if len(recent) > gcfg.lost_window:
                    recent.pop(0)
            # once a fix has been reported, the previous estimate moved by the odometry
            # breaks the ties of a plateau (grid/estimate.py, "Tracking")
            prior = compose(est[0], pending) if tracking else None
            ref = pose_o.copy()
            pending = np.zeros(3)
            est = estimate(grid, gcfg, prior)
            updates += 1
            if updates < gcfg.min_updates:  # one view of a building is not a fix yet
                est = (est[0], est[1], False, *est[3:])
            tracking = tracking or est[2]
        out = _moved_box(est, pending)
        poses[i], rel[i], conv[i], box_x[i], box_y[i], box_t[i] = out
        if last_snap is None or t - last_snap >= gcfg.snapshot_period * 1e9:
            beliefs.append(BeliefSnapshot(t, grid.height.copy(), grid.cell_size, grid.origin))
            last_snap = t
        cycle_cpu[i] = time.process_time() - c0
        if progress is not None:
            progress(i + 1, n)
    cpu_s = time.process_time() - cpu0
    wall_s = time.perf_counter() - wall0
    first = int(np.argmax(conv)) if conv.any() else n
    info = {f"config.{k}": v for k, v in config.flat().items()}
    info.update({
        "cycles": str(n), "updates": str(updates), "outliers": str(rejected),
        "cpu_s": f"{cpu_s:.3f}",
        "wall_s": f"{wall_s:.3f}", "log_start_ns": str(start_ns), "log_end_ns": str(end_ns),
        "log_duration_s": f"{(end_ns - start_ns) * 1e-9:.3f}", "sensors": ",".join(sensors),
        "ms_per_cycle_global": f"{1e3 * cycle_cpu[:first].mean():.3f}" if first > 0 else "nan",
        "ms_per_cycle_tracking": f"{1e3 * cycle_cpu[first:].mean():.3f}" if first < n else "nan",
    })
    estimates = Estimates(stamps, poses, rel, conv, box_x, box_y, box_t)
    name = log.metadata.get("fuzzyseg.sim", {}).get("world", "localization")
    return LocalizationRun(name, estimates, log.ground_truth, line_map, beliefs, info)
