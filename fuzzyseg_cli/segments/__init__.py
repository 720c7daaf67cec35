"""Fuzzy segments from a log's laser scans and sonar readings (docs/method.md §2–3).

``fit.py`` holds :class:`FuzzySegments`, the eigenvector fit and the uncertainty
trapezoids; ``laser.py`` and ``sonar.py`` the two extractors. :func:`scan_segments` and
:class:`SonarFeed` feed them one cycle at a time (the localizer uses them so);
:func:`segments_from_log` runs both over a whole log.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import geometry
from ..config import Config, LaserSegmentConfig, SonarSegmentConfig
from ..errors import FuzzysegError
from ..records import FuzzySegments, LaserScans, Log, PoseTrack, SonarReadings, sensor_names
from .fit import transform_segments
from .laser import extract_laser_segments
from .sonar import SonarRing


def interpolate_odometry(odom: PoseTrack, stamps_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Odometric poses (N, 3) and distance travelled (N,) [m] at ``stamps_ns``.

    Linear in x, y and the unwrapped yaw; the travelled distance is the path length of the
    odometry track. Stamps outside the track take its first or last pose.
    """
    if len(odom) == 0:
        raise FuzzysegError("the log has no odometry")
    poses, travelled, _ = geometry.interpolate_track(odom.stamps_ns, odom.poses, stamps_ns)
    return poses, travelled


def median_scan_step(log: Log) -> float:
    """Median odometric distance [m] between consecutive laser scans (0 without two scans).

    How sparse a log's scans are: ~0.03 m for a 10 Hz laser at walking speed, 0.5-1 m for
    a GMapping-corrected CARMEN log, which keeps only the scans it processed.
    """
    if log.scans is None or len(log.scans) < 2 or len(log.odom) == 0:
        return 0.0
    poses, _ = interpolate_odometry(log.odom, np.asarray(log.scans.stamps_ns, dtype=np.int64))
    return float(np.median(np.hypot(*np.diff(poses[:, :2], axis=0).T)))


def scan_segments(ranges: np.ndarray, scans: LaserScans, config: LaserSegmentConfig,
                  stamp_ns: int) -> FuzzySegments:
    """Fuzzy segments in ``base_link`` of one scan's ``ranges`` (B,) [m], taken by the laser
    that ``scans`` describes (beam angles, mount, limits). Readings at or outside
    (``range_min``, ``range_max``) are no returns."""
    r = np.asarray(ranges, dtype=float)
    r = np.where(scans.returns(r), r, np.nan)
    return extract_laser_segments(r, scans.angles, np.asarray(scans.mount, dtype=float),
                                  config, int(stamp_ns))


@dataclass
class SonarBatch:
    """Consecutive sonar readings in time order, each with the odometric robot pose at its
    stamp: ``stamps_ns`` (m,), ``sensor`` (m,), ``ranges`` (m,) [m], ``odom_poses`` (m, 3)
    in ``odom``, ``travelled`` (m,) [m] odometric distance so far."""

    stamps_ns: np.ndarray
    sensor: np.ndarray
    ranges: np.ndarray
    odom_poses: np.ndarray
    travelled: np.ndarray

    def __len__(self) -> int:
        return len(self.stamps_ns)

    def into(self, ring: SonarRing) -> None:
        """Add every reading to ``ring`` in order."""
        ring.add_many(self.stamps_ns, self.sensor, self.ranges, self.odom_poses, self.travelled)


class SonarFeed:
    """A log's sonar readings handed out in time order, each placed with the odometric pose
    interpolated at its stamp (frame ``odom``)."""

    def __init__(self, log: Log) -> None:
        son = log.sonar
        order = np.argsort(son.stamps_ns, kind="stable")
        self._stamps = np.asarray(son.stamps_ns, dtype=np.int64)[order]
        self._sensor = np.asarray(son.sensor, dtype=np.int64)[order]
        self._range = np.asarray(son.ranges, dtype=float)[order]
        self._pose, self._travelled = interpolate_odometry(log.odom, self._stamps)
        self._next = 0

    def until(self, stamp_ns: int) -> SonarBatch:
        """Every reading stamped up to ``stamp_ns`` not handed out yet."""
        upto = max(self._next, int(np.searchsorted(self._stamps, stamp_ns, side="right")))
        pick = slice(self._next, upto)
        self._next = upto
        return SonarBatch(self._stamps[pick], self._sensor[pick], self._range[pick],
                          self._pose[pick], self._travelled[pick])


def sonar_ring(sonar: SonarReadings, config: SonarSegmentConfig) -> SonarRing:
    """An empty :class:`SonarRing` for the transducers ``sonar`` describes."""
    return SonarRing(sonar.mounts, sonar.max_range, config, sonar.min_range)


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
    sensors = sensor_names(sensors)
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

    feed = SonarFeed(log) if "sonar" in sensors else None
    ring = sonar_ring(log.sonar, config.sonar) if "sonar" in sensors else None
    for i in range(n):
        if "laser" in sensors:
            laser_out[i] = scan_segments(log.scans.ranges[i], log.scans, config.laser,
                                         int(stamps[i]))
        if feed is not None:
            feed.until(int(stamps[i])).into(ring)
            segs = ring.extract(float(travelled[i]))
            sonar_out[i] = transform_segments(segs, geometry.inverse(poses[i]))
        if progress is not None:
            progress(i + 1, n)
    return stamps, laser_out, sonar_out
