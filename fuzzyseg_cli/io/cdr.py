"""CDR bytes of ROS 2 messages: small builders, and whole-topic packing and unpacking.

The bulk topics (``/scan``, ``/sonar``, ``/odom``, ``/ground_truth``) have a byte layout
that is fixed once the frame names are known, so whole tracks are packed and decoded as
numpy tables instead of one rosbags message object per reading. The bytes are exactly
those ``typestore.serialize_cdr`` produces (little-endian CDR); tests/io/test_logs.py
checks it. Stamps are nanoseconds since the epoch.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Sequence

import numpy as np

from ..records import LaserScans, PoseTrack, SonarReadings
from .messages import new


def ros_time(stamp_ns: int) -> object:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return new("builtin_interfaces/msg/Time", sec=sec, nanosec=nsec)


def header_msg(stamp_ns: int, frame_id: str) -> object:
    return new("std_msgs/msg/Header", stamp=ros_time(stamp_ns), frame_id=frame_id)


def stamp_of(header: object) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def quaternion(yaw: float) -> object:
    return new("geometry_msgs/msg/Quaternion", z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def yaw_of(q: object) -> float:
    """Heading of a 3-D orientation projected on the plane [rad]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_msg(x: float, y: float, yaw: float) -> object:
    return new("geometry_msgs/msg/Pose",
               position=new("geometry_msgs/msg/Point", x=float(x), y=float(y)),
               orientation=quaternion(float(yaw)))


def frame_name(name: str) -> str:
    return name[1:] if name.startswith("/") else name


# Fast CDR packing for the bulk topics (/scan, /sonar, /odom, /ground_truth): their layout
# is fixed once the frame names are known, so whole tracks are packed with numpy instead of
# building one rosbags message object per reading (3x faster writes). The bytes are those
# `typestore.serialize_cdr` produces (little-endian CDR); tests/io/test_log.py checks that.
CDR_LE = b"\x00\x01\x00\x00"


def cdr_string(text: str, pos: int) -> tuple[bytes, int]:
    """A CDR string at payload offset ``pos`` (4-aligned): (bytes incl. padding before, end)."""
    pad = b"\x00" * (-pos % 4)
    pos += len(pad)
    data = text.encode() + b"\x00"
    return pad + struct.pack("<I", len(data)) + data, pos + 4 + len(data)


def stamp_bytes(stamps_ns: np.ndarray) -> np.ndarray:
    """(N, 8) uint8: builtin_interfaces/Time (int32 sec, uint32 nanosec) of each stamp."""
    sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    t = np.empty(len(sec), dtype=[("sec", "<i4"), ("nsec", "<u4")])
    t["sec"], t["nsec"] = sec, nsec
    return t.view(np.uint8).reshape(len(sec), 8)


def pack_rows(n: int, *parts: bytes | np.ndarray) -> list[bytes]:
    """Messages made of constant byte strings and per-message (n, k) uint8 blocks."""
    cols = [np.broadcast_to(np.frombuffer(p, np.uint8), (n, len(p))) if isinstance(p, bytes)
            else np.asarray(p, dtype=np.uint8).reshape(n, -1) for p in parts]
    table = np.ascontiguousarray(np.concatenate(cols, axis=1))
    return [row.tobytes() for row in table]


def header_tail(frame: str) -> tuple[bytes, int]:
    """Bytes of a Header's frame_id after its stamp, and the payload offset after it."""
    return cdr_string(frame, 8)


def pack_odometry(track: PoseTrack) -> list[bytes]:
    n = len(track)
    frame, pos = header_tail(track.frame_id)
    child, pos = cdr_string(track.child_frame_id, pos)
    pad = b"\x00" * (-pos % 8)
    body = np.zeros((n, 85))  # pose (3 + 4), covariance 36, twist (3 + 3), covariance 36
    yaw = np.asarray(track.poses[:, 2], dtype=float)
    body[:, 0:2] = track.poses[:, :2]
    body[:, 5] = np.sin(yaw / 2.0)
    body[:, 6] = np.cos(yaw / 2.0)
    if track.velocities is not None:
        body[:, 43] = track.velocities[:, 0]
        body[:, 48] = track.velocities[:, 1]
    return pack_rows(n, CDR_LE, stamp_bytes(track.stamps_ns), frame + child + pad,
                 body.astype("<f8").view(np.uint8))


def pack_scans(s: LaserScans) -> list[bytes]:
    n, n_beams = s.ranges.shape
    frame, pos = header_tail(s.frame_id)
    pad = b"\x00" * (-pos % 4)
    angle_max = s.angle_min + (n_beams - 1) * s.angle_increment
    geometry = struct.pack("<7fI", s.angle_min, angle_max, s.angle_increment, 0.0, 0.0,
                           s.range_min, s.range_max, n_beams)
    ranges = np.ascontiguousarray(s.ranges, dtype="<f4").view(np.uint8)
    return pack_rows(n, CDR_LE, stamp_bytes(s.stamps_ns), frame + pad + geometry, ranges,
                 struct.pack("<I", 0))


def pack_sonar(r: SonarReadings) -> list[bytes]:
    out: list[bytes] = [b""] * len(r)
    stamps = stamp_bytes(r.stamps_ns)
    ranges = np.asarray(r.ranges, dtype="<f4").reshape(-1, 1)
    sensor = np.asarray(r.sensor)
    for i in np.unique(sensor):
        pick = np.flatnonzero(sensor == i)
        frame, pos = header_tail(f"sonar_{int(i)}")
        pad = b"\x00" * (-(pos + 1) % 4)
        cone = struct.pack("<3f", r.field_of_view, r.min_range, r.max_range)
        rows = pack_rows(len(pick), CDR_LE, stamps[pick], frame + b"\x00" + pad + cone,
                     ranges[pick].view(np.uint8))  # radiation_type 0 = ULTRASOUND
        for k, row in zip(pick, rows, strict=True):
            out[k] = row
    return out


# Bulk decoding: the messages of a bulk topic usually share one byte layout (same frame
# names, same beam count), so the whole topic is decoded as one numpy table; anything else
# (big-endian CDR, varying layouts, other type versions) goes through rosbags one by one.
def cdr_table(raws: list[bytes]) -> np.ndarray | None:
    """(N, L) uint8 when all messages are little-endian CDR of one length L."""
    size = len(raws[0])
    if any(len(r) != size for r in raws):
        return None
    table = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), size)
    if not (np.all(table[:, 0] == 0) and np.all(table[:, 1] == 1)):
        return None
    return table


def table_stamps(table: np.ndarray, log_times: list[int]) -> np.ndarray:
    """Header stamps [ns] of a table (log time where a stamp is zero)."""
    t = np.ascontiguousarray(table[:, 4:12]).view([("sec", "<i4"), ("nsec", "<u4")]).reshape(-1)
    stamps = t["sec"].astype(np.int64) * 1_000_000_000 + t["nsec"].astype(np.int64)
    return np.where(stamps == 0, np.asarray(log_times, dtype=np.int64), stamps)


def same_bytes(table: np.ndarray, lo: int, hi: int) -> bool:
    return bool(np.all(table[:, lo:hi] == table[0, lo:hi]))


def pack_tf(stamps_ns: np.ndarray, poses: np.ndarray, parent: str, child: str) -> list[bytes]:
    """``tf2_msgs/TFMessage`` bytes, one planar transform ``parent`` -> ``child`` each.

    ``poses`` (N, 3) are ``(x [m], y [m], yaw [rad])`` of ``child`` in ``parent``.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    n = len(poses)
    frame, pos = cdr_string(parent, 12)  # after the count (4) and the stamp (8)
    kid, pos = cdr_string(child, pos)
    pad = b"\x00" * (-pos % 8)
    body = np.zeros((n, 7))  # translation (3), rotation (4)
    body[:, 0:2] = poses[:, :2]
    body[:, 5] = np.sin(poses[:, 2] / 2.0)
    body[:, 6] = np.cos(poses[:, 2] / 2.0)
    return pack_rows(n, CDR_LE + struct.pack("<I", 1), stamp_bytes(stamps_ns),
                     frame + kid + pad, body.astype("<f8").view(np.uint8))


# Per-cycle results messages (/estimate, /localization, /localization/markers) as byte
# templates: their layout is fixed per kind of message, so each is constant bytes with
# slots for the stamp and the numbers (tests/io/test_cdr.py checks them against
# `typestore.serialize_cdr`). The numbers are packed as the same Python floats the rosbags
# path was given, so the bytes are identical.
class Template:
    """A CDR payload laid out once: constant bytes and named slots of fixed size."""

    def __init__(self) -> None:
        self.parts: list[bytes | str] = [CDR_LE]
        self.pos = 0  # payload offset (after the encapsulation header)

    def align(self, n: int) -> Template:
        return self.raw(b"\x00" * (-self.pos % n))

    def raw(self, data: bytes) -> Template:
        if data:
            if self.parts and isinstance(self.parts[-1], bytes):
                self.parts[-1] += data
            else:
                self.parts.append(data)
            self.pos += len(data)
        return self

    def pack(self, fmt: str, *values: object) -> Template:
        size = struct.calcsize("<" + fmt.lstrip("0123456789")[0])
        return self.align(size).raw(struct.pack("<" + fmt, *values))

    def string(self, text: str) -> Template:
        data = text.encode() + b"\x00"
        return self.pack("I", len(data)).raw(data)

    def slot(self, name: str, size: int, align: int) -> Template:
        self.align(align)
        self.parts.append(name)
        self.pos += size
        return self

    def header(self, frame: str) -> Template:
        return self.slot("stamp", 8, 4).string(frame)

    def fill(self, values: dict[str, bytes]) -> bytes:
        return b"".join(p if isinstance(p, bytes) else values[p] for p in self.parts)


_STAMP = struct.Struct("<iI")
_POSE_COV = struct.Struct("<43d")
_STATE_HEAD = struct.Struct("<4d?")
_BOXES = struct.Struct("<6d")


def time_bytes(stamp_ns: int) -> bytes:
    """builtin_interfaces/Time of a stamp [ns]: int32 sec, uint32 nanosec."""
    return _STAMP.pack(*divmod(int(stamp_ns), 1_000_000_000))


@functools.cache
def pose_cov_template(frame: str) -> Template:
    """``geometry_msgs/PoseWithCovarianceStamped``: stamp, then 7 + 36 float64."""
    return Template().header(frame).slot("body", _POSE_COV.size, 8)


def pack_pose_cov(stamp_ns: int, frame: str, x: float, y: float, yaw: float,
                  covariance: Sequence[float]) -> bytes:
    """A planar pose (x, y [m], yaw [rad]) with its 6x6 row-major covariance."""
    body = _POSE_COV.pack(x, y, 0.0, 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0),
                          *covariance)
    return pose_cov_template(frame).fill({"stamp": time_bytes(stamp_ns), "body": body})


@functools.cache
def state_template(frame: str) -> Template:
    """``fuzzyseg_msgs/LocalizationState``: stamp, x, y, theta, reliability, converged,
    box_x, box_y, box_theta."""
    return (Template().header(frame).slot("head", _STATE_HEAD.size, 8)
            .slot("boxes", _BOXES.size, 8))


def pack_state(stamp_ns: int, frame: str, x: float, y: float, theta: float,
               reliability: float, converged: bool, boxes: Sequence[float]) -> bytes:
    return state_template(frame).fill({
        "stamp": time_bytes(stamp_ns),
        "head": _STATE_HEAD.pack(x, y, theta, reliability, converged),
        "boxes": _BOXES.pack(*boxes)})


def _marker(t: Template, frame: str, ns: str, kind: int, width: float,
            rgba: tuple[float, float, float, float], n_points: int, slot: str) -> None:
    """One ``visualization_msgs/Marker`` (id 0, ADD, identity pose, no colours, texture or
    mesh) whose ``n_points`` points go into ``slot``."""
    t.header(frame).string(ns).pack("3i", 0, kind, 0)
    t.pack("7d", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0).pack("3d", width, 0.0, 0.0)
    t.pack("4f", *rgba).pack("iI", 0, 0).pack("?", False)
    t.pack("I", n_points)
    if n_points:
        t.slot(slot, 24 * n_points, 8)
    t.pack("I", 0)  # colors
    t.string("")  # texture_resource
    t.pack("iI", 0, 0).string("").string("").pack("I", 0)  # texture: header, format, data
    t.pack("I", 0)  # uv_coordinates
    t.string("").string("")  # text, mesh_resource
    t.string("").pack("I", 0)  # mesh_file: filename, data
    t.pack("?", False)  # mesh_use_embedded_materials


@functools.cache
def line_markers_template(frame: str, markers: tuple[tuple, ...]) -> Template:
    """``visualization_msgs/MarkerArray`` of markers ``(ns, kind, width, rgba, n_points)``;
    slots ``stamp`` and ``points<k>`` (the k-th marker's points, float64 x, y, z each)."""
    t = Template().pack("I", len(markers))
    for k, (ns, kind, width, rgba, n) in enumerate(markers):
        _marker(t, frame, ns, kind, width, rgba, n, f"points{k}")
    return t


def points_bytes(xy: Sequence[tuple[float, float]]) -> bytes:
    """geometry_msgs/Point of each (x, y) [m], z = 0."""
    return struct.pack(f"<{3 * len(xy)}d", *(v for x, y in xy for v in (x, y, 0.0)))


@functools.cache
def occupancy_grid_template(frame: str) -> Template:
    """``nav_msgs/OccupancyGrid`` up to its data: slots ``stamp``, ``load`` (map_load_time),
    ``info`` (float32 resolution, uint32 width, height, then the origin pose: 7 float64)."""
    return (Template().header(frame).slot("load", 8, 4).slot("info", 12, 4)
            .slot("origin", 56, 8))


_GRID_INFO = struct.Struct("<f2I")
_ORIGIN = struct.Struct("<7d")
_U32 = struct.Struct("<I")


def occupancy_grid_cdr(stamp_ns: int, frame: str, resolution: float, width: int, height: int,
                       x0: float, y0: float, data: np.ndarray) -> bytes:
    """CDR bytes of a ``nav_msgs/OccupancyGrid`` stamped (and loaded) at ``stamp_ns`` [ns]:
    ``width`` × ``height`` cells of ``resolution`` [m], origin (x0, y0) [m] with no rotation,
    ``data`` int8 row-major (the same bytes as rosbags' serialization)."""
    stamp = time_bytes(stamp_ns)
    head = occupancy_grid_template(frame).fill({
        "stamp": stamp, "load": stamp,
        "info": _GRID_INFO.pack(resolution, width, height),
        "origin": _ORIGIN.pack(x0, y0, 0.0, 0.0, 0.0, math.sin(0.0), math.cos(0.0))})
    raw = np.ascontiguousarray(data, dtype=np.int8).tobytes()
    return head + _U32.pack(len(data)) + raw
