"""The plain-array records that flow between the pipeline's stages.

Everything here is data only: numpy arrays in SI units (metres, radians, nanoseconds
since the epoch), no I/O. Readers in :mod:`fuzzyseg_cli.io` build these records from
log files; the simulator builds them from a world; writers turn them back into logs.

Frames follow ROS REP 105: ``map``, ``odom``, ``base_link``. A pose is ``(x, y, yaw)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .errors import FuzzysegError
from .linemap import LineMap


class Sensor(IntEnum):
    """The sensor kinds a log may carry; the value is what ``FuzzySegments.source`` stores."""

    LASER = 0
    SONAR = 1

    @property
    def label(self) -> str:
        """The name users type (``--sensors laser,sonar``) and topics use."""
        return self.name.lower()


SENSORS = tuple(s.label for s in Sensor)  # ("laser", "sonar")


def sensor_names(sensors: str | tuple[str, ...] | list[str], option: str = "") -> tuple[str, ...]:
    """Sensor names from ``"laser,sonar"`` or a sequence, checked: a one-line error names
    the unknown ones, after ``option`` (``--sensors``) when given. The one check of sensor
    names, for the library and the command line."""
    where = f"{option} {sensors!r}: " if option else ""
    if isinstance(sensors, str):
        sensors = [s.strip() for s in sensors.split(",") if s.strip()]
    sensors = tuple(sensors)
    unknown = [s for s in sensors if s not in SENSORS]
    if unknown or not sensors:
        raise FuzzysegError(f"{where}unknown sensor(s) "
                            f"{', '.join(map(repr, unknown)) or 'none given'}"
                            f" (known: {', '.join(SENSORS)})")
    return sensors


@dataclass
class PoseTrack:
    """A time series of planar poses: ``frame_id`` -> ``child_frame_id``.

    ``stamps_ns`` int64 (N,), ``poses`` float64 (N, 3) as (x [m], y [m], yaw [rad]).
    Optional ``velocities`` float64 (N, 2): forward speed [m/s] and yaw rate [rad/s].
    """

    stamps_ns: np.ndarray
    poses: np.ndarray
    frame_id: str = "odom"
    child_frame_id: str = "base_link"
    velocities: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.stamps_ns)


@dataclass
class LaserScans:
    """All scans of one planar laser.

    ``ranges`` float32 (N, B) in metres, NaN or inf where there is no return.
    Beam ``i`` points at ``angle_min + i * angle_increment`` in the laser frame.
    ``mount`` is the laser pose (x, y, yaw) in ``base_link``. The laser frame is upright:
    a laser mounted upside down is stored as an upright one at its planar pose sees it.
    """

    stamps_ns: np.ndarray
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    mount: np.ndarray = field(default_factory=lambda: np.zeros(3))
    frame_id: str = "laser"

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @property
    def angles(self) -> np.ndarray:
        """Beam angles in the laser frame [rad], shape (B,)."""
        return self.angle_min + self.angle_increment * np.arange(self.ranges.shape[1])

    def returns(self, ranges: np.ndarray) -> np.ndarray:
        """Which of ``ranges`` [m] are returns: finite and strictly inside (``range_min``,
        ``range_max``); a reading at ``range_max`` is the laser's "no return" (CARMEN's
        81.83 m), one at ``range_min`` the blanked near field."""
        r = np.asarray(ranges, dtype=float)
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r > self.range_min) & (r < self.range_max)


@dataclass
class SonarReadings:
    """Every reading of a ring of sonar transducers, one row per reading.

    ``sensor`` int (M,) indexes ``mounts`` (n, 3): each transducer's pose (x, y, yaw) in
    ``base_link``. ``ranges`` float64 (M,) in metres; a reading at or beyond
    ``max_range`` is "no echo". ``field_of_view`` is the full cone angle [rad].
    """

    stamps_ns: np.ndarray
    sensor: np.ndarray
    ranges: np.ndarray
    mounts: np.ndarray
    field_of_view: float
    min_range: float
    max_range: float

    def __len__(self) -> int:
        return len(self.stamps_ns)


@dataclass
class FuzzySegments:
    """``n`` fuzzy segments ``FS = (θ, ρ, tρ, tθ, P_i, P_j, k)`` in one frame.

    ``rho`` (n,) [m] ≥ 0 and ``theta`` (n,) [rad]: the line ``x cos θ + y sin θ = ρ``.
    ``t_rho``, ``t_theta`` (n, 4): trapezoids of deviations ``(-v0, -v1, v1, v0)`` [m], [rad].
    ``start``, ``end`` (n, 2) [m]: the endpoints on the line. ``k`` (n,): readings fitted.
    ``source`` (n,) int8: a :class:`Sensor` value. ``oldest_ns`` (n,): stamp of the oldest reading.
    """

    rho: np.ndarray
    theta: np.ndarray
    t_rho: np.ndarray
    t_theta: np.ndarray
    start: np.ndarray
    end: np.ndarray
    k: np.ndarray
    source: np.ndarray
    oldest_ns: np.ndarray

    @staticmethod
    def empty() -> FuzzySegments:
        z = np.zeros(0)
        return FuzzySegments(z, z.copy(), np.zeros((0, 4)), np.zeros((0, 4)), np.zeros((0, 2)),
                             np.zeros((0, 2)), np.zeros(0, dtype=np.int64),
                             np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.rho)

    @property
    def lengths(self) -> np.ndarray:
        return np.linalg.norm(self.end - self.start, axis=1)

    def select(self, mask: np.ndarray) -> FuzzySegments:
        # field by field, spelled out: called several times a cycle (fusion, localize)
        return FuzzySegments(self.rho[mask], self.theta[mask], self.t_rho[mask],
                             self.t_theta[mask], self.start[mask], self.end[mask],
                             self.k[mask], self.source[mask], self.oldest_ns[mask])

    @staticmethod
    def concat(parts: list[FuzzySegments]) -> FuzzySegments:
        parts = [p for p in parts if len(p)]
        if not parts:
            return FuzzySegments.empty()
        if len(parts) == 1:  # the same arrays as np.concatenate would copy
            p = parts[0]
            return FuzzySegments(p.rho.copy(), p.theta.copy(), p.t_rho.copy(),
                                 p.t_theta.copy(), p.start.copy(), p.end.copy(), p.k.copy(),
                                 p.source.copy(), p.oldest_ns.copy())
        return FuzzySegments(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))


_FIELDS = ("rho", "theta", "t_rho", "t_theta", "start", "end", "k", "source", "oldest_ns")


@dataclass
class Log:
    """A robot log: what ``fuzzyseg simulate`` records and ``io.read_log`` returns.

    ``odom`` is wheel odometry (``odom`` -> ``base_link``); ``ground_truth`` is the true or
    reference trajectory (``map`` -> ``base_link``) when the log has one. ``metadata`` maps
    MCAP metadata record names to their string dictionaries.
    """

    odom: PoseTrack
    scans: LaserScans | None = None
    sonar: SonarReadings | None = None
    ground_truth: PoseTrack | None = None
    line_map: LineMap | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def start_ns(self) -> int:
        """Earliest stamp of any reading in the log [ns]."""
        tracks = (self.odom, self.scans, self.sonar)
        firsts = [t.stamps_ns[0] for t in tracks if t is not None and len(t)]
        return int(min(firsts)) if firsts else 0

    @property
    def end_ns(self) -> int:
        """Latest stamp of any reading in the log [ns]."""
        tracks = (self.odom, self.scans, self.sonar)
        lasts = [t.stamps_ns[-1] for t in tracks if t is not None and len(t)]
        return int(max(lasts)) if lasts else 0


@dataclass
class Estimates:
    """Localization output, one row per cycle (docs/formats.md "Localization results").

    ``poses`` (N, 3) in ``map``; ``reliability`` (N,) in [0, 1]; ``converged`` bool (N,);
    ``box_x``, ``box_y`` (N, 2) [m] and ``box_theta`` (N, 2) [rad] are the uncertainty box
    (a heading interval may wrap across ±π; ``hi - lo = 2π`` means any heading).
    """

    stamps_ns: np.ndarray
    poses: np.ndarray
    reliability: np.ndarray
    converged: np.ndarray
    box_x: np.ndarray
    box_y: np.ndarray
    box_theta: np.ndarray

    def __len__(self) -> int:
        return len(self.stamps_ns)


@dataclass
class BeliefSnapshot:
    """The possibility heights of the grid at one time, for ``/belief``.

    ``heights`` float32 (rows, cols) in [0, 1], row 0 at ``origin`` y, column 0 at
    ``origin`` x; ``resolution`` [m/cell]; ``origin`` (x, y) of the corner of cell (0, 0)
    in ``map``.
    """

    stamp_ns: int
    heights: np.ndarray
    resolution: float
    origin: tuple[float, float]


def _number(text: str | None, kind: type) -> float | int | None:
    if text is None:
        return None
    try:
        return kind(text)
    except ValueError:
        return None


@dataclass
class RunInfo:
    """What a localization run records about itself (MCAP metadata ``fuzzyseg.run``).

    Counts of ``cycles``, grid ``updates`` and rejected observations (``outliers``); CPU and
    wall time [s] of the loop; the log's first and last stamps [ns] and duration [s]; the
    sensors used; mean CPU per cycle [ms] before the first converged cycle (global) and
    from it on (tracking), NaN when there is none; the input's path (``source``); the
    parameters in force (``config``: ``section.name`` → value, as ``fuzzyseg params``
    prints them). ``None`` is "not recorded". ``extra`` keeps any other keys of a file.
    Values become strings only in :meth:`to_metadata` (MCAP metadata holds strings).
    """

    cycles: int | None = None
    updates: int | None = None
    outliers: int | None = None
    cpu_s: float | None = None
    wall_s: float | None = None
    log_start_ns: int | None = None
    log_end_ns: int | None = None
    log_duration_s: float | None = None
    sensors: tuple[str, ...] = ()
    ms_per_cycle_global: float | None = None
    ms_per_cycle_tracking: float | None = None
    source: str | None = None
    config: dict[str, str] = field(default_factory=dict)
    extra: dict[str, str] = field(default_factory=dict)

    _INTS = ("cycles", "updates", "outliers", "log_start_ns", "log_end_ns")
    _FLOATS = ("cpu_s", "wall_s", "log_duration_s", "ms_per_cycle_global",
               "ms_per_cycle_tracking")
    _ORDER = ("cycles", "updates", "outliers", "cpu_s", "wall_s", "log_start_ns", "log_end_ns",
              "log_duration_s", "sensors", "ms_per_cycle_global", "ms_per_cycle_tracking",
              "source")

    def to_metadata(self) -> dict[str, str]:
        """The string dictionary written as ``fuzzyseg.run`` (docs/formats.md)."""
        out = {f"config.{k}": str(v) for k, v in self.config.items()}
        for name in self._ORDER:
            value = getattr(self, name)
            if value is None or (name == "sensors" and not value):
                continue
            if name == "sensors":
                out[name] = ",".join(value)
            elif name in self._FLOATS:
                out[name] = f"{value:.3f}"
            else:
                out[name] = str(value)
        out.update(self.extra)
        return out

    @classmethod
    def from_metadata(cls, values: dict[str, str]) -> RunInfo:
        """Parse :meth:`to_metadata`'s dictionary; unreadable numbers become ``None``."""
        info = cls()
        for key, text in values.items():
            if key.startswith("config."):
                info.config[key[len("config."):]] = text
            elif key in cls._INTS:
                setattr(info, key, _number(text, int))
            elif key in cls._FLOATS:
                setattr(info, key, _number(text, float))
            elif key == "sensors":
                info.sensors = tuple(s for s in text.split(",") if s)
            elif key == "source":
                info.source = text
            else:
                info.extra[key] = text
        return info


@dataclass
class LocalizationRun:
    """What ``fuzzyseg localize`` writes and ``fuzzyseg report`` reads."""

    name: str
    estimates: Estimates
    ground_truth: PoseTrack | None
    line_map: LineMap | None
    beliefs: list[BeliefSnapshot] = field(default_factory=list)
    run_info: RunInfo = field(default_factory=RunInfo)
    #: the log's laser scans when the results carry them (``/scan``, for the scan fit)
    scans: LaserScans | None = None
