"""CDR bytes of ROS 2 messages: small builders, and whole-topic packing and unpacking.

The bulk topics (``/scan``, ``/sonar``, ``/odom``, ``/ground_truth``) have a byte layout
that is fixed once the frame names are known, so whole tracks are packed and decoded as
numpy tables instead of one rosbags message object per reading. The bytes are exactly
those ``typestore.serialize_cdr`` produces (little-endian CDR); tests/io/test_logs.py
checks it. Stamps are nanoseconds since the epoch.
"""

from __future__ import annotations

import math
import struct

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
