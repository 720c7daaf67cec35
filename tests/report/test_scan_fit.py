"""scan_fit: laser returns placed by the estimate, scored against the map's walls."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.records import LaserScans
from fuzzyseg_cli.report.metrics import distance_to_segments, scan_fit

S = 1_000_000_000


def square_room() -> LineMap:
    c = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    return LineMap(c, np.roll(c, -1, axis=0), np.array(["wall"] * 4))


def scans_from(poses: np.ndarray, room: LineMap, beams: int = 90) -> LaserScans:
    """Exact ranges from each pose to the square room's walls (laser at the robot centre)."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, beams)
    ranges = []
    for x, y, yaw in poses:
        a = yaw + angles
        c, s = np.cos(a), np.sin(a)
        with np.errstate(divide="ignore"):
            tx = np.where(c > 0, (10 - x) / c, np.where(c < 0, -x / c, np.inf))
            ty = np.where(s > 0, (10 - y) / s, np.where(s < 0, -y / s, np.inf))
        ranges.append(np.minimum(tx, ty))
    return LaserScans(np.arange(len(poses), dtype=np.int64) * S, np.array(ranges, np.float32),
                      float(angles[0]), float(angles[1] - angles[0]), 0.05, 30.0)


def test_distance_to_segments_is_to_the_nearest_point_of_a_segment():
    room = square_room()
    d = distance_to_segments(np.array([[5, 1], [-1, -1], [5, 5], [12, 5]], float),
                             room.starts, room.ends)
    assert np.allclose(d, [1.0, math.sqrt(2), 5.0, 2.0])


@given(st.floats(0.0, 0.09), st.floats(-math.pi, math.pi))
def test_a_correct_estimate_fits_and_a_shifted_one_does_not(shift, yaw):
    room = square_room()
    poses = np.array([[5.0, 5.0, yaw], [4.0, 6.0, yaw + 0.3]])
    scans = scans_from(poses, room)
    conv = np.array([True, True])
    fit = scan_fit(scans, scans.stamps_ns, poses, conv, room)
    assert fit["scans"] == 2 and fit["within_10cm"] > 0.999 and fit["median_m"] < 1e-3
    moved = poses + [0.5 + shift, 0.5 - shift, 0.0]  # off every wall
    bad = scan_fit(scans, scans.stamps_ns, moved, conv, room)
    assert bad["within_10cm"] < 0.2 and bad["median_m"] > 0.3


def test_only_cycles_from_convergence_count_and_nothing_to_score_is_none():
    room = square_room()
    poses = np.array([[5.0, 5.0, 0.0], [5.0, 5.0, 0.0], [5.0, 5.0, 0.0]])
    scans = scans_from(poses, room)
    fit = scan_fit(scans, scans.stamps_ns, poses, np.array([False, True, True]), room)
    assert fit["scans"] == 2
    none = scan_fit(scans, scans.stamps_ns, poses, np.zeros(3, bool), room)
    assert none == {"median_m": None, "p90_m": None, "within_10cm": None, "scans": 0}
    assert scan_fit(None, scans.stamps_ns, poses, np.ones(3, bool), room)["scans"] == 0
