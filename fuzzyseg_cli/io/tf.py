"""Rigid transforms of ``/tf`` and ``/tf_static``: 4x4 matrices, trees, planar poses.

Frames follow REP 105 (``map``, ``odom``, ``base_link``). Lengths in metres, angles in
radians; a planar pose is ``(x, y, yaw)``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import FuzzysegError
from ..records import LaserScans, PoseTrack
from .cdr import header_msg, quaternion
from .messages import new


# 3-D rigid transforms as 4x4 matrices, for /tf chains.
def matrix(t: object, q: object) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = (t.x, t.y, t.z)
    return m


def inverse(m: np.ndarray) -> np.ndarray:
    inv = np.eye(4)
    inv[:3, :3] = m[:3, :3].T
    inv[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return inv


def planar(m: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of a 3-D transform projected on the plane."""
    return np.array([m[0, 3], m[1, 3], math.atan2(m[1, 0], m[0, 0])])


def tree_from(edges: Iterable[tuple[str, str, np.ndarray]], root: str) -> dict[str, np.ndarray]:
    """Transform root -> frame of every frame reachable through ``edges`` (parent, child, T)."""
    adj: dict[str, list[tuple[str, np.ndarray]]] = defaultdict(list)
    for parent, child, m in edges:
        adj[parent].append((child, m))
        adj[child].append((parent, inverse(m)))
    found = {root: np.eye(4)}
    todo = [root]
    while todo:
        frame = todo.pop()
        for other, m in adj[frame]:
            if other not in found:
                found[other] = found[frame] @ m
                todo.append(other)
    return found


def transform_msg(stamp: int, parent: str, child: str, mount: np.ndarray) -> object:
    tf = new("geometry_msgs/msg/Transform",
             translation=new("geometry_msgs/msg/Vector3", x=float(mount[0]), y=float(mount[1])),
             rotation=quaternion(float(mount[2])))
    return new("geometry_msgs/msg/TransformStamped", header=header_msg(stamp, parent),
               child_frame_id=child, transform=tf)


def turn_upright(scans: LaserScans) -> None:
    """Scans of a laser mounted upside down (its z axis pointing down), in place, as an
    upright laser at the same planar pose sees them: seen from above it sweeps clockwise,
    so beam ``i`` at ``a_i`` points at ``yaw − a_i``; the beams are reversed and the angles
    negated, keeping the increment positive."""
    n = scans.ranges.shape[1]
    scans.angle_min = -(scans.angle_min + (n - 1) * scans.angle_increment)
    scans.ranges = np.ascontiguousarray(scans.ranges[:, ::-1])


def odom_from_tf(source: Path, tf_odom: list[tuple[int, str, np.ndarray]],
                  tree: dict[str, np.ndarray], base_frame: str) -> PoseTrack:
    children = {c for _, c, _ in tf_odom}
    if base_frame in children:
        child, to_base = base_frame, np.eye(4)
    else:
        linked = sorted(c for c in children if c in tree)
        if not linked:
            raise FuzzysegError(
                f"{source}: no odometry: no odometry topic and /tf has no odom -> "
                f"{base_frame} transform (choose the topic with --odom-topic, the frame with "
                "--base-frame)")
        child = linked[0]
        to_base = tree[child]  # base -> child ... we need child -> base below
        to_base = inverse(to_base)
    rows = [(t, planar(m @ to_base)) for t, c, m in tf_odom if c == child]
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    poses = np.array([r[1] for r in rows], dtype=float).reshape(-1, 3)
    order = np.argsort(stamps, kind="stable")
    return PoseTrack(stamps[order], poses[order], "odom", base_frame)
