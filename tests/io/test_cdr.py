"""The per-cycle results messages packed from byte templates (io/cdr.py) are the bytes
rosbags serializes for the same message objects."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fuzzyseg_cli.io.cdr import header_msg, pack_pose_cov, pack_state, pose_msg
from fuzzyseg_cli.io.messages import (
    LOCALIZATION_STATE,
    MARKER_ARRAY,
    OCCUPANCY_GRID,
    POSE_COV_STAMPED,
    new,
    typestore,
)
from fuzzyseg_cli.io.results import box_markers_cdr, box_markers_msg
from fuzzyseg_cli.records import Estimates

#: Stamps [ns]: zero, a typical epoch, the largest a ROS 2 Time (int32 sec) holds.
STAMPS = [0, 1, 1_700_000_000_123_456_789, (2**31 - 1) * 1_000_000_000 + 999_999_999]


def _ser(msg: object, typename: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, typename))


def _values(rng: np.random.Generator, n: int) -> list[float]:
    """Random floats, with negative zero, zero, tiny and huge values among them."""
    v = rng.normal(0.0, 10.0, n) * 10.0 ** rng.integers(-300, 300, n)
    specials = [-0.0, 0.0, 5e-324, -1.7976931348623157e308, math.pi, -math.pi]
    pick = rng.random(n) < 0.3
    v[pick] = rng.choice(specials, int(pick.sum()))
    return [float(x) for x in v]


@pytest.mark.parametrize("seed", range(20))
def test_pose_cov_and_state_equal_rosbags(seed: int) -> None:
    rng = np.random.default_rng(seed)
    stamp = STAMPS[seed % len(STAMPS)] if seed < 8 else int(rng.integers(0, 2**62))
    stamp = min(stamp, STAMPS[-1])
    x, y, theta, rel = _values(rng, 4)
    theta = theta if abs(theta) < 1e6 else -0.0
    cov = _values(rng, 36)
    header = header_msg(stamp, "map")
    pose = new("geometry_msgs/msg/PoseWithCovariance", pose=pose_msg(x, y, theta),
               covariance=np.asarray(cov))
    expected = _ser(new(POSE_COV_STAMPED, header=header, pose=pose), POSE_COV_STAMPED)
    assert pack_pose_cov(stamp, "map", x, y, theta, cov) == expected
    boxes = _values(rng, 6)
    converged = bool(seed % 2)
    state = new(LOCALIZATION_STATE, header=header, x=x, y=y, theta=theta, reliability=rel,
                converged=converged, box_x=np.asarray(boxes[0:2]),
                box_y=np.asarray(boxes[2:4]), box_theta=np.asarray(boxes[4:6]))
    assert pack_state(stamp, "map", x, y, theta, rel, converged, boxes) == _ser(
        state, LOCALIZATION_STATE)


@pytest.mark.parametrize("seed", range(20))
def test_box_markers_equal_rosbags(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 6
    stamps = np.array(STAMPS + [int(v) for v in rng.integers(0, 2**50, n - len(STAMPS))])
    lo = rng.normal(0, 50, (n, 3))
    hi = lo + rng.random((n, 3)) * 3
    lo[0, :2] = -0.0  # negative zero corners
    theta = np.column_stack([rng.uniform(-math.pi, math.pi, n),
                             rng.uniform(-math.pi, math.pi, n)])
    theta[1] = (-math.pi, math.pi)  # any heading: no rays
    theta[2] = (0.0, 2 * math.pi)  # any heading
    theta[3] = (-0.0, 0.0)
    est = Estimates(stamps, np.column_stack([lo[:, 0], lo[:, 1], theta[:, 0]]),
                    rng.random(n), rng.random(n) < 0.5, np.column_stack([lo[:, 0], hi[:, 0]]),
                    np.column_stack([lo[:, 1], hi[:, 1]]), theta)
    for i in range(n):
        assert box_markers_cdr(est, i) == _ser(box_markers_msg(est, i), MARKER_ARRAY), i


@pytest.mark.parametrize("seed", range(10))
def test_occupancy_grid_equals_rosbags(seed: int) -> None:
    """The /map and /belief packer: random sizes, origins, resolutions, cell values."""
    from fuzzyseg_cli.io.cdr import occupancy_grid_cdr, ros_time

    rng = np.random.default_rng(seed)
    rows, cols = (int(v) for v in rng.integers(0, 40, 2))
    data = rng.integers(-128, 128, rows * cols).astype(np.int8)
    stamp = int(rng.choice(STAMPS))
    res = float(rng.uniform(0.001, 2.0))  # float32 on the wire
    x0, y0 = _values(rng, 2)
    frame = "map" if seed % 2 else "a_longer/frame"
    info = new("nav_msgs/msg/MapMetaData", map_load_time=ros_time(stamp), resolution=res,
               width=cols, height=rows, origin=pose_msg(x0, y0, 0.0))
    grid = new(OCCUPANCY_GRID, header=header_msg(stamp, frame), info=info, data=data)
    assert occupancy_grid_cdr(stamp, frame, res, cols, rows, x0, y0, data) == \
        _ser(grid, OCCUPANCY_GRID)


@pytest.mark.parametrize("world", ["office", "corridor", "lab"])
def test_map_messages_equal_rosbags(world: str) -> None:
    """/map and /map/segments of a crisp world and of its fuzzy map (with fuzzy widths)."""
    from fuzzyseg_cli.geometry import line_from_endpoints
    from fuzzyseg_cli.io.results import (
        map_grid_cdr,
        map_grid_msg,
        map_markers_cdr,
        map_markers_msg,
    )
    from fuzzyseg_cli.linemap import LineMap
    from fuzzyseg_cli.sim.worlds import load_world

    crisp = load_world(world)
    n = len(crisp)
    rng = np.random.default_rng(n)
    width = np.sort(rng.uniform(0.0, 0.2, (n, 2)), axis=1)
    rho, theta = line_from_endpoints(crisp.starts, crisp.ends)
    fuzzy = LineMap(crisp.starts, crisp.ends, crisp.materials, rho=rho, theta=theta,
                    t_rho=np.stack([-width[:, 1], -width[:, 0], width[:, 0], width[:, 1]], 1),
                    t_theta=np.zeros((n, 4)), k=np.ones(n, np.int64))
    assert fuzzy.is_fuzzy
    for m in (crisp, fuzzy):
        assert map_grid_cdr(m, 1_234_567_890) == _ser(map_grid_msg(m, 1_234_567_890),
                                                      OCCUPANCY_GRID)
        assert map_markers_cdr(m, 1_234_567_890) == _ser(map_markers_msg(m, 1_234_567_890),
                                                         MARKER_ARRAY)
