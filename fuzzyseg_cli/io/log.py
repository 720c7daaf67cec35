"""Read and write every MCAP file fuzzyseg uses: logs, fuzzy segments, localization results.

Files are MCAP with the ROS 2 profile: CDR messages with their ``ros2msg`` definitions
embedded (CONTRACT "Logs", "Fuzzy segments", "Localization results"), so Foxglove,
``ros2 bag`` and ``rosbags`` read them. :func:`read_log` also reads other people's ROS 2
bags: a bare ``.mcap`` file, or a bag folder (``metadata.yaml`` + mcap or sqlite3 ``.db3``
storage; ``.db3`` carries no definitions and is decoded with the ROS 2 Humble types).

Units: metres, radians, nanoseconds since the epoch. A log message's log time is its
header stamp. Frames follow REP 105 (``map``, ``odom``, ``base_link``).

Damaged files: a file that is not MCAP (bad magic) and a truncated MCAP file (no footer, or
the data ends inside a record) raise :class:`FuzzysegError`. We deliberately do not read
"what is intact" of a truncated log: a silently shortened log would give wrong durations
and metrics without anyone noticing. The message names ``pymcap-cli recover``, which
salvages the intact part into a new, valid file.
"""

from __future__ import annotations

import math
import re
import struct
import warnings
from collections import defaultdict
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from .. import __version__
from ..errors import FuzzysegError
from ..linemap import LineMap
from ..records import (
    BeliefSnapshot,
    Estimates,
    FuzzySegments,
    LaserScans,
    LocalizationRun,
    Log,
    PoseTrack,
    Sensor,
    SonarReadings,
)
from .atomic import atomic_path
from .files import file_stem
from .linemap import line_map_from_json
from .messages import (
    FUZZY_SEGMENT,
    FUZZY_SEGMENT_ARRAY,
    LOCALIZATION_STATE,
    msgdef_text,
    new,
    typestore,
    typestore_from_definitions,
)

MAGIC = b"\x89MCAP0\r\n"
MAP_ATTACHMENT = "map.json"
RUN_METADATA = "fuzzyseg.run"

LASER_SCAN = "sensor_msgs/msg/LaserScan"
RANGE = "sensor_msgs/msg/Range"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
POSE_TYPES = (ODOMETRY, POSE_COV_STAMPED, POSE_STAMPED)

SEGMENT_TOPICS = {"laser": "/fuzzy_segments/laser", "sonar": "/fuzzy_segments/sonar"}
MARKER_TOPIC = "/fuzzy_segments/markers"
MARKER_COLOURS = {"laser": (1.0, 0.3, 0.1, 1.0), "sonar": (0.1, 0.5, 1.0, 1.0)}  # RGBA
MARKER_WIDTH = 0.03  # m, line width of the drawn segments

#: Variance given to the heading of an estimate whose box allows any heading [rad^2].
ANY_HEADING_VARIANCE = 1.0e6

# /tf_static must be latched (transient local) for `ros2 bag play` to hand it to late
# subscribers; rosbag2 reads the QoS from this channel metadata key.
_LATCHED_QOS = (
    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
    "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n"
    "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  avoid_ros_namespace_conventions: false"
)


# --------------------------------------------------------------------------- helpers


def _time(stamp_ns: int) -> object:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return new("builtin_interfaces/msg/Time", sec=sec, nanosec=nsec)


def _header(stamp_ns: int, frame_id: str) -> object:
    return new("std_msgs/msg/Header", stamp=_time(stamp_ns), frame_id=frame_id)


def _stamp_ns(header: object) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _quat(yaw: float) -> object:
    return new("geometry_msgs/msg/Quaternion", z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def _yaw(q: object) -> float:
    """Heading of a 3-D orientation projected on the plane [rad]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _pose(x: float, y: float, yaw: float) -> object:
    return new("geometry_msgs/msg/Pose",
               position=new("geometry_msgs/msg/Point", x=float(x), y=float(y)),
               orientation=_quat(float(yaw)))


def _frame(name: str) -> str:
    return name[1:] if name.startswith("/") else name


# 3-D rigid transforms as 4x4 matrices, for /tf chains.
def _matrix(t: object, q: object) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = (t.x, t.y, t.z)
    return m


def _inverse(m: np.ndarray) -> np.ndarray:
    inv = np.eye(4)
    inv[:3, :3] = m[:3, :3].T
    inv[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return inv


def _planar(m: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of a 3-D transform projected on the plane."""
    return np.array([m[0, 3], m[1, 3], math.atan2(m[1, 0], m[0, 0])])


def _turn_upright(scans: LaserScans) -> None:
    """Scans of a laser mounted upside down (its z axis pointing down), in place, as an
    upright laser at the same planar pose sees them: seen from above it sweeps clockwise,
    so beam ``i`` at ``a_i`` points at ``yaw − a_i``; the beams are reversed and the angles
    negated, keeping the increment positive."""
    n = scans.ranges.shape[1]
    scans.angle_min = -(scans.angle_min + (n - 1) * scans.angle_increment)
    scans.ranges = np.ascontiguousarray(scans.ranges[:, ::-1])


def _tree_from(edges: Iterable[tuple[str, str, np.ndarray]], root: str) -> dict[str, np.ndarray]:
    """Transform root -> frame of every frame reachable through ``edges`` (parent, child, T)."""
    adj: dict[str, list[tuple[str, np.ndarray]]] = defaultdict(list)
    for parent, child, m in edges:
        adj[parent].append((child, m))
        adj[child].append((parent, _inverse(m)))
    found = {root: np.eye(4)}
    todo = [root]
    while todo:
        frame = todo.pop()
        for other, m in adj[frame]:
            if other not in found:
                found[other] = found[frame] @ m
                todo.append(other)
    return found


# --------------------------------------------------------------------------- writing


class _McapOut:
    """An MCAP writer for ROS 2 CDR messages with embedded ``ros2msg`` schemas."""

    def __init__(self, stream: object, summary_offsets: bool) -> None:
        # Writer settings, checked with `pymcap-cli doctor` (see tests/io/test_log.py):
        # * `mcap` 1.6's Writer always writes SummaryOffset records for the AttachmentIndex
        #   and MetadataIndex groups, even when a file has no attachment or no metadata;
        #   doctor reports each such offset as an ERROR (SUMMARY_OFFSET_WITHOUT_GROUP). So
        #   summary offsets are written only when the file has both attachments and
        #   metadata; otherwise doctor notes only an "info" (MISSING_SUMMARY_OFFSETS), and
        #   the `mcap` and `rosbags` readers do not need the offsets (they read the summary
        #   section from the footer's summary_start).
        # * Message.sequence all zero is another doctor "info": we number messages per
        #   channel from 1, as rosbag2 does.
        # * Messages are written in log-time order, so players see monotonic time.
        # The rest are the defaults: zstd chunks of 1 MiB, chunk and message indexes,
        # statistics, CRCs.
        self.writer = Writer(stream, compression=CompressionType.ZSTD,
                             use_summary_offsets=summary_offsets)
        self.writer.start(profile="ros2", library=f"fuzzyseg {__version__}")
        self.store = typestore()
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.sequence: dict[int, int] = {}
        self.pending: list[tuple[int, int, int, bytes]] = []

    def channel(self, topic: str, typename: str) -> int:
        if topic not in self.channels:
            if typename not in self.schemas:
                self.schemas[typename] = self.writer.register_schema(
                    name=typename, encoding="ros2msg", data=msgdef_text(typename).encode())
            meta = {"offered_qos_profiles": _LATCHED_QOS} if topic == "/tf_static" else {}
            cid = self.writer.register_channel(topic=topic, message_encoding="cdr",
                                               schema_id=self.schemas[typename], metadata=meta)
            self.channels[topic] = cid
            self.sequence[cid] = 0
        return self.channels[topic]

    def add(self, topic: str, typename: str, msg: object, stamp_ns: int) -> None:
        self.add_raw(topic, typename, bytes(self.store.serialize_cdr(msg, typename)), stamp_ns)

    def add_raw(self, topic: str, typename: str, raw: bytes, stamp_ns: int) -> None:
        """Queue CDR bytes (with the encapsulation header) of a ``typename`` message."""
        cid = self.channel(topic, typename)
        self.pending.append((int(stamp_ns), len(self.pending), cid, raw))

    def finish(self, attachments: dict[str, bytes], metadata: dict[str, dict[str, str]],
               stamp_ns: int) -> None:
        self.pending.sort(key=lambda p: (p[0], p[1]))
        for stamp, _, cid, raw in self.pending:
            seq = self.sequence[cid] = self.sequence[cid] + 1
            self.writer.add_message(cid, log_time=stamp, data=raw, publish_time=stamp,
                                    sequence=seq)
        for name, data in attachments.items():
            self.writer.add_attachment(create_time=int(stamp_ns), log_time=int(stamp_ns),
                                       name=name, media_type="application/json", data=data)
        for name, values in metadata.items():
            self.writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})
        self.writer.finish()


def _write_mcap(path: str | Path, fill: callable, attachments: dict[str, bytes],
                metadata: dict[str, dict[str, str]], stamp_ns: int) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as stream:
        out = _McapOut(stream, summary_offsets=bool(attachments) and bool(metadata))
        fill(out)
        out.finish(attachments, metadata, stamp_ns)


# Fast CDR packing for the bulk topics (/scan, /sonar, /odom, /ground_truth): their layout
# is fixed once the frame names are known, so whole tracks are packed with numpy instead of
# building one rosbags message object per reading (3x faster writes). The bytes are those
# `typestore.serialize_cdr` produces (little-endian CDR); tests/io/test_log.py checks that.
_CDR_LE = b"\x00\x01\x00\x00"


def _cdr_string(text: str, pos: int) -> tuple[bytes, int]:
    """A CDR string at payload offset ``pos`` (4-aligned): (bytes incl. padding before, end)."""
    pad = b"\x00" * (-pos % 4)
    pos += len(pad)
    data = text.encode() + b"\x00"
    return pad + struct.pack("<I", len(data)) + data, pos + 4 + len(data)


def _stamp_bytes(stamps_ns: np.ndarray) -> np.ndarray:
    """(N, 8) uint8: builtin_interfaces/Time (int32 sec, uint32 nanosec) of each stamp."""
    sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    t = np.empty(len(sec), dtype=[("sec", "<i4"), ("nsec", "<u4")])
    t["sec"], t["nsec"] = sec, nsec
    return t.view(np.uint8).reshape(len(sec), 8)


def _rows(n: int, *parts: bytes | np.ndarray) -> list[bytes]:
    """Messages made of constant byte strings and per-message (n, k) uint8 blocks."""
    cols = [np.broadcast_to(np.frombuffer(p, np.uint8), (n, len(p))) if isinstance(p, bytes)
            else np.asarray(p, dtype=np.uint8).reshape(n, -1) for p in parts]
    table = np.ascontiguousarray(np.concatenate(cols, axis=1))
    return [row.tobytes() for row in table]


def _header_tail(frame: str) -> tuple[bytes, int]:
    """Bytes of a Header's frame_id after its stamp, and the payload offset after it."""
    return _cdr_string(frame, 8)


def _pack_odometry(track: PoseTrack) -> list[bytes]:
    n = len(track)
    frame, pos = _header_tail(track.frame_id)
    child, pos = _cdr_string(track.child_frame_id, pos)
    pad = b"\x00" * (-pos % 8)
    body = np.zeros((n, 85))  # pose (3 + 4), covariance 36, twist (3 + 3), covariance 36
    yaw = np.asarray(track.poses[:, 2], dtype=float)
    body[:, 0:2] = track.poses[:, :2]
    body[:, 5] = np.sin(yaw / 2.0)
    body[:, 6] = np.cos(yaw / 2.0)
    if track.velocities is not None:
        body[:, 43] = track.velocities[:, 0]
        body[:, 48] = track.velocities[:, 1]
    return _rows(n, _CDR_LE, _stamp_bytes(track.stamps_ns), frame + child + pad,
                 body.astype("<f8").view(np.uint8))


def _pack_scans(s: LaserScans) -> list[bytes]:
    n, n_beams = s.ranges.shape
    frame, pos = _header_tail(s.frame_id)
    pad = b"\x00" * (-pos % 4)
    angle_max = s.angle_min + (n_beams - 1) * s.angle_increment
    geometry = struct.pack("<7fI", s.angle_min, angle_max, s.angle_increment, 0.0, 0.0,
                           s.range_min, s.range_max, n_beams)
    ranges = np.ascontiguousarray(s.ranges, dtype="<f4").view(np.uint8)
    return _rows(n, _CDR_LE, _stamp_bytes(s.stamps_ns), frame + pad + geometry, ranges,
                 struct.pack("<I", 0))


def _pack_sonar(r: SonarReadings) -> list[bytes]:
    out: list[bytes] = [b""] * len(r)
    stamps = _stamp_bytes(r.stamps_ns)
    ranges = np.asarray(r.ranges, dtype="<f4").reshape(-1, 1)
    sensor = np.asarray(r.sensor)
    for i in np.unique(sensor):
        pick = np.flatnonzero(sensor == i)
        frame, pos = _header_tail(f"sonar_{int(i)}")
        pad = b"\x00" * (-(pos + 1) % 4)
        cone = struct.pack("<3f", r.field_of_view, r.min_range, r.max_range)
        rows = _rows(len(pick), _CDR_LE, stamps[pick], frame + b"\x00" + pad + cone,
                     ranges[pick].view(np.uint8))  # radiation_type 0 = ULTRASOUND
        for k, row in zip(pick, rows, strict=True):
            out[k] = row
    return out


def _add_track(out: _McapOut, topic: str, track: PoseTrack) -> None:
    for stamp, raw in zip(track.stamps_ns, _pack_odometry(track), strict=True):
        out.add_raw(topic, ODOMETRY, raw, int(stamp))


def _transform(stamp: int, parent: str, child: str, mount: np.ndarray) -> object:
    tf = new("geometry_msgs/msg/Transform",
             translation=new("geometry_msgs/msg/Vector3", x=float(mount[0]), y=float(mount[1])),
             rotation=_quat(float(mount[2])))
    return new("geometry_msgs/msg/TransformStamped", header=_header(stamp, parent),
               child_frame_id=child, transform=tf)


def write_log(path: str | Path, log: Log,
              metadata: dict[str, dict[str, str]] | None = None) -> None:
    """Write ``log`` as an MCAP ROS 2 log (CONTRACT "Logs"), atomically.

    Topics ``/scan``, ``/sonar`` (one Range per reading, frame ``sonar_<i>``), ``/odom``,
    ``/ground_truth``, ``/tf_static`` (``base_link`` -> laser and sonar frames from the
    mounts); attachment ``map.json``; MCAP metadata from ``log.metadata`` and ``metadata``.
    """
    start = log.start_ns

    def fill(out: _McapOut) -> None:
        transforms = []
        if log.scans is not None:
            transforms.append(_transform(start, "base_link", log.scans.frame_id,
                                         log.scans.mount))
        if log.sonar is not None:
            for i, mount in enumerate(np.asarray(log.sonar.mounts).reshape(-1, 3)):
                transforms.append(_transform(start, "base_link", f"sonar_{i}", mount))
        if transforms:
            out.add("/tf_static", TF_MESSAGE, new(TF_MESSAGE, transforms=transforms), start)
        if log.scans is not None:
            for stamp, raw in zip(log.scans.stamps_ns, _pack_scans(log.scans), strict=True):
                out.add_raw("/scan", LASER_SCAN, raw, int(stamp))
        if log.sonar is not None:
            for stamp, raw in zip(log.sonar.stamps_ns, _pack_sonar(log.sonar), strict=True):
                out.add_raw("/sonar", RANGE, raw, int(stamp))
        _add_track(out, "/odom", log.odom)
        if log.ground_truth is not None:
            _add_track(out, "/ground_truth", log.ground_truth)

    attachments = {} if log.line_map is None else {MAP_ATTACHMENT: log.line_map.to_json().encode()}
    meta = {**log.metadata, **(metadata or {})}
    _write_mcap(path, fill, attachments, meta, start)


# --------------------------------------------------------------------------- reading


class _Bag:
    """One opened log: its topics and a way to iterate and decode its messages."""

    kind = ""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[str, str] = {}  # topic -> message type
        self.counts: dict[str, int] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.attachments: list[tuple[str, int]] = []
        self.metadata_names: list[str] = []

    def read_raw(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """Yield (topic, log time [ns], CDR bytes) of ``topics``."""
        raise NotImplementedError

    def decode(self, raw: bytes, topic: str) -> object:
        """The message of ``topic`` that ``raw`` encodes."""
        raise NotImplementedError

    def read(self, topics: set[str]) -> Iterator[tuple[str, int, object]]:
        """Yield (topic, log time [ns], decoded message) of ``topics``."""
        for topic, log_time, raw in self.read_raw(topics):
            yield topic, log_time, self.decode(raw, topic)

    def attachment(self, name: str) -> bytes | None:
        return None

    def metadata(self) -> dict[str, dict[str, str]]:
        return {}

    def close(self) -> None:
        pass

    def __enter__(self) -> _Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _McapFile:
    """One MCAP file: indexed access through its summary, or a sequential scan without one."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.stream = open(path, "rb")  # noqa: SIM115 - closed by close()
        except OSError as exc:
            raise FuzzysegError(f"{path}: cannot open ({exc.strerror})") from None
        size = path.stat().st_size
        head = self.stream.read(len(MAGIC))
        if head != MAGIC:
            self.stream.close()
            hint = ("; ROS 1 bags are not supported: convert it with `rosbags-convert`"
                    if path.suffix == ".bag" else "")
            raise FuzzysegError(f"{path}: not an MCAP file (bad magic){hint}")
        self.stream.seek(max(0, size - len(MAGIC)))
        complete = size > 2 * len(MAGIC) and self.stream.read(len(MAGIC)) == MAGIC
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = defaultdict(int)
        self.start_ns = self.end_ns = 0
        self.attachments: list[tuple[str, int]] = []
        self.metadata_names: list[str] = []
        self.summary = None
        self.reader = None
        if complete:
            self.stream.seek(0)
            self.reader = make_reader(self.stream)
            try:
                self.summary = self.reader.get_summary()
            except (McapError, ValueError, EOFError):
                self.summary = None
        if self.summary is not None and (self.summary.chunk_indexes
                                         or (self.summary.statistics is not None
                                             and self.summary.statistics.message_count == 0)):
            self._from_summary()
        else:
            self._scan(size)

    def _from_summary(self) -> None:
        s = self.summary
        self.schemas = dict(s.schemas)
        self.channels = dict(s.channels)
        self.attachments = [(a.name, a.data_size) for a in s.attachment_indexes]
        self.metadata_names = [m.name for m in s.metadata_indexes]
        self.messages = None
        if s.statistics is not None:
            self.counts.update(s.statistics.channel_message_counts)
            self.start_ns = s.statistics.message_start_time
            self.end_ns = s.statistics.message_end_time
        else:
            times = [(c.message_start_time, c.message_end_time) for c in s.chunk_indexes]
            self.start_ns = min(t[0] for t in times)
            self.end_ns = max(t[1] for t in times)
            for _, channel, _ in self.reader.iter_messages():
                self.counts[channel.id] += 1

    def _scan(self, size: int) -> None:
        """Read every record in file order; a file that ends early is truncated."""
        self.messages: list[Message] = []
        self.attachment_data: dict[str, bytes] = {}
        self.metadata_records: dict[str, dict[str, str]] = {}
        self.stream.seek(0)
        footer = False
        try:
            for rec in StreamReader(self.stream).records:
                if isinstance(rec, Schema):
                    self.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    self.channels[rec.id] = rec
                elif isinstance(rec, Message):
                    self.messages.append(rec)
                elif isinstance(rec, Attachment):
                    self.attachment_data[rec.name] = rec.data
                    self.attachments.append((rec.name, len(rec.data)))
                elif isinstance(rec, Metadata):
                    self.metadata_records[rec.name] = dict(rec.metadata)
                    self.metadata_names.append(rec.name)
                elif isinstance(rec, Footer):
                    footer = True
        except Exception:  # noqa: BLE001 - struct.error, EOFError, McapError, zstd...
            raise FuzzysegError(
                f"{self.path}: truncated MCAP file (it ends inside a record after {size} bytes, "
                "with no footer or summary); salvage the intact part with `pymcap-cli recover`"
            ) from None
        if not footer:
            raise FuzzysegError(
                f"{self.path}: truncated MCAP file (no footer after {size} bytes); salvage "
                "the intact part with `pymcap-cli recover`")
        for m in self.messages:
            self.counts[m.channel_id] += 1
        if self.messages:
            self.start_ns = min(m.log_time for m in self.messages)
            self.end_ns = max(m.log_time for m in self.messages)

    def iter_raw(self, channel_ids: set[int]) -> Iterator[tuple[int, int, bytes]]:
        if self.messages is not None:
            for m in self.messages:
                if m.channel_id in channel_ids:
                    yield m.channel_id, m.log_time, m.data
            return
        topics = [self.channels[c].topic for c in channel_ids]
        try:
            for _, channel, m in self.reader.iter_messages(topics=topics, log_time_order=False):
                yield channel.id, m.log_time, m.data
        except (McapError, ValueError, EOFError) as exc:
            raise FuzzysegError(f"{self.path}: damaged MCAP file ({exc})") from None

    def attachment(self, name: str) -> bytes | None:
        if self.messages is not None:
            return self.attachment_data.get(name)
        if name not in (a[0] for a in self.attachments):
            return None
        for a in self.reader.iter_attachments():
            if a.name == name:
                return a.data
        return None

    def metadata(self) -> dict[str, dict[str, str]]:
        if self.messages is not None:
            return dict(self.metadata_records)
        return {m.name: dict(m.metadata) for m in self.reader.iter_metadata()}

    def close(self) -> None:
        self.stream.close()


class _McapBag(_Bag):
    """One MCAP file, or the MCAP files of a rosbag2 folder, decoded with their schemas."""

    def __init__(self, path: Path, files: list[Path], kind: str = "mcap") -> None:
        super().__init__(path)
        self.kind = kind
        self.files: list[_McapFile] = []
        try:
            for f in files:
                self.files.append(_McapFile(f))
        except BaseException:
            self.close()
            raise
        definitions: dict[str, str] = {}
        self.encodings: dict[str, str] = {}
        starts, ends = [], []
        for f in self.files:
            for cid, ch in f.channels.items():
                schema = f.schemas.get(ch.schema_id)
                typename = schema.name if schema is not None else ""
                if schema is not None and schema.encoding == "ros2msg":
                    definitions.setdefault(typename, schema.data.decode("utf-8", "replace"))
                elif typename:
                    definitions.setdefault(typename, "")
                self.topics.setdefault(ch.topic, typename)
                self.encodings.setdefault(ch.topic, ch.message_encoding)
                self.counts[ch.topic] = self.counts.get(ch.topic, 0) + f.counts.get(cid, 0)
            if any(f.counts.values()):
                starts.append(f.start_ns)
                ends.append(f.end_ns)
            self.attachments += f.attachments
            self.metadata_names += f.metadata_names
        self.start_ns = min(starts, default=0)
        self.end_ns = max(ends, default=0)
        self.store, self.undecodable = typestore_from_definitions(
            {k: v for k, v in definitions.items() if k})

    def read_raw(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        for topic in topics:
            typename = self.topics[topic]
            if self.encodings[topic] != "cdr":
                raise FuzzysegError(f"{self.path}: topic {topic} is encoded as "
                                    f"{self.encodings[topic]!r}, not ROS 2 CDR")
            if typename in self.undecodable or not typename:
                raise FuzzysegError(f"{self.path}: topic {topic} has type {typename!r}, which "
                                    "has no usable definition in the file")
        for f in self.files:
            ids = {cid for cid, ch in f.channels.items() if ch.topic in topics}
            for cid, log_time, raw in f.iter_raw(ids):
                yield f.channels[cid].topic, log_time, raw

    def decode(self, raw: bytes, topic: str) -> object:
        typename = self.topics[topic]
        try:
            return self.store.deserialize_cdr(raw, typename)
        except Exception as exc:  # noqa: BLE001 - rosbags SerdeError and friends
            raise FuzzysegError(
                f"{self.path}: cannot decode a {typename} on {topic} ({exc})") from None

    def attachment(self, name: str) -> bytes | None:
        for f in self.files:
            data = f.attachment(name)
            if data is not None:
                return data
        return None

    def metadata(self) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        for f in self.files:
            out.update(f.metadata())
        return out

    def close(self) -> None:
        for f in self.files:
            f.close()


class _RosbagsBag(_Bag):
    """A rosbag2 sqlite3 bag (folder or ``.db3``), read with ``rosbags``."""

    kind = "rosbag2 (sqlite3)"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        from rosbags.highlevel import AnyReader

        try:
            self.reader = AnyReader([path], default_typestore=typestore())
            self.reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds
            raise FuzzysegError(f"{path}: cannot read ROS 2 bag ({exc})") from None
        for name, info in self.reader.topics.items():
            self.topics[name] = info.msgtype
            self.counts[name] = info.msgcount
        if self.reader.message_count:
            self.start_ns = self.reader.start_time
            self.end_ns = self.reader.end_time - 1  # rosbags: end time is one past the last
        self.store = self.reader.typestore

    def read_raw(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        conns = [c for c in self.reader.connections if c.topic in topics]
        try:
            for conn, log_time, raw in self.reader.messages(connections=conns):
                yield conn.topic, log_time, raw
        except Exception as exc:  # noqa: BLE001
            raise FuzzysegError(f"{self.path}: cannot read ROS 2 bag ({exc})") from None

    def decode(self, raw: bytes, topic: str) -> object:
        try:
            return self.reader.deserialize(raw, self.topics[topic])
        except Exception as exc:  # noqa: BLE001
            raise FuzzysegError(
                f"{self.path}: cannot decode a {self.topics[topic]} on {topic} ({exc})") from None

    def close(self) -> None:
        self.reader.close()


def _bag_folder_files(path: Path) -> tuple[str, list[Path], str]:
    from ruamel.yaml import YAML

    try:
        meta = YAML(typ="safe").load((path / "metadata.yaml").read_text(encoding="utf-8"))
        info = meta["rosbag2_bagfile_information"]
        storage = str(info.get("storage_identifier", ""))
        files = [path / f for f in info.get("relative_file_paths", [])]
        compression = str(info.get("compression_mode", "") or "")
    except Exception as exc:  # noqa: BLE001 - YAML and key errors
        raise FuzzysegError(f"{path}: metadata.yaml is not a rosbag2 description ({exc})") from None
    return storage, files, compression


def _open(path: str | Path) -> _Bag:
    path = Path(path)
    if not path.exists():
        raise FuzzysegError(f"{path}: no such file or folder")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise FuzzysegError(f"{path}: a folder, but not a ROS 2 bag (no metadata.yaml)")
        storage, files, compression = _bag_folder_files(path)
        if storage == "mcap" and not compression and files:
            missing = [f for f in files if not f.is_file()]
            if missing:
                raise FuzzysegError(f"{path}: bag file {missing[0].name} is missing")
            return _McapBag(path, files, kind="rosbag2 (mcap)")
        return _RosbagsBag(path)
    if path.suffix == ".db3":
        return _RosbagsBag(path)
    return _McapBag(path, [path])


def _topic_list(bag: _Bag) -> str:
    return ", ".join(f"{t} ({bag.topics[t].rsplit('/', 1)[-1]})" for t in sorted(bag.topics))


def _check_type(bag: _Bag, topic: str, allowed: tuple[str, ...]) -> None:
    if bag.topics[topic] not in allowed:
        raise FuzzysegError(f"{bag.path}: topic {topic} has type {bag.topics[topic]}, "
                            f"expected {' or '.join(allowed)}")


def _pose_of(msg: object, typename: str) -> tuple[object, object | None, str]:
    """(geometry_msgs/Pose, Twist or None, child frame) of a pose-like message."""
    if typename == ODOMETRY:
        return msg.pose.pose, msg.twist.twist, _frame(msg.child_frame_id)
    if typename == POSE_COV_STAMPED:
        return msg.pose.pose, None, ""
    return msg.pose, None, ""


class _TrackBuilder:
    def __init__(self, typename: str) -> None:
        self.typename = typename
        self.stamps: list[int] = []
        self.rows: list[tuple[float, float, float, float, float]] = []
        self.frame_id = ""
        self.child = ""

    def add(self, msg: object, log_time: int) -> None:
        pose, twist, child = _pose_of(msg, self.typename)
        if not self.stamps:
            self.frame_id = _frame(msg.header.frame_id)
            self.child = child
        self.stamps.append(_stamp_ns(msg.header) or log_time)
        v = (twist.linear.x, twist.angular.z) if twist is not None else (0.0, 0.0)
        self.rows.append((pose.position.x, pose.position.y, _yaw(pose.orientation), *v))

    def track(self, frame_id: str, child: str) -> PoseTrack:
        stamps = np.asarray(self.stamps, dtype=np.int64)
        rows = np.asarray(self.rows, dtype=float).reshape(-1, 5)
        order = np.argsort(stamps, kind="stable")
        stamps, rows = stamps[order], rows[order]
        vel = rows[:, 3:5] if self.typename == ODOMETRY and np.any(rows[:, 3:5]) else None
        return PoseTrack(stamps, rows[:, :3].copy(), self.frame_id or frame_id,
                         self.child or child, None if vel is None else vel.copy())


def _missing_topic(bag: _Bag, what: str, topic: str, option: str) -> FuzzysegError:
    return FuzzysegError(f"{bag.path}: no {what} topic {topic!r}; the log has: {_topic_list(bag)}"
                         f" (choose another with {option})")


def read_log(path: str | Path, *, scan_topic: str | None = "/scan",
             sonar_topic: str | None = "/sonar", odom_topic: str = "/odom",
             ground_truth_topic: str | None = "/ground_truth",
             base_frame: str = "base_link") -> Log:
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
    base_frame = _frame(base_frame)
    with _open(path) as bag:
        wanted: set[str] = set()
        if scan_topic:
            if scan_topic not in bag.topics:
                raise _missing_topic(bag, "laser scan", scan_topic, "--scan-topic")
            _check_type(bag, scan_topic, (LASER_SCAN,))
            wanted.add(scan_topic)
        use_sonar = bool(sonar_topic) and sonar_topic in bag.topics
        if use_sonar:
            _check_type(bag, sonar_topic, (RANGE,))
            wanted.add(sonar_topic)
        odom_from_tf = odom_topic not in bag.topics
        if odom_from_tf:
            if "/tf" not in bag.topics:
                raise FuzzysegError(
                    f"{bag.path}: no odometry: no topic {odom_topic!r} and no /tf; the log "
                    f"has: {_topic_list(bag)} (choose another with --odom-topic)")
            wanted.add("/tf")
        else:
            _check_type(bag, odom_topic, POSE_TYPES)
            wanted.add(odom_topic)
        use_gt = bool(ground_truth_topic) and ground_truth_topic in bag.topics
        if use_gt:
            _check_type(bag, ground_truth_topic, POSE_TYPES)
            wanted.add(ground_truth_topic)
        if "/tf_static" in bag.topics and bag.topics["/tf_static"] == TF_MESSAGE:
            wanted.add("/tf_static")

        bulk_topics = {t for t in (scan_topic, sonar_topic, odom_topic, ground_truth_topic)
                       if t in wanted and bag.topics[t] in (LASER_SCAN, RANGE, ODOMETRY)}
        bulk: dict[str, tuple[list[int], list[bytes]]] = {t: ([], []) for t in bulk_topics}
        others: dict[str, list[tuple[int, object]]] = defaultdict(list)
        static_edges: list[tuple[str, str, np.ndarray]] = []
        tf_odom: list[tuple[int, str, np.ndarray]] = []

        for topic, log_time, raw in bag.read_raw(wanted):
            if topic in bulk:
                bulk[topic][0].append(log_time)
                bulk[topic][1].append(raw)
                continue
            msg = bag.decode(raw, topic)
            if topic == "/tf_static":
                for t in msg.transforms:
                    static_edges.append((_frame(t.header.frame_id), _frame(t.child_frame_id),
                                         _matrix(t.transform.translation, t.transform.rotation)))
            elif topic == "/tf":
                for t in msg.transforms:
                    if _frame(t.header.frame_id) == "odom":
                        tf_odom.append((_stamp_ns(t.header) or log_time, _frame(t.child_frame_id),
                                        _matrix(t.transform.translation, t.transform.rotation)))
            else:
                others[topic].append((log_time, msg))

        tree = _tree_from(static_edges, base_frame)

        def mount(frame: str) -> np.ndarray:
            return _planar(tree[frame]) if frame in tree else np.zeros(3)

        scans = None
        if scan_topic:
            times, raws = bulk[scan_topic]
            if not raws:
                raise FuzzysegError(f"{bag.path}: topic {scan_topic} has no messages")
            scans = _decode_scans(bag, scan_topic, times, raws)
            scans.mount = mount(scans.frame_id)
            if scans.frame_id in tree and tree[scans.frame_id][2, 2] < 0:
                _turn_upright(scans)
        sonar = None
        if use_sonar and bulk[sonar_topic][1]:
            sonar = _decode_sonar(bag, sonar_topic, *bulk[sonar_topic], tree, mount)
        if odom_from_tf:
            odom_track = _odom_from_tf(bag, tf_odom, tree, base_frame)
        else:
            odom_track = _decode_track(bag, odom_topic, bulk, others, "odom", base_frame)
        if len(odom_track) == 0:
            raise FuzzysegError(f"{bag.path}: the odometry has no messages")
        ground_truth = None
        if use_gt:
            ground_truth = _decode_track(bag, ground_truth_topic, bulk, others, "map", base_frame)
            ground_truth = ground_truth if len(ground_truth) else None
        line_map = None
        data = bag.attachment(MAP_ATTACHMENT)
        if data is not None:
            line_map = line_map_from_json(data.decode("utf-8", "replace"),
                                          f"{bag.path}: attachment {MAP_ATTACHMENT}")
        return Log(odom=odom_track, scans=scans, sonar=sonar, ground_truth=ground_truth,
                   line_map=line_map, metadata=bag.metadata())


# Bulk decoding: the messages of a bulk topic usually share one byte layout (same frame
# names, same beam count), so the whole topic is decoded as one numpy table; anything else
# (big-endian CDR, varying layouts, other type versions) goes through rosbags one by one.
def _table(raws: list[bytes]) -> np.ndarray | None:
    """(N, L) uint8 when all messages are little-endian CDR of one length L."""
    size = len(raws[0])
    if any(len(r) != size for r in raws):
        return None
    table = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), size)
    if not (np.all(table[:, 0] == 0) and np.all(table[:, 1] == 1)):
        return None
    return table


def _table_stamps(table: np.ndarray, log_times: list[int]) -> np.ndarray:
    """Header stamps [ns] of a table (log time where a stamp is zero)."""
    t = np.ascontiguousarray(table[:, 4:12]).view([("sec", "<i4"), ("nsec", "<u4")]).reshape(-1)
    stamps = t["sec"].astype(np.int64) * 1_000_000_000 + t["nsec"].astype(np.int64)
    return np.where(stamps == 0, np.asarray(log_times, dtype=np.int64), stamps)


def _same(table: np.ndarray, lo: int, hi: int) -> bool:
    return bool(np.all(table[:, lo:hi] == table[0, lo:hi]))


def _decode_scans(bag: _Bag, topic: str, times: list[int], raws: list[bytes]) -> LaserScans:
    first = bag.decode(raws[0], topic)
    n_beams = len(first.ranges)
    geom = (float(first.angle_min), float(first.angle_increment), float(first.range_min),
            float(first.range_max), _frame(first.header.frame_id), n_beams)
    table = _table(raws)
    if table is not None:
        _, pos = _header_tail(first.header.frame_id)
        start = 4 + pos + (-pos % 4) + 32  # after 7 float32 and the beam count
        count = np.ascontiguousarray(table[:, start - 4:start]).view("<u4").reshape(-1)
        if _same(table, 12, 4 + pos) and np.all(count == n_beams):
            ranges = np.ascontiguousarray(table[:, start:start + 4 * n_beams]).view("<f4")
            return _laser_scans(bag.path, _table_stamps(table, times), ranges, geom)
    msgs = [bag.decode(r, topic) for r in raws]
    stamps = [_stamp_ns(m.header) or t for m, t in zip(msgs, times, strict=True)]
    return _laser_scans(bag.path, stamps, [m.ranges for m in msgs], geom)


def _decode_sonar(bag: _Bag, topic: str, times: list[int], raws: list[bytes],
                  tree: dict[str, np.ndarray], mount: callable) -> SonarReadings:
    first = bag.decode(raws[0], topic)
    geom = (float(first.field_of_view), float(first.min_range), float(first.max_range))
    n = len(raws)
    lengths = np.fromiter(map(len, raws), dtype=np.int64, count=n)
    stamps = np.zeros(n, dtype=np.int64)
    frames = np.empty(n, dtype=object)
    ranges = np.zeros(n)
    fast = True
    for size in np.unique(lengths):
        pick = np.flatnonzero(lengths == size)
        table = _table([raws[i] for i in pick])
        if table is None or not _same(table, 12, 16):
            fast = False
            break
        name_len = int(np.ascontiguousarray(table[0, 12:16]).view("<u4")[0])  # with the NUL
        pos = 8 + 4 + name_len + 1  # payload offset after radiation_type
        pos += -pos % 4
        if size != 4 + pos + 16:  # fov, min, max, range (a Range with more fields: slow path)
            fast = False
            break
        stamps[pick] = _table_stamps(table, [times[i] for i in pick])
        names, inverse = np.unique(table[:, 16:16 + name_len - 1], axis=0, return_inverse=True)
        text = np.array([_frame(bytes(row).decode("utf-8", "replace")) for row in names],
                        dtype=object)
        frames[pick] = text[inverse.reshape(-1)]
        ranges[pick] = np.ascontiguousarray(table[:, 4 + pos + 12:4 + pos + 16]).view("<f4")[:, 0]
    if not fast:
        msgs = [bag.decode(r, topic) for r in raws]
        stamps = np.array([_stamp_ns(m.header) or t for m, t in zip(msgs, times, strict=True)],
                          dtype=np.int64)
        frames = np.array([_frame(m.header.frame_id) for m in msgs], dtype=object)
        ranges = np.array([m.range for m in msgs], dtype=float)
    return _sonar_readings(stamps, list(frames), ranges, geom, tree, mount)


def _decode_track(bag: _Bag, topic: str, bulk: dict[str, tuple[list[int], list[bytes]]],
                  others: dict[str, list[tuple[int, object]]], frame_id: str,
                  child: str) -> PoseTrack:
    """A pose track from Odometry (bulk) or PoseStamped / PoseWithCovarianceStamped."""
    typename = bag.topics[topic]
    if topic in bulk:
        times, raws = bulk[topic]
        if not raws:
            return PoseTrack(np.zeros(0, np.int64), np.zeros((0, 3)), frame_id, child)
        first = bag.decode(raws[0], topic)
        table = _table(raws)
        if table is not None:
            _, pos = _header_tail(first.header.frame_id)
            _, pos = _cdr_string(first.child_frame_id, pos)
            pos += -pos % 8
            if table.shape[1] == 4 + pos + 85 * 8 and _same(table, 12, 4 + pos):
                body = np.ascontiguousarray(table[:, 4 + pos:]).view("<f8")
                qx, qy, qz, qw = body[:, 3], body[:, 4], body[:, 5], body[:, 6]
                yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
                builder = _TrackBuilder(typename)
                builder.frame_id = _frame(first.header.frame_id)
                builder.child = _frame(first.child_frame_id)
                builder.stamps = _table_stamps(table, times)
                builder.rows = np.column_stack([body[:, 0], body[:, 1], yaw, body[:, 43],
                                                body[:, 48]])
                return builder.track(frame_id, child)
        msgs = [(t, bag.decode(r, topic)) for t, r in zip(times, raws, strict=True)]
    else:
        msgs = others.get(topic, [])
    builder = _TrackBuilder(typename)
    for log_time, msg in msgs:
        builder.add(msg, log_time)
    return builder.track(frame_id, child)


def _laser_scans(path: Path, stamps: list[int], ranges: list[np.ndarray],
                 geom: tuple) -> LaserScans:
    angle_min, increment, range_min, range_max, frame, n_beams = geom
    lengths = {len(r) for r in ranges}
    if len(lengths) == 1:
        table = np.asarray(ranges, dtype=np.float32).reshape(len(ranges), n_beams)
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
    return SonarReadings(stamps_arr[order], sensor[order],
                         np.asarray(ranges, dtype=float)[order], mounts, fov, min_range, max_range)


def _odom_from_tf(bag: _Bag, tf_odom: list[tuple[int, str, np.ndarray]],
                  tree: dict[str, np.ndarray], base_frame: str) -> PoseTrack:
    children = {c for _, c, _ in tf_odom}
    if base_frame in children:
        child, to_base = base_frame, np.eye(4)
    else:
        linked = sorted(c for c in children if c in tree)
        if not linked:
            raise FuzzysegError(
                f"{bag.path}: no odometry: no odometry topic and /tf has no odom -> "
                f"{base_frame} transform (choose the topic with --odom-topic, the frame with "
                "--base-frame)")
        child = linked[0]
        to_base = tree[child]  # base -> child ... we need child -> base below
        to_base = _inverse(to_base)
    rows = [(t, _planar(m @ to_base)) for t, c, m in tf_odom if c == child]
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    poses = np.array([r[1] for r in rows], dtype=float).reshape(-1, 3)
    order = np.argsort(stamps, kind="stable")
    return PoseTrack(stamps[order], poses[order], "odom", base_frame)


# --------------------------------------------------------------------------- segments


def _segment_array(stamp: int, segs: FuzzySegments) -> object:
    items = []
    for i in range(len(segs)):
        items.append(new(
            FUZZY_SEGMENT, rho=float(segs.rho[i]), theta=float(segs.theta[i]),
            t_rho=np.asarray(segs.t_rho[i], dtype=np.float64),
            t_theta=np.asarray(segs.t_theta[i], dtype=np.float64),
            start=new("geometry_msgs/msg/Point", x=float(segs.start[i, 0]),
                      y=float(segs.start[i, 1])),
            end=new("geometry_msgs/msg/Point", x=float(segs.end[i, 0]), y=float(segs.end[i, 1])),
            k=int(segs.k[i])))
    return new(FUZZY_SEGMENT_ARRAY, header=_header(stamp, "base_link"), segments=items)


def _markers(stamp: int, parts: dict[str, FuzzySegments]) -> object:
    header = _header(stamp, "base_link")
    markers = [new("visualization_msgs/msg/Marker", header=header, action=3)]  # DELETEALL
    for name, segs in parts.items():
        if segs is None or len(segs) == 0:
            continue
        points = []
        for i in range(len(segs)):
            for p in (segs.start[i], segs.end[i]):
                points.append(new("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1])))
        r, g, b, a = MARKER_COLOURS[name]
        markers.append(new(
            "visualization_msgs/msg/Marker", header=header, ns=f"fuzzy_segments/{name}", id=0,
            type=5, action=0, pose=_pose(0.0, 0.0, 0.0),  # LINE_LIST, ADD
            scale=new("geometry_msgs/msg/Vector3", x=MARKER_WIDTH),
            color=new("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a), points=points))
    return new(MARKER_ARRAY, markers=markers)


def write_segments(path: str | Path, stamps_ns: np.ndarray, laser: list[FuzzySegments],
                   sonar: list[FuzzySegments], metadata: dict[str, dict[str, str]] | None = None,
                   ) -> None:
    """Write fuzzy segments (in ``base_link`` at each stamp) as MCAP, atomically.

    ``laser[i]`` and ``sonar[i]`` are the extractions at ``stamps_ns[i]``; a list may be
    empty (that sensor gives no topic). Topics ``/fuzzy_segments/laser``, ``/sonar`` and
    ``/fuzzy_segments/markers`` (LINE_LIST per sensor after a DELETEALL).
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    for name, parts in (("laser", laser), ("sonar", sonar)):
        if len(parts) not in (0, len(stamps)):
            raise ValueError(
                f"write_segments: {len(parts)} {name} entries for {len(stamps)} stamps")

    def fill(out: _McapOut) -> None:
        for i, stamp in enumerate(stamps):
            parts = {}
            for name, lst in (("laser", laser), ("sonar", sonar)):
                if lst:
                    segs = lst[i] if lst[i] is not None else FuzzySegments.empty()
                    out.add(SEGMENT_TOPICS[name], FUZZY_SEGMENT_ARRAY,
                            _segment_array(int(stamp), segs), int(stamp))
                    parts[name] = segs
            out.add(MARKER_TOPIC, MARKER_ARRAY, _markers(int(stamp), parts), int(stamp))

    start = int(stamps[0]) if len(stamps) else 0
    _write_mcap(path, fill, {}, dict(metadata or {}), start)


def _segments_of(msg: object, source: int, stamp: int) -> FuzzySegments:
    segs = msg.segments
    n = len(segs)
    if n == 0:
        return FuzzySegments.empty()
    return FuzzySegments(
        rho=np.array([s.rho for s in segs], dtype=float),
        theta=np.array([s.theta for s in segs], dtype=float),
        t_rho=np.array([s.t_rho for s in segs], dtype=float).reshape(n, 4),
        t_theta=np.array([s.t_theta for s in segs], dtype=float).reshape(n, 4),
        start=np.array([(s.start.x, s.start.y) for s in segs], dtype=float),
        end=np.array([(s.end.x, s.end.y) for s in segs], dtype=float),
        k=np.array([s.k for s in segs], dtype=np.int64),
        source=np.full(n, source, dtype=np.int8),
        oldest_ns=np.full(n, stamp, dtype=np.int64))


def read_segments(path: str | Path) -> tuple[np.ndarray, list[FuzzySegments], list[FuzzySegments]]:
    """Read a fuzzy segments MCAP: (stamps [ns], laser list, sonar list), aligned by stamp.

    A sensor without a topic gives an empty list. ``oldest_ns`` is not stored in the file
    and comes back as the extraction stamp; ``source`` is set from the topic.
    """
    with _open(path) as bag:
        present = {n: t for n, t in SEGMENT_TOPICS.items() if t in bag.topics}
        if not present:
            raise FuzzysegError(f"{bag.path}: not a fuzzy segments file (no "
                                f"{' or '.join(SEGMENT_TOPICS.values())}); it has: "
                                f"{_topic_list(bag)}")
        for t in present.values():
            _check_type(bag, t, (FUZZY_SEGMENT_ARRAY,))
        got: dict[str, list[tuple[int, FuzzySegments]]] = {n: [] for n in present}
        topic_name = {t: n for n, t in present.items()}
        for topic, log_time, msg in bag.read(set(present.values())):
            name = topic_name[topic]
            stamp = _stamp_ns(msg.header) or log_time
            got[name].append((stamp, _segments_of(msg, Sensor[name.upper()], stamp)))
    for lst in got.values():
        lst.sort(key=lambda p: p[0])
    stamps = np.array(sorted({s for lst in got.values() for s, _ in lst}), dtype=np.int64)
    out: dict[str, list[FuzzySegments]] = {"laser": [], "sonar": []}
    for name, lst in got.items():
        if len(lst) == len(stamps):
            out[name] = [segs for _, segs in lst]
        else:
            by_stamp = dict(lst)
            out[name] = [by_stamp.get(int(s), FuzzySegments.empty()) for s in stamps]
    return stamps, out["laser"], out["sonar"]


# --------------------------------------------------------------------------- results


def _heading_width(box_theta: np.ndarray) -> float:
    lo, hi = float(box_theta[0]), float(box_theta[1])
    width = hi - lo
    if width < 0:
        width += 2 * math.pi
    return width


def _covariance(est: Estimates, i: int) -> np.ndarray:
    """6x6 row-major covariance: (half-width / 2)^2 on x, y, yaw; any heading -> large."""
    cov = np.zeros(36)
    cov[0] = ((est.box_x[i, 1] - est.box_x[i, 0]) / 4.0) ** 2
    cov[7] = ((est.box_y[i, 1] - est.box_y[i, 0]) / 4.0) ** 2
    width = _heading_width(est.box_theta[i])
    cov[35] = ANY_HEADING_VARIANCE if width >= 2 * math.pi - 1e-9 else (width / 4.0) ** 2
    return cov


def write_results(path: str | Path, run: LocalizationRun, metadata: dict[str, str]) -> None:
    """Write a localization run as MCAP (CONTRACT "Localization results"), atomically.

    ``/estimate`` and ``/localization`` one per cycle (frame ``map``), ``/belief`` from
    ``run.beliefs`` (heights x 100 as int8), ``/ground_truth`` when present, attachment
    ``map.json``, metadata ``fuzzyseg.run`` = ``run.run_info`` updated with ``metadata``.
    """
    est = run.estimates

    def fill(out: _McapOut) -> None:
        for i in range(len(est)):
            stamp = int(est.stamps_ns[i])
            header = _header(stamp, "map")
            x, y, theta = (float(v) for v in est.poses[i])
            pose = new("geometry_msgs/msg/PoseWithCovariance", pose=_pose(x, y, theta),
                       covariance=_covariance(est, i))
            out.add("/estimate", POSE_COV_STAMPED, new(POSE_COV_STAMPED, header=header,
                                                       pose=pose), stamp)
            state = new(LOCALIZATION_STATE, header=header, x=x, y=y, theta=theta,
                        reliability=float(est.reliability[i]), converged=bool(est.converged[i]),
                        box_x=np.asarray(est.box_x[i], dtype=np.float64),
                        box_y=np.asarray(est.box_y[i], dtype=np.float64),
                        box_theta=np.asarray(est.box_theta[i], dtype=np.float64))
            out.add("/localization", LOCALIZATION_STATE, state, stamp)
        for b in run.beliefs:
            rows, cols = b.heights.shape
            data = np.clip(np.rint(np.nan_to_num(b.heights) * 100.0), 0, 100).astype(np.int8)
            info = new("nav_msgs/msg/MapMetaData", map_load_time=_time(b.stamp_ns),
                       resolution=float(b.resolution), width=cols, height=rows,
                       origin=_pose(b.origin[0], b.origin[1], 0.0))
            grid = new(OCCUPANCY_GRID, header=_header(b.stamp_ns, "map"), info=info,
                       data=data.reshape(-1))
            out.add("/belief", OCCUPANCY_GRID, grid, int(b.stamp_ns))
        if run.ground_truth is not None:
            _add_track(out, "/ground_truth", run.ground_truth)

    attachments = {} if run.line_map is None else {MAP_ATTACHMENT: run.line_map.to_json().encode()}
    info = {**{str(k): str(v) for k, v in run.run_info.items()},
            **{str(k): str(v) for k, v in metadata.items()}}
    start = int(est.stamps_ns[0]) if len(est) else 0
    _write_mcap(path, fill, attachments, {RUN_METADATA: info}, start)


def read_results(path: str | Path) -> LocalizationRun:
    """Read a localization results MCAP back (name = file stem without ``.localized``)."""
    path = Path(path)
    with _open(path) as bag:
        if "/localization" not in bag.topics:
            raise FuzzysegError(f"{bag.path}: not a fuzzyseg results file (no /localization); "
                                f"it has: {_topic_list(bag)}")
        _check_type(bag, "/localization", (LOCALIZATION_STATE,))
        wanted = {"/localization"}
        if "/belief" in bag.topics and bag.topics["/belief"] == OCCUPANCY_GRID:
            wanted.add("/belief")
        gt = None
        if "/ground_truth" in bag.topics:
            _check_type(bag, "/ground_truth", POSE_TYPES)
            gt = _TrackBuilder(bag.topics["/ground_truth"])
            wanted.add("/ground_truth")
        stamps, rows, boxes, conv = [], [], [], []
        beliefs: list[BeliefSnapshot] = []
        for topic, log_time, msg in bag.read(wanted):
            if topic == "/localization":
                stamps.append(_stamp_ns(msg.header) or log_time)
                rows.append((msg.x, msg.y, msg.theta, msg.reliability))
                boxes.append(np.concatenate([msg.box_x, msg.box_y, msg.box_theta]))
                conv.append(bool(msg.converged))
            elif topic == "/belief":
                info = msg.info
                heights = (np.asarray(msg.data, dtype=np.float32) / 100.0).reshape(
                    info.height, info.width)
                beliefs.append(BeliefSnapshot(_stamp_ns(msg.header) or log_time, heights,
                                              float(info.resolution),
                                              (float(info.origin.position.x),
                                               float(info.origin.position.y))))
            elif topic == "/ground_truth" and gt is not None:
                gt.add(msg, log_time)
        data = bag.attachment(MAP_ATTACHMENT)
        line_map: LineMap | None = None
        if data is not None:
            line_map = line_map_from_json(data.decode("utf-8", "replace"),
                                          f"{bag.path}: attachment {MAP_ATTACHMENT}")
        run_info = bag.metadata().get(RUN_METADATA, {})
    stamps_arr = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(stamps_arr, kind="stable")
    rows_arr = np.asarray(rows, dtype=float).reshape(-1, 4)[order]
    boxes_arr = np.asarray(boxes, dtype=float).reshape(-1, 6)[order]
    est = Estimates(stamps_arr[order], rows_arr[:, :3].copy(), rows_arr[:, 3].copy(),
                    np.asarray(conv, dtype=bool)[order], boxes_arr[:, 0:2].copy(),
                    boxes_arr[:, 2:4].copy(), boxes_arr[:, 4:6].copy())
    beliefs.sort(key=lambda b: b.stamp_ns)
    name = file_stem(path)
    ground_truth = gt.track("map", "base_link") if gt is not None and gt.stamps else None
    return LocalizationRun(name, est, ground_truth, line_map, beliefs, dict(run_info))


# --------------------------------------------------------------------------- info


def log_info(path: str | Path) -> dict:
    """What a log holds, without decoding messages.

    Returns ``{"path", "format", "topics": [{"topic", "type", "count"}], "message_count",
    "start_ns", "end_ns", "duration_s", "attachments": [{"name", "size"}], "metadata":
    [names]}``; times in ns since the epoch, duration in seconds.
    """
    with _open(path) as bag:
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
