"""CARMEN text logs (``.log``, ``.log.gz``) to a :class:`~fuzzyseg_cli.records.Log`.

Records read, one a line (tokens separated by blanks; ``#`` starts a comment):

* ``ODOM x y theta tv rv accel timestamp host logger_timestamp``: wheel odometry.
* ``FLASER n r1 … rn x y theta odom_x odom_y odom_theta timestamp host logger_timestamp``:
  the front laser; ``x y theta`` is the laser pose, ``odom_*`` the robot's odometry pose.
  CARMEN convention: the first beam points at −90° from the heading, ``n`` beams at
  π/180 (180 or 181 beams), π/360 (360/361) or in general π / (n rounded down to even).
* ``RLASER``: the rear laser, same fields. It is read only when the log has no front
  laser (``FLASER`` or ``ROBOTLASER1``); a second laser is otherwise skipped.
* ``ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r1 … rn
  m e1 … em laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv fwd_safety
  side_safety turn_axis timestamp host logger_timestamp``: a laser with its own parameters.
  Preferred over ``FLASER`` when both are present.
* ``TRUEPOS x y theta odom_x odom_y odom_theta timestamp …`` (the CARMEN simulator's true
  pose) becomes ``ground_truth``.
* ``PARAM``, ``NEFF``, ``SYNC`` and every other record are ignored. Of ``PARAM`` only a
  laser maximum range (``*front_laser_max*``) is used, as ``range_max``.

Times: the ``timestamp`` field (seconds, as logged) → nanoseconds. Within each stream
(the laser records, the ODOM records, the TRUEPOS records) the file order is the record
order: a stamp behind the latest one before it in the same stream (the logging host's
clock stepping back; the Intel log has 4 scans up to 0.86 s behind the scan before them)
is moved to 1 µs after that one, so the records keep their file order instead of being
resorted into a motion that never happened. Zero stamps (a corrected log's re-anchoring
ODOM lines) take the stream's clock as it is. ``clock_repairs`` in the metadata counts
the moved stamps per stream (``ODOM 1777 FLASER 4`` for Intel, whose ODOM lines are
re-anchored and not used as a track), or says ``none``. Ranges of 80 m or more
(SICK "no return" is 81.83 m), at or beyond the laser's maximum range, or ≤ 0, become NaN.
The laser mount is the median of the laser pose seen from the robot pose (zero when they
coincide, as in corrected logs).

**Corrected logs** (GMapping ``.gfs.log``): the ODOM stream is re-anchored after each scan
— the first ODOM line after scan k restarts at scan k's (corrected) pose, and the last
ODOM line before scan k+1 (the one with scan k+1's timestamp) is the odometry prediction
for it. Detected when most scans are followed by an ODOM line at exactly their pose. Then
the scan poses become ``ground_truth`` (frame ``map``) and the raw odometry is recovered:
increment k → k+1 = (pose k)⁻¹ ⊕ (prediction for k+1), chained from (0, 0, 0) into ``odom``
(frame ``odom``), one pose per scan, at the scan's stamp. A plain log's ``odom`` is its
ODOM lines merged with the laser records' odometry poses, sorted by time.
"""

from __future__ import annotations

import gzip
import io
import math
import os
import re
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FuzzysegError
from ..geometry import compose, inverse, relative, wrap_angle
from ..records import LaserScans, Log, PoseTrack

NO_RETURN = 80.0  # m, CARMEN/SICK readings at or beyond this mean "no return" (81.83 m)
DEFAULT_RANGE_MAX = 50.0  # m, range_max when the log states none (SICK LMS long-range mode)
ANCHOR_TOL = 1e-4  # m / rad, an ODOM line this close to a scan pose is a re-anchoring
CORRECTED_FRACTION = 0.5  # -, share of scans followed by a re-anchoring to call a log corrected
_LASER_KINDS = ("ROBOTLASER1", "FLASER", "RLASER")


@dataclass
class _Scan:
    line: int
    stamp: float
    ranges: np.ndarray
    laser_pose: np.ndarray
    robot_pose: np.ndarray
    angle_min: float
    angle_increment: float
    range_max: float | None
    clock: float = 0.0  # s, the stamp in the stream's repaired (non-decreasing) clock
    quantum: float = 0.0  # s, the resolution the stamp is printed with (``_quantum``)


CLOCK_STEP = 1e-6  # s, a stamp behind the clock is moved to this after it
# s, the time base of a log whose scan stamps are unusable: one scan per period, in file
# order. The median scan spacing of the corrected logs whose stamps are usable (Intel
# 3.35 s, Freiburg 101 2.57 s, Seattle 5.33 s) is of this order.
NOMINAL_SCAN_PERIOD = 3.0
BAD_STAMP_SHARE = 0.05  # -, more scan pairs than this not increasing: the stamps are unusable
RESOLUTION_SHARE = 0.1  # -, a printed resolution above this share of the spacing: unusable
ODOM_MEASURED_SHARE = 0.5  # -, fewer scan steps with a prediction record: no raw odometry

_STAMP_TOKEN = re.compile(r"^[+-]?(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?$")


def _quantum(token: str) -> float:
    """The resolution [s] a stamp is printed with: ``1.01893e+09`` → 1e4, ``158.415`` → 1e-3."""
    m = _STAMP_TOKEN.match(token)
    if m is None:
        return 0.0
    decimals = len(m.group(2) or "")
    return 10.0 ** (int(m.group(3) or 0) - decimals)


@dataclass
class _Parsed:
    # ODOM records: (line, stamp as logged, pose, tv, rv, stamp in the repaired clock)
    odom: list[tuple[int, float, np.ndarray, float, float, float]] = field(default_factory=list)
    scans: dict[str, list[_Scan]] = field(default_factory=lambda: {k: [] for k in _LASER_KINDS})
    # the ODOM records' positions in the stream, per laser kind: index of the scan they follow
    odom_after: dict[str, list[int]] = field(default_factory=lambda: {k: [] for k in _LASER_KINDS})
    truepos: list[tuple[float, np.ndarray]] = field(default_factory=list)
    truepos_lines: list[int] = field(default_factory=list)
    range_max_param: float | None = None
    clocks: dict[str, float] = field(default_factory=dict)  # s, per stream: latest stamp
    clock_repairs: dict[str, int] = field(default_factory=dict)  # per stream: stamps moved

    def tick(self, stream: str, stamp: float) -> float:
        """``stamp`` [s] in the stream's repaired clock (module docstring), advancing it."""
        clock = self.clocks.get(stream, -math.inf)
        if stamp == 0.0 and clock > -math.inf:
            return clock
        if stamp < clock:
            self.clock_repairs[stream] = self.clock_repairs.get(stream, 0) + 1
            stamp = clock + CLOCK_STEP
        self.clocks[stream] = stamp
        return stamp


def _floats(tokens: list[str], lineno: int, kind: str) -> list[float]:
    try:
        vals = [float(t) for t in tokens]
    except ValueError:
        raise FuzzysegError(f"line {lineno}: malformed {kind} record (a field is not a number)"
                            ) from None
    if not all(math.isfinite(v) for v in vals):
        raise FuzzysegError(f"line {lineno}: malformed {kind} record (non-finite number)")
    return vals


def _carmen_increment(n: int) -> float:
    even = n - (n % 2)
    return math.pi / max(even, 1)


def _parse_laser(kind: str, tok: list[str], lineno: int) -> _Scan:
    if kind == "ROBOTLASER1":
        if len(tok) < 9:
            raise FuzzysegError(f"line {lineno}: malformed ROBOTLASER1 record (too few fields)")
        head = _floats(tok[2:7], lineno, kind)
        start, _fov, res, max_range = head[0], head[1], head[2], head[3]
        try:
            n = int(tok[8])
            m = int(tok[9 + n])
        except (ValueError, IndexError):
            raise FuzzysegError(f"line {lineno}: malformed ROBOTLASER1 record (beam count)"
                                ) from None
        i = 10 + n + m
        if n < 1 or m < 0 or len(tok) < i + 12:
            raise FuzzysegError(f"line {lineno}: malformed ROBOTLASER1 record (too few fields)")
        ranges = _floats(tok[9:9 + n], lineno, kind)
        tail = _floats(tok[i:i + 6] + tok[i + 11:i + 12], lineno, kind)
        return _Scan(lineno, tail[6], np.array(ranges), np.array(tail[0:3]), np.array(tail[3:6]),
                     start, res, max_range if max_range > 0 else None,
                     quantum=_quantum(tok[i + 11]))
    try:
        n = int(tok[1])
    except (ValueError, IndexError):
        raise FuzzysegError(f"line {lineno}: malformed {kind} record (beam count)") from None
    if n < 1 or len(tok) < n + 9:
        raise FuzzysegError(f"line {lineno}: malformed {kind} record (expected {n} ranges, "
                            "6 pose values and a timestamp)")
    vals = _floats(tok[2:n + 9], lineno, kind)
    return _Scan(lineno, vals[n + 6], np.array(vals[:n]), np.array(vals[n:n + 3]),
                 np.array(vals[n + 3:n + 6]), -math.pi / 2, _carmen_increment(n), None,
                 quantum=_quantum(tok[n + 8]))


def _parse(lines, source: str) -> _Parsed:
    p = _Parsed()
    try:
        for lineno, raw in enumerate(lines, start=1):
            tok = raw.split()
            if not tok or tok[0].startswith("#"):
                continue
            kind = tok[0]
            if kind == "ODOM":
                if len(tok) < 8:
                    raise FuzzysegError(f"line {lineno}: malformed ODOM record (too few fields)")
                v = _floats(tok[1:8], lineno, kind)
                p.odom.append((lineno, v[6], np.array(v[0:3]), v[3], v[4], p.tick(kind, v[6])))
                for k in _LASER_KINDS:
                    p.odom_after[k].append(len(p.scans[k]) - 1)
            elif kind in _LASER_KINDS:
                scan = _parse_laser(kind, tok, lineno)
                scan.clock = p.tick(kind, scan.stamp)
                p.scans[kind].append(scan)
            elif kind == "TRUEPOS":
                if len(tok) < 8:
                    raise FuzzysegError(f"line {lineno}: malformed TRUEPOS record")
                v = _floats(tok[1:8], lineno, kind)
                p.truepos.append((p.tick(kind, v[6]), np.array(v[0:3])))
                p.truepos_lines.append(lineno)
            elif kind == "PARAM":
                if len(tok) >= 3 and "front_laser_max" in tok[1]:
                    try:
                        p.range_max_param = float(tok[2])
                    except ValueError:
                        pass
    except (OSError, EOFError, UnicodeDecodeError, gzip.BadGzipFile, zlib.error) as exc:
        raise FuzzysegError(f"{source}: cannot read CARMEN log ({exc})") from None
    return p


MAX_STAMP = 9.2e9  # s, stamps at or beyond this do not fit in int64 nanoseconds


def _check_stamps(path: Path, p: _Parsed) -> None:
    """Refuse stamps that are not time since the epoch: negative, or past year 2261."""
    clocks = [o[5] for o in p.odom] + [t for t, _ in p.truepos]
    clocks += [s.clock for scans in p.scans.values() for s in scans]
    if clocks and not (min(clocks) >= 0.0 and max(clocks) < MAX_STAMP):
        bad = min(clocks) if min(clocks) < 0 else max(clocks)
        raise FuzzysegError(f"{path}: a timestamp of {bad:g} s is out of range (seconds "
                            f"since 1970: from 0 to {MAX_STAMP:g})")


def _ns(seconds: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(seconds, dtype=float) * 1e9).astype(np.int64)


def _median_pose(poses: np.ndarray) -> np.ndarray:
    if len(poses) == 0:
        return np.zeros(3)
    th = np.median(wrap_angle(poses[:, 2]))
    out = np.array([np.median(poses[:, 0]), np.median(poses[:, 1]), float(th)])
    out[np.abs(out) < 1e-9] = 0.0
    return out


def _track(stamps: np.ndarray, poses: np.ndarray, frame: str,
           velocities: np.ndarray | None = None) -> PoseTrack:
    """A time-sorted track (stable), keeping the last of records with equal stamps."""
    ns = _ns(stamps)
    order = np.argsort(ns, kind="stable")
    ns, poses = ns[order], poses[order]
    keep = np.append(ns[1:] != ns[:-1], True)
    vel = None if velocities is None else velocities[order][keep]
    return PoseTrack(ns[keep], poses[keep], frame_id=frame, child_frame_id="base_link",
                     velocities=vel)


def _judge_stamps(scans: list[_Scan]) -> str:
    """Why the scans' stamps cannot be the log's time base, or ``""`` when they can.

    Unusable: more than ``BAD_STAMP_SHARE`` of the scans stamped zero or negative, or of
    consecutive scans not increasing (repeated or stepping back), or a printed resolution
    coarser than ``RESOLUTION_SHARE`` of the median spacing of the scans.
    """
    n = len(scans)
    if n < 2:
        return ""
    t = np.array([s.stamp for s in scans])
    d = np.diff(t)
    bad = int((t <= 0.0).sum())
    if bad > BAD_STAMP_SHARE * n:
        return f"{bad} of {n} scan stamps are zero or negative"
    flat = int((d <= 0.0).sum())
    if flat > BAD_STAMP_SHARE * (n - 1):
        return f"{flat} of {n - 1} scan stamps repeat or step back"
    spacing = float(np.median(d[d > 0.0]))
    resolution = float(np.median([s.quantum for s in scans]))
    if resolution > RESOLUTION_SHARE * spacing:
        return (f"scan stamps printed to {resolution:g} s against a median scan spacing of "
                f"{spacing:g} s")
    return ""


def _file_order_clock(p: _Parsed, scans: list[_Scan]) -> None:
    """Replace every record's time by its place in the file: scan ``i`` at
    ``(i + 1) · NOMINAL_SCAN_PERIOD``, the records between two scans evenly between them."""
    lines = [s.line for s in scans]
    last = max(lines + [o[0] for o in p.odom] + p.truepos_lines) + 1
    times = NOMINAL_SCAN_PERIOD * np.arange(1, len(scans) + 1)
    xp = np.concatenate([[0.0], lines, [last]])
    fp = np.concatenate([[0.0], times, [times[-1] + NOMINAL_SCAN_PERIOD]])

    def at(line: int) -> float:
        return float(np.interp(line, xp, fp))

    for s in scans:
        s.stamp = s.clock = at(s.line)
    p.odom = [(ln, at(ln), q, tv, rv, at(ln)) for ln, _, q, tv, rv, _ in p.odom]
    p.truepos = [(at(ln), q) for ln, (_, q) in zip(p.truepos_lines, p.truepos, strict=True)]
    p.clock_repairs = {}


def read_carmen(path: str | os.PathLike[str]) -> Log:
    """Read a CARMEN ``.log`` / ``.log.gz`` into a :class:`Log` (see the module docstring).

    Units: metres, radians, ns. ``odom`` in frame ``odom``; ``ground_truth`` (corrected logs
    or ``TRUEPOS``) in frame ``map``; scans in frame ``laser``.
    """
    path = Path("/dev/stdin") if str(path) == "-" else Path(path)
    if not path.exists():
        raise FuzzysegError(f"{path}: no such file")
    if path.is_dir():
        raise FuzzysegError(f"{path}: a folder, not a CARMEN log")
    try:
        with open(path, "rb") as raw:
            # a pipe or FIFO can be read only once: hold it in memory
            data = None if path.is_file() else raw.read()
            gz = (raw.read(2) if data is None else data[:2]) == b"\x1f\x8b"
        binary = open(path, "rb") if data is None else io.BytesIO(data)  # noqa: SIM115
        fh = io.TextIOWrapper(gzip.GzipFile(fileobj=binary) if gz else binary,
                              encoding="utf-8")
    except OSError as exc:
        raise FuzzysegError(f"{path}: cannot read CARMEN log ({exc.strerror or exc})") from None
    with fh:
        p = _parse(fh, str(path))
    kind = next((k for k in _LASER_KINDS if p.scans[k]), None)
    if not p.odom and kind is None:
        raise FuzzysegError(f"{path}: not a CARMEN log (no ODOM, FLASER, RLASER or ROBOTLASER1 "
                            "records)")
    scans = p.scans[kind] if kind else []
    unusable = _judge_stamps(scans)
    if unusable:  # repeated, zero or negative stamps: file order is the time base
        _file_order_clock(p, scans)
    _check_stamps(path, p)  # what is left must be time since the epoch
    time_base = (f"file order, one scan every {NOMINAL_SCAN_PERIOD:g} s ({unusable})"
                 if unusable else "logged stamps")

    laser = None
    mount = np.zeros(3)
    if scans:
        n = len(scans[0].ranges)
        for s in scans:
            if len(s.ranges) != n:
                raise FuzzysegError(f"{path}: line {s.line}: {kind} has {len(s.ranges)} beams, "
                                    f"the first one {n}")
        first = scans[0]
        range_max = first.range_max or p.range_max_param or DEFAULT_RANGE_MAX
        ranges = np.array([s.ranges for s in scans], dtype=np.float32)
        ranges[(ranges >= min(NO_RETURN, range_max)) | (ranges <= 0.0)] = np.nan
        laser_poses = np.array([s.laser_pose for s in scans])
        robot_poses = np.array([s.robot_pose for s in scans])
        mount = _median_pose(relative(robot_poses, laser_poses))
        laser = LaserScans(_ns([s.clock for s in scans]), ranges, float(first.angle_min),
                           float(first.angle_increment), 0.0, float(range_max), mount,
                           frame_id="laser")

    corrected, odom, ground_truth, odometry = False, None, None, "measured"
    if scans and p.odom:
        corrected, odom, ground_truth, odometry = _recover_corrected(p, kind, scans, mount,
                                                                     bool(unusable))
    if odom is None:
        stamps = [o[5] for o in p.odom] + [s.clock for s in scans]
        poses = [o[2] for o in p.odom] + [s.robot_pose for s in scans]
        # velocities only when the track is ODOM records alone (scan poses carry none)
        vel = [(o[3], o[4]) for o in p.odom] if p.odom and not scans else None
        odom = _track(np.array(stamps), np.array(poses).reshape(-1, 3), "odom",
                      None if vel is None else np.array(vel).reshape(-1, 2))
    if ground_truth is None and p.truepos:
        ground_truth = _track(np.array([t for t, _ in p.truepos]),
                              np.array([q for _, q in p.truepos]), "map")

    meta = {"source": str(path), "format": "carmen", "laser_record": kind or "",
            "scans": str(len(scans)), "beams": str(laser.ranges.shape[1] if laser else 0),
            "odom_records": str(len(p.odom)), "odom_poses": str(len(odom)),
            "corrected": "true" if corrected else "false",
            "time_base": time_base, "odometry": odometry,
            "clock_repairs": " ".join(f"{k} {v}" for k, v in p.clock_repairs.items()) or "none",
            "ground_truth": ("scan poses (corrected log)" if corrected
                             else "TRUEPOS" if ground_truth is not None else "none")}
    return Log(odom=odom, scans=laser, ground_truth=ground_truth,
               metadata={"fuzzyseg.import": meta})


def _recover_corrected(p: _Parsed, kind: str, scans: list[_Scan], mount: np.ndarray,
                       file_order: bool = False
                       ) -> tuple[bool, PoseTrack | None, PoseTrack | None, str]:
    """Detect a GMapping-corrected log and recover its raw odometry (module docstring).

    The last value is ``"measured"``, or ``"missing …"`` when fewer than
    ``ODOM_MEASURED_SHARE`` of the scan steps have a prediction record (the odometry of the
    others would be no motion, silently wrong: the localizer refuses such a log).
    With ``file_order`` the stamps say nothing: the prediction is the last ODOM record
    before the next scan.
    """
    n = len(scans)
    after = np.array(p.odom_after[kind])  # for each ODOM record: index of the scan before it
    odom_poses = np.array([o[2] for o in p.odom])
    odom_stamps = np.array([o[1] for o in p.odom])
    # scan poses of the robot (base_link) in the corrected frame
    laser_ref = np.array([s.laser_pose for s in scans])
    ref = compose(laser_ref, inverse(mount))
    firsts = np.searchsorted(after, np.arange(n), side="left")  # first ODOM after each scan
    anchored = np.zeros(n, dtype=bool)
    for k in range(n):
        j = firsts[k]
        if j < len(after) and after[j] == k:
            d = odom_poses[j] - laser_ref[k]
            d[2] = wrap_angle(d[2])
            anchored[k] = bool(np.all(np.abs(d) < ANCHOR_TOL))
    if n < 2 or anchored[:-1].mean() < CORRECTED_FRACTION:
        return False, None, None, "measured"
    inc = np.zeros((n, 3))
    measured = 0
    for k in range(n - 1):
        # ODOM records between scan k and scan k+1; the re-anchoring one is the pose k itself
        lo, hi = firsts[k], firsts[k + 1]
        if hi <= lo:
            continue  # no odometry between the scans: no motion measured
        cand = np.arange(lo, hi)
        if anchored[k]:
            if len(cand) == 1:
                continue  # only the re-anchoring record: no prediction, no motion measured
            cand = cand[1:]
        measured += 1
        same = ([] if file_order else
                cand[np.abs(odom_stamps[cand] - scans[k + 1].stamp) < 1e-6])
        j = same[-1] if len(same) else cand[-1]
        pred = compose(odom_poses[j], inverse(mount))
        inc[k + 1] = relative(ref[k], pred)
    raw = np.zeros((n, 3))
    for k in range(1, n):
        raw[k] = compose(raw[k - 1], inc[k])
    stamps = np.array([s.clock for s in scans])
    odometry = "measured"
    if measured < ODOM_MEASURED_SHARE * (n - 1):
        odometry = (f"missing (only {measured} of {n - 1} scan steps have an odometry "
                    "prediction record)")
    return True, _track(stamps, raw, "odom"), _track(stamps, ref, "map"), odometry
