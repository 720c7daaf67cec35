"""Fuzzy segments from a log's laser scans and sonar readings (SPEC §2–3).

``fit.py`` holds :class:`FuzzySegments`, the eigenvector fit and the uncertainty
trapezoids; ``laser.py`` and ``sonar.py`` the two extractors. :func:`segments_from_log`
runs both over a whole :class:`records.Log`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .. import geometry
from ..config import Config
from ..errors import FuzzysegError
from ..records import Log, PoseTrack
from .fit import LASER, SONAR, FuzzySegments, fuzzy_segment_from_points, transform_segments
from .laser import extract_laser_segments
from .sonar import SonarRing

__all__ = ["FuzzySegments", "LASER", "SONAR", "SonarRing", "extract_laser_segments",
           "fuzzy_segment_from_points", "interpolate_odometry", "segments_from_log",
           "transform_segments"]

SENSORS = ("laser", "sonar")


def interpolate_odometry(odom: PoseTrack, stamps_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Odometric poses (N, 3) and distance travelled (N,) [m] at ``stamps_ns``.

    Linear in x, y and the unwrapped yaw; the travelled distance is the path length of the
    odometry track. Stamps outside the track take its first or last pose.
    """
    if len(odom) == 0:
        raise FuzzysegError("the log has no odometry")
    poses, travelled, _ = geometry.interpolate_track(odom.stamps_ns, odom.poses, stamps_ns)
    return poses, travelled


def segments_from_log(log: Log, config: Config, sensors: tuple[str, ...] = ("laser", "sonar"),
                      progress: Callable[[int, int], None] | None = None
                      ) -> tuple[np.ndarray, list[FuzzySegments], list[FuzzySegments]]:
    """Extract fuzzy segments over a whole log: ``(stamps_ns, laser, sonar)``.

    One extraction per laser scan stamp (or, in a log with sonar but no scans, every
    ``1 / config.sonar.extract_rate`` s). ``laser[i]`` holds scan ``i``'s segments in
    ``base_link``; ``sonar[i]`` the sonar segments extracted at ``stamps_ns[i]`` (readings
    up to that time), moved from ``odom`` into ``base_link`` with the odometric pose
    interpolated at that stamp. A sensor not asked for gives empty sets. ``progress``
    is called as ``progress(done, total)``.
    """
    sensors = tuple(sensors)
    unknown = [s for s in sensors if s not in SENSORS]
    if unknown or not sensors:
        raise FuzzysegError(f"unknown sensor(s) {', '.join(map(repr, unknown)) or 'none given'}"
                            f" (known: {', '.join(SENSORS)})")
    has_scans = log.scans is not None and len(log.scans) > 0
    has_sonar = log.sonar is not None and len(log.sonar) > 0
    if "laser" in sensors and not has_scans:
        raise FuzzysegError("the log has no laser scans (use --sensors sonar)")
    if "sonar" in sensors and not has_sonar:
        raise FuzzysegError("the log has no sonar readings (use --sensors laser)")
    if has_scans:
        stamps = np.asarray(log.scans.stamps_ns, dtype=np.int64)
    else:
        if config.sonar.extract_rate <= 0:
            raise FuzzysegError("sonar.extract_rate must be positive")
        period = int(round(1e9 / config.sonar.extract_rate))
        s = np.asarray(log.sonar.stamps_ns, dtype=np.int64)
        stamps = np.arange(int(s.min()) + period, int(s.max()) + period, period, dtype=np.int64)
    n = len(stamps)
    laser_out: list[FuzzySegments] = [FuzzySegments.empty() for _ in range(n)]
    sonar_out: list[FuzzySegments] = [FuzzySegments.empty() for _ in range(n)]
    poses, travelled = interpolate_odometry(log.odom, stamps)

    ring = None
    if "sonar" in sensors:
        son = log.sonar
        order = np.argsort(son.stamps_ns, kind="stable")
        r_stamps = np.asarray(son.stamps_ns, dtype=np.int64)[order]
        r_sensor = np.asarray(son.sensor, dtype=np.int64)[order]
        r_range = np.asarray(son.ranges, dtype=float)[order]
        r_pose, r_trav = interpolate_odometry(log.odom, r_stamps)
        ring = SonarRing(son.mounts, son.max_range, config.sonar)
        upto = np.searchsorted(r_stamps, stamps, side="right")
        nxt = 0
    if "laser" in sensors:
        scans = log.scans
        angles = scans.angles
        mount = np.asarray(scans.mount, dtype=float)
        lo, hi = float(scans.range_min), float(scans.range_max)

    for i in range(n):
        if "laser" in sensors:
            r = np.asarray(scans.ranges[i], dtype=float)
            r = np.where((r > lo) & (r < hi), r, np.nan)
            laser_out[i] = extract_laser_segments(r, angles, mount, config.laser,
                                                  int(stamps[i]))
        if ring is not None:
            for j in range(nxt, upto[i]):
                if r_range[j] > son.min_range:
                    ring.add(int(r_stamps[j]), int(r_sensor[j]), float(r_range[j]), r_pose[j],
                             float(r_trav[j]))
            nxt = upto[i]
            segs = ring.extract(float(travelled[i]), int(stamps[i]))
            sonar_out[i] = transform_segments(segs, geometry.inverse(poses[i]))
        if progress is not None:
            progress(i + 1, n)
    return stamps, laser_out, sonar_out
