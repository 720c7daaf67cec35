"""Robot logs: read a log (ours, or anyone's ROS 2 bag) into a :class:`Log`; write one.

Our logs are MCAP with the ROS 2 profile (docs/formats.md "Logs"): ``/scan``, ``/sonar``,
``/odom``, ``/ground_truth``, ``/tf_static`` and the line map as attachment ``map.json``.
Units: metres, radians, nanoseconds since the epoch. A log message's log time is its
header stamp. Frames follow REP 105 (``map``, ``odom``, ``base_link``).
"""

from __future__ import annotations

import math
import re
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np

from ..errors import FuzzysegError
from ..records import LaserScans, Log, PoseTrack, SonarReadings
from .cdr import (
    cdr_string,
    cdr_table,
    frame_name,
    header_tail,
    pack_odometry,
    pack_scans,
    pack_sonar,
    pack_tf,
    same_bytes,
    stamp_of,
    table_stamps,
    yaw_of,
)
from .container import Bag, McapOut, check_type, open_bag, topic_list, write_mcap
from .linemap import line_map_from_json
from .messages import (
    LASER_SCAN,
    ODOMETRY,
    POSE_COV_STAMPED,
    POSE_TYPES,
    RANGE,
    TF_MESSAGE,
    new,
)
from .tf import matrix, odom_from_tf, planar, transform_msg, tree_from, turn_upright

MAP_ATTACHMENT = "map.json"
ZERO_QUATERNION = 1e-12  # -, a quaternion with a smaller squared norm has no orientation
TRACK_CHUNK = 4096  # odometry messages decoded at a time while a log is read


def add_track(out: McapOut, topic: str, track: PoseTrack) -> None:
    """``topic``: ``nav_msgs/Odometry`` at every pose of ``track`` (packed as written)."""
    def pack(i: int, j: int) -> list[bytes]:
        vel = None if track.velocities is None else track.velocities[i:j]
        return pack_odometry(PoseTrack(track.stamps_ns[i:j], track.poses[i:j], track.frame_id,
                                       track.child_frame_id, vel))

    out.add_series(topic, ODOMETRY, track.stamps_ns, pack)


def add_tf(out: McapOut, track: PoseTrack, parent: str = "odom",
           child: str = "base_link") -> None:
    """``/tf``: ``parent`` -> ``child`` at every pose of ``track``."""
    out.add_series("/tf", TF_MESSAGE, track.stamps_ns,
                   lambda i, j: pack_tf(track.stamps_ns[i:j], track.poses[i:j], parent, child))


def write_log(path: str | Path, log: Log,
              metadata: dict[str, dict[str, str]] | None = None) -> None:
    """Write ``log`` as an MCAP ROS 2 log (docs/formats.md "Logs"), atomically.

    Topics ``/scan``, ``/sonar`` (one Range per reading, frame ``sonar_<i>``), ``/odom``,
    ``/tf`` (``odom`` -> ``base_link`` at every odometry stamp, REP 105), ``/ground_truth``,
    ``/tf_static`` (``base_link`` -> laser and sonar frames from the mounts); attachment
    ``map.json``; MCAP metadata from ``log.metadata`` and ``metadata``.
    """
    start = log.start_ns

    def fill(out: McapOut) -> None:
        transforms = []
        if log.scans is not None:
            transforms.append(transform_msg(start, "base_link", log.scans.frame_id,
                                         log.scans.mount))
        if log.sonar is not None:
            for i, mount in enumerate(np.asarray(log.sonar.mounts).reshape(-1, 3)):
                transforms.append(transform_msg(start, "base_link", f"sonar_{i}", mount))
        if transforms:
            out.add("/tf_static", TF_MESSAGE, new(TF_MESSAGE, transforms=transforms), start)
        if log.scans is not None:
            for stamp, raw in zip(log.scans.stamps_ns, pack_scans(log.scans), strict=True):
                out.add_raw("/scan", LASER_SCAN, raw, int(stamp))
        if log.sonar is not None:
            for stamp, raw in zip(log.sonar.stamps_ns, pack_sonar(log.sonar), strict=True):
                out.add_raw("/sonar", RANGE, raw, int(stamp))
        add_track(out, "/odom", log.odom)
        add_tf(out, log.odom)
        if log.ground_truth is not None:
            add_track(out, "/ground_truth", log.ground_truth)

    attachments = {} if log.line_map is None else {MAP_ATTACHMENT: log.line_map.to_json().encode()}
    meta = {**log.metadata, **(metadata or {})}
    write_mcap(path, fill, attachments, meta, start)


def pose_of(msg: object, typename: str) -> tuple[object, object | None, str]:
    """(geometry_msgs/Pose, Twist or None, child frame) of a pose-like message."""
    if typename == ODOMETRY:
        return msg.pose.pose, msg.twist.twist, frame_name(msg.child_frame_id)
    if typename == POSE_COV_STAMPED:
        return msg.pose.pose, None, ""
    return msg.pose, None, ""


class TrackBuilder:
    def __init__(self, typename: str) -> None:
        self.typename = typename
        self.stamps: list[int] = []
        self.rows: list[tuple[float, float, float, float, float]] = []
        self.frame_id = ""
        self.child = ""

    def add(self, msg: object, log_time: int) -> None:
        pose, twist, child = pose_of(msg, self.typename)
        if not self.stamps:
            self.frame_id = frame_name(msg.header.frame_id)
            self.child = child
        self.stamps.append(stamp_of(msg.header) or log_time)
        v = (twist.linear.x, twist.angular.z) if twist is not None else (0.0, 0.0)
        q = pose.orientation
        unit = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w > ZERO_QUATERNION
        yaw = yaw_of(q) if unit else math.nan
        self.rows.append((pose.position.x, pose.position.y, yaw, *v))

    def track(self, frame_id: str, child: str, topic: str = "") -> PoseTrack:
        stamps = np.asarray(self.stamps, dtype=np.int64)
        rows = np.array(self.rows, dtype=float).reshape(-1, 5)  # a copy: rows may be a view
        # a pose with a NaN / inf coordinate or a zero quaternion is dropped and counted
        bad = ~np.isfinite(rows[:, :3]).all(axis=1)
        if bad.any():
            if bad.all():
                raise FuzzysegError(f"{topic}: none of its {len(rows)} poses is usable "
                                    "(NaN or infinite coordinates, or zero quaternions)")
            warnings.warn(f"{topic}: dropped {int(bad.sum())} of {len(rows)} poses with NaN or "
                          "infinite coordinates or a zero quaternion", stacklevel=2)
            stamps, rows = stamps[~bad], rows[~bad]
        rows[:, 3:5] = np.where(np.isfinite(rows[:, 3:5]), rows[:, 3:5], 0.0)
        order = np.argsort(stamps, kind="stable")
        stamps, rows = stamps[order], rows[order]
        vel = rows[:, 3:5] if self.typename == ODOMETRY and np.any(rows[:, 3:5]) else None
        return PoseTrack(stamps, rows[:, :3].copy(), self.frame_id or frame_id,
                         self.child or child, None if vel is None else vel.copy())


def read_track(path: str | Path, topic: str) -> PoseTrack:
    """The poses on ``topic`` (Odometry, PoseStamped or PoseWithCovarianceStamped) of any
    MCAP or bag, sorted by header stamp; frames as the messages name them."""
    with open_bag(path) as bag:
        if topic not in bag.topics:
            raise _missing_topic(bag, "pose", topic, "--topic")
        check_type(bag, topic, POSE_TYPES)
        builder = TrackBuilder(bag.topics[topic])
        for _, log_time, msg in bag.read({topic}):
            builder.add(msg, log_time)
    if not builder.stamps:
        raise FuzzysegError(f"{path}: topic {topic} has no messages")
    return builder.track("map", "base_link")


def _missing_topic(bag: Bag, what: str, topic: str, option: str) -> FuzzysegError:
    return FuzzysegError(f"{bag.path}: no {what} topic {topic!r}; the log has: {topic_list(bag)}"
                         f" (choose another with {option})")


def read_log(path: str | Path, **options: object) -> Log:
    """Read a log: :func:`read_messages`, with a message whose fields do not match its type
    (a damaged or foreign message definition in the file) as one :class:`FuzzysegError`."""
    try:
        return read_messages(path, **options)
    except (AttributeError, TypeError, KeyError, IndexError, ValueError) as exc:
        raise FuzzysegError(f"{path}: a message does not have the fields of its type (a "
                            f"damaged or foreign message definition: {exc})") from None


def read_messages(path: str | Path, *, scan_topic: str | None = "/scan",
                  sonar_topic: str | None = "/sonar", odom_topic: str = "/odom",
                  ground_truth_topic: str | None = "/ground_truth",
                  base_frame: str = "base_link", salvage: bool = False) -> Log:
    """Read a log (our MCAP, a bare ``.mcap``, or a rosbag2 folder / ``.db3``) into a Log.

    Laser ranges outside ``[range_min, range_max]`` become NaN. Sensor mounts come from
    ``/tf_static`` (chains composed, projected to (x, y, yaw)); a sensor frame without a
    transform gets mount 0. Odometry comes from ``odom_topic`` or, when that topic is
    absent, from ``/tf`` (``odom`` -> ``base_frame``). Sonar, ground truth and the
    ``map.json`` attachment are optional. ``scan_topic=None`` reads no laser.

    Odometry velocities come from the twist (forward speed, yaw rate); a track whose twists
    are all zero (or that is not ``nav_msgs/Odometry``) gets ``velocities=None``. Sonar
    frames named ``sonar_<i>`` keep index ``i``; other frame names are numbered in sorted
    order. Stamps are header stamps (log time where a header stamp is zero).
    """
    base_frame = frame_name(base_frame)
    with open_bag(path, salvage) as bag:
        wanted: set[str] = set()
        if scan_topic:
            if scan_topic not in bag.topics:
                raise _missing_topic(bag, "laser scan", scan_topic, "--scan-topic")
            check_type(bag, scan_topic, (LASER_SCAN,))
            wanted.add(scan_topic)
        use_sonar = bool(sonar_topic) and sonar_topic in bag.topics
        if use_sonar:
            check_type(bag, sonar_topic, (RANGE,))
            wanted.add(sonar_topic)
        odom_in_tf = odom_topic not in bag.topics
        if odom_in_tf:
            if "/tf" not in bag.topics:
                raise FuzzysegError(
                    f"{bag.path}: no odometry: no topic {odom_topic!r} and no /tf; the log "
                    f"has: {topic_list(bag)} (choose another with --odom-topic)")
            wanted.add("/tf")
        else:
            check_type(bag, odom_topic, POSE_TYPES)
            wanted.add(odom_topic)
        use_gt = bool(ground_truth_topic) and ground_truth_topic in bag.topics
        if use_gt:
            check_type(bag, ground_truth_topic, POSE_TYPES)
            wanted.add(ground_truth_topic)
        if "/tf_static" in bag.topics and bag.topics["/tf_static"] == TF_MESSAGE:
            wanted.add("/tf_static")

        bulk_topics = {t for t in (scan_topic, sonar_topic, odom_topic, ground_truth_topic)
                       if t in wanted and bag.topics[t] in (LASER_SCAN, RANGE, ODOMETRY)}
        bulk: dict[str, tuple[list[int], list[bytes]]] = {t: ([], []) for t in bulk_topics}
        others: dict[str, list[tuple[int, object]]] = defaultdict(list)
        static_edges: list[tuple[str, str, np.ndarray]] = []
        tf_odom: list[tuple[int, str, np.ndarray]] = []

        # pose tracks are decoded chunk by chunk as they are read, so that a long log's raw
        # odometry and ground-truth messages are never all in memory at once
        track_frames = {t: f for t, f in ((odom_topic, "odom"), (ground_truth_topic, "map"))
                        if t in bulk and bag.topics[t] == ODOMETRY}
        track_parts: dict[str, list[PoseTrack]] = {t: [] for t in track_frames}
        for topic, log_time, raw in bag.read_raw(wanted):
            if topic in bulk:
                times, raws = bulk[topic]
                times.append(log_time)
                raws.append(raw)
                if topic in track_frames and len(raws) >= TRACK_CHUNK:
                    track_parts[topic].append(_decode_track(bag, topic, bulk, others,
                                                            track_frames[topic], base_frame))
                    bulk[topic] = ([], [])
                continue
            msg = bag.decode(raw, topic)
            if topic == "/tf_static":
                for t in msg.transforms:
                    static_edges.append((frame_name(t.header.frame_id),
                                         frame_name(t.child_frame_id),
                                         matrix(t.transform.translation, t.transform.rotation)))
            elif topic == "/tf":
                for t in msg.transforms:
                    if frame_name(t.header.frame_id) == "odom":
                        tf_odom.append((stamp_of(t.header) or log_time,
                                        frame_name(t.child_frame_id),
                                        matrix(t.transform.translation, t.transform.rotation)))
            else:
                others[topic].append((log_time, msg))

        bag.verify(chunks=False)
        _note_dropped(bag)
        tree = tree_from(static_edges, base_frame)

        def mount(frame: str) -> np.ndarray:
            return planar(tree[frame]) if frame in tree else np.zeros(3)

        scans = None
        if scan_topic:
            times, raws = bulk[scan_topic]
            if not raws:
                raise FuzzysegError(f"{bag.path}: topic {scan_topic} has no messages")
            scans = _decode_scans(bag, scan_topic, times, raws)
            scans.mount = mount(scans.frame_id)
            if scans.frame_id in tree and tree[scans.frame_id][2, 2] < 0:
                turn_upright(scans)
        sonar = None
        if use_sonar and bulk[sonar_topic][1]:
            sonar = _decode_sonar(bag, sonar_topic, *bulk[sonar_topic], tree, mount)
        for topic, parts in track_parts.items():  # the rest of each chunked track
            if bulk[topic][1] or not parts:
                parts.append(_decode_track(bag, topic, bulk, others, track_frames[topic],
                                           base_frame))
        if odom_in_tf:
            odom_track = odom_from_tf(bag.path, tf_odom, tree, base_frame)
        elif odom_topic in track_parts:
            odom_track = _join_tracks(track_parts[odom_topic])
        else:
            odom_track = _decode_track(bag, odom_topic, bulk, others, "odom", base_frame)
        if len(odom_track) == 0:
            raise FuzzysegError(f"{bag.path}: the odometry has no messages")
        ground_truth = None
        if use_gt:
            ground_truth = (_join_tracks(track_parts[ground_truth_topic])
                            if ground_truth_topic in track_parts else
                            _decode_track(bag, ground_truth_topic, bulk, others, "map",
                                          base_frame))
            ground_truth = ground_truth if len(ground_truth) else None
        line_map = None
        data = bag.attachment(MAP_ATTACHMENT)
        if data is not None:
            line_map = line_map_from_json(data.decode("utf-8", "replace"),
                                          f"{bag.path}: attachment {MAP_ATTACHMENT}")
        return Log(odom=odom_track, scans=scans, sonar=sonar, ground_truth=ground_truth,
                   line_map=line_map, metadata=bag.metadata())


def read_scans(bag: Bag, topic: str = "/scan", base_frame: str = "base_link"
               ) -> LaserScans | None:
    """The laser scans on ``topic`` of an opened bag with their mount from ``/tf_static``
    (as :func:`read_log` reads them), or ``None`` when the bag has no such topic."""
    if bag.topics.get(topic) != LASER_SCAN or not bag.counts.get(topic):
        return None
    wanted = {topic}
    if bag.topics.get("/tf_static") == TF_MESSAGE:
        wanted.add("/tf_static")
    times, raws, edges = [], [], []
    for t, log_time, raw in bag.read_raw(wanted):
        if t == topic:
            times.append(log_time)
            raws.append(raw)
            continue
        for tr in bag.decode(raw, t).transforms:
            edges.append((frame_name(tr.header.frame_id), frame_name(tr.child_frame_id),
                          matrix(tr.transform.translation, tr.transform.rotation)))
    if not raws:
        return None
    tree = tree_from(edges, frame_name(base_frame))
    scans = _decode_scans(bag, topic, times, raws)
    if scans.frame_id in tree:
        scans.mount = planar(tree[scans.frame_id])
        if tree[scans.frame_id][2, 2] < 0:
            turn_upright(scans)
    return scans


def _decode_scans(bag: Bag, topic: str, times: list[int], raws: list[bytes]) -> LaserScans:
    first = bag.decode(raws[0], topic)
    n_beams = len(first.ranges)
    geom = (float(first.angle_min), float(first.angle_increment), float(first.range_min),
            float(first.range_max), frame_name(first.header.frame_id), n_beams)
    table = cdr_table(raws)
    if table is not None:
        _, pos = header_tail(first.header.frame_id)
        start = 4 + pos + (-pos % 4) + 32  # after 7 float32 and the beam count
        count = np.ascontiguousarray(table[:, start - 4:start]).view("<u4").reshape(-1)
        if same_bytes(table, 12, 4 + pos) and np.all(count == n_beams):
            ranges = np.ascontiguousarray(table[:, start:start + 4 * n_beams]).view("<f4")
            return _laser_scans(bag.path, table_stamps(table, times), ranges, geom)
    msgs = [bag.decode(r, topic) for r in raws]
    stamps = [stamp_of(m.header) or t for m, t in zip(msgs, times, strict=True)]
    return _laser_scans(bag.path, stamps, [m.ranges for m in msgs], geom)


def _decode_sonar(bag: Bag, topic: str, times: list[int], raws: list[bytes],
                  tree: dict[str, np.ndarray], mount: callable) -> SonarReadings:
    first = bag.decode(raws[0], topic)
    geom = (float(first.field_of_view), float(first.min_range), float(first.max_range))
    n = len(raws)
    lengths = np.fromiter(map(len, raws), dtype=np.int64, count=n)
    stamps = np.zeros(n, dtype=np.int64)
    frames = np.empty(n, dtype=object)
    ranges = np.zeros(n)
    fast = True
    # one table per message size and frame-name length ("sonar_9" and "sonar_10" give
    # messages of the same size, their payloads start at the same offset after padding)
    name_lens = np.fromiter((int.from_bytes(r[12:16], "little") if len(r) >= 16 else -1
                             for r in raws), dtype=np.int64, count=n)
    keys = lengths * (1 << 32) + name_lens
    for key in np.unique(keys):
        pick = np.flatnonzero(keys == key)
        size = lengths[pick[0]]
        table = cdr_table([raws[i] for i in pick])
        if table is None or not same_bytes(table, 12, 16):
            fast = False
            break
        name_len = int(np.ascontiguousarray(table[0, 12:16]).view("<u4")[0])  # with the NUL
        pos = 8 + 4 + name_len + 1  # payload offset after radiation_type
        pos += -pos % 4
        if size != 4 + pos + 16:  # fov, min, max, range (a Range with more fields: slow path)
            fast = False
            break
        stamps[pick] = table_stamps(table, [times[i] for i in pick])
        names, inverse = np.unique(table[:, 16:16 + name_len - 1], axis=0, return_inverse=True)
        text = np.array([frame_name(bytes(row).decode("utf-8", "replace")) for row in names],
                        dtype=object)
        frames[pick] = text[inverse.reshape(-1)]
        ranges[pick] = np.ascontiguousarray(table[:, 4 + pos + 12:4 + pos + 16]).view("<f4")[:, 0]
    if not fast:
        msgs = [bag.decode(r, topic) for r in raws]
        stamps = np.array([stamp_of(m.header) or t for m, t in zip(msgs, times, strict=True)],
                          dtype=np.int64)
        frames = np.array([frame_name(m.header.frame_id) for m in msgs], dtype=object)
        ranges = np.array([m.range for m in msgs], dtype=float)
    return _sonar_readings(stamps, list(frames), ranges, geom, tree, mount)


def _decode_track(bag: Bag, topic: str, bulk: dict[str, tuple[list[int], list[bytes]]],
                  others: dict[str, list[tuple[int, object]]], frame_id: str,
                  child: str) -> PoseTrack:
    """A pose track from Odometry (bulk) or PoseStamped / PoseWithCovarianceStamped."""
    typename = bag.topics[topic]
    if topic in bulk:
        times, raws = bulk[topic]
        if not raws:
            return PoseTrack(np.zeros(0, np.int64), np.zeros((0, 3)), frame_id, child)
        first = bag.decode(raws[0], topic)
        table = cdr_table(raws)
        if table is not None:
            _, pos = header_tail(first.header.frame_id)
            _, pos = cdr_string(first.child_frame_id, pos)
            pos += -pos % 8
            if table.shape[1] == 4 + pos + 85 * 8 and same_bytes(table, 12, 4 + pos):
                body = np.ascontiguousarray(table[:, 4 + pos:]).view("<f8")
                qx, qy, qz, qw = body[:, 3], body[:, 4], body[:, 5], body[:, 6]
                yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
                yaw[~(qx * qx + qy * qy + qz * qz + qw * qw > ZERO_QUATERNION)] = np.nan
                builder = TrackBuilder(typename)
                builder.frame_id = frame_name(first.header.frame_id)
                builder.child = frame_name(first.child_frame_id)
                builder.stamps = table_stamps(table, times)
                builder.rows = np.column_stack([body[:, 0], body[:, 1], yaw, body[:, 43],
                                                body[:, 48]])
                return builder.track(frame_id, child, f"{bag.path}: {topic}")
        msgs = [(t, bag.decode(r, topic)) for t, r in zip(times, raws, strict=True)]
    else:
        msgs = others.get(topic, [])
    builder = TrackBuilder(typename)
    for log_time, msg in msgs:
        builder.add(msg, log_time)
    return builder.track(frame_id, child, f"{bag.path}: {topic}")


def _join_tracks(parts: list[PoseTrack]) -> PoseTrack:
    """One track from tracks decoded chunk by chunk (file order), stably sorted by stamp as
    the whole track would have been; velocities zero where a chunk had none (all zero)."""
    if len(parts) == 1:
        return parts[0]
    stamps = np.concatenate([p.stamps_ns for p in parts])
    poses = np.concatenate([p.poses for p in parts])
    vel = None
    if any(p.velocities is not None for p in parts):
        vel = np.concatenate([p.velocities if p.velocities is not None
                              else np.zeros((len(p), 2)) for p in parts])
    order = np.argsort(stamps, kind="stable")
    first = parts[0]
    return PoseTrack(stamps[order], poses[order], first.frame_id, first.child_frame_id,
                     None if vel is None else vel[order])


def _laser_scans(path: Path, stamps: list[int], ranges: list[np.ndarray],
                 geom: tuple) -> LaserScans:
    angle_min, increment, range_min, range_max, frame, n_beams = geom
    if n_beams == 0:
        raise FuzzysegError(f"{path}: the laser scans have no beams")
    if not (math.isfinite(angle_min) and math.isfinite(increment) and increment != 0.0
            and abs(increment) * (n_beams - 1) <= 2 * math.pi + 1e-6):
        raise FuzzysegError(f"{path}: the laser scans' angles are unusable (angle_min "
                            f"{angle_min}, angle_increment {increment}: finite, non-zero, "
                            "a field of view of at most 360 degrees)")
    if not (math.isfinite(range_min) and range_max > range_min):
        raise FuzzysegError(f"{path}: the laser scans' range limits are unusable "
                            f"(range_min {range_min}, range_max {range_max})")
    lengths = {len(r) for r in ranges}
    if len(lengths) == 1:
        # a copy: a table of one message is a read-only view of its bytes
        table = np.array(ranges, dtype=np.float32).reshape(len(ranges), n_beams)
    else:
        # Some drivers vary the beam count slightly; keep the first scan's geometry.
        warnings.warn(f"{path}: laser scans have {min(lengths)}..{max(lengths)} beams; "
                      f"using the first scan's {n_beams} (extra beams dropped, missing = NaN)",
                      stacklevel=3)
        table = np.full((len(ranges), n_beams), np.nan, dtype=np.float32)
        for i, r in enumerate(ranges):
            m = min(n_beams, len(r))
            table[i, :m] = r[:m]
    with np.errstate(invalid="ignore"):
        table[~((table >= range_min) & (table <= range_max))] = np.nan
    stamps_arr = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(stamps_arr, kind="stable")
    return LaserScans(stamps_arr[order], table[order], angle_min, increment, range_min,
                      range_max, frame_id=frame)


_SONAR_NAME = re.compile(r"^sonar_(\d+)$")


def _sonar_readings(stamps: list[int], frames: list[str], ranges: list[float],
                    geom: tuple, tree: dict[str, np.ndarray], mount: callable) -> SonarReadings:
    names = sorted(set(frames))
    numbered = all(_SONAR_NAME.match(n) for n in names)
    if numbered:
        indices = {int(_SONAR_NAME.match(n).group(1)) for n in names}
        indices |= {int(m.group(1)) for f in tree if (m := _SONAR_NAME.match(f))}
        frame_of = {i: f"sonar_{i}" for i in range(max(indices) + 1)}
        index = {n: int(_SONAR_NAME.match(n).group(1)) for n in names}
    else:
        frame_of = dict(enumerate(names))
        index = {n: i for i, n in frame_of.items()}
    mounts = np.array([mount(frame_of[i]) for i in range(len(frame_of))]).reshape(-1, 3)
    stamps_arr = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(stamps_arr, kind="stable")
    sensor = np.array([index[f] for f in frames], dtype=np.int64)
    fov, min_range, max_range = geom
    if not (math.isfinite(fov) and 0 <= fov <= math.pi and math.isfinite(min_range)
            and max_range > min_range):
        raise FuzzysegError(f"sonar: unusable Range geometry (field_of_view {fov}, "
                            f"min_range {min_range}, max_range {max_range})")
    values = np.asarray(ranges, dtype=float)[order]
    ok = np.isfinite(values)
    if not ok.all():  # NaN or inf readings are dropped and counted
        warnings.warn(f"sonar: dropped {int((~ok).sum())} of {len(ok)} readings with NaN or "
                      "infinite ranges", stacklevel=3)
    return SonarReadings(stamps_arr[order][ok], sensor[order][ok], values[ok], mounts, fov,
                         min_range, max_range)


def _note_dropped(bag: Bag) -> None:
    n, messages, ranges = bag.dropped()
    if ranges:
        shown = ", ".join(ranges[:5]) + (", ..." if len(ranges) > 5 else "")
        what = f"{messages} messages" if messages else "their messages"
        warnings.warn(f"{bag.path}: --salvage skipped {n} damaged chunk(s) and {what} "
                      f"({shown})", stacklevel=3)


def log_info(path: str | Path, check: bool = False, salvage: bool = False) -> dict:
    """What a log holds, without decoding messages.

    Returns ``{"path", "format", "topics": [{"topic", "type", "count"}], "message_count",
    "start_ns", "end_ns", "duration_s", "attachments": [{"name", "size"}], "metadata":
    [names]}``; times in ns since the epoch, duration in seconds.
    """
    with open_bag(path, salvage) as bag:
        if check:
            bag.verify()
            _note_dropped(bag)
        topics = [{"topic": t, "type": bag.topics[t], "count": int(bag.counts.get(t, 0))}
                  for t in sorted(bag.topics)]
        return {
            "path": str(bag.path),
            "format": bag.kind,
            "topics": topics,
            "message_count": sum(t["count"] for t in topics),
            "start_ns": int(bag.start_ns),
            "end_ns": int(bag.end_ns),
            "duration_s": (int(bag.end_ns) - int(bag.start_ns)) / 1e9,
            "attachments": [{"name": n, "size": int(s)} for n, s in bag.attachments],
            "metadata": list(bag.metadata_names),
        }
