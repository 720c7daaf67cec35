"""Faults injected into a recorded log, for testing how localization copes with them.

Times are seconds from the log's start. Each function changes ``log`` in place (its
records are replaced, never mutated) and returns nothing.
"""

from __future__ import annotations

import numpy as np

from ..geometry import compose, relative
from ..records import LaserScans, Log, PoseTrack, SonarReadings


def drop_sensors(log: Log, t0: float, t1: float) -> None:
    """Remove every laser scan and sonar reading stamped in ``[t0, t1)`` s: a dropout."""
    s = log.scans
    if s is not None:
        keep = _outside(s.stamps_ns, log.start_ns, t0, t1)
        log.scans = LaserScans(s.stamps_ns[keep], s.ranges[keep], s.angle_min,
                               s.angle_increment, s.range_min, s.range_max, s.mount, s.frame_id)
    r = log.sonar
    if r is not None:
        keep = _outside(r.stamps_ns, log.start_ns, t0, t1)
        log.sonar = SonarReadings(r.stamps_ns[keep], r.sensor[keep], r.ranges[keep], r.mounts,
                                  r.field_of_view, r.min_range, r.max_range)


def kidnap(log: Log, t0: float, t1: float) -> None:
    """The robot is carried away in ``[t0, t1)`` s: sensors off (:func:`drop_sensors`) and
    the wheels still, so the odometry stands at its ``t0`` pose and then goes on from there
    with the motion it recorded after ``t1``; the ground truth keeps where it really went."""
    drop_sensors(log, t0, t1)
    o = log.odom
    t = (o.stamps_ns - log.start_ns) / 1e9
    poses = o.poses.copy()
    i0, i1 = np.searchsorted(t, t0), np.searchsorted(t, t1)
    after = relative(np.repeat(poses[i1][None], len(poses) - i1, 0), poses[i1:])
    poses[i0:i1] = poses[i0]
    poses[i1:] = compose(np.repeat(poses[i0][None], len(poses) - i1, 0), after)
    log.odom = PoseTrack(o.stamps_ns, poses, o.frame_id, o.child_frame_id, None)


def _outside(stamps_ns: np.ndarray, start_ns: int, t0: float, t1: float) -> np.ndarray:
    t = (np.asarray(stamps_ns) - start_ns) / 1e9
    return (t < t0) | (t >= t1)
