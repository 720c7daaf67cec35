"""Sonar ring buffer and grouping (docs/method.md §3.2) on synthetic wall traces."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzyseg_cli.config import SonarSegmentConfig
from fuzzyseg_cli.records import Sensor
from fuzzyseg_cli.segments.sonar import SonarRing, group_readings

# a left-looking and a right-looking transducer on a robot driving along +x
MOUNTS = np.array([[0.0, 0.25, np.pi / 2], [0.0, -0.25, -np.pi / 2]])


def drive_along_wall(ring, n, wall_y=1.5, step=0.12, noise=0.02, seed=0, t0=0):
    """The robot drives along x at y = 0; transducer 0 sees a wall at y = ``wall_y``."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        x = i * step
        true = wall_y - 0.25
        ring.add(t0 + i * 250_000_000, 0, true * (1 + rng.normal(0, noise)),
                 np.array([x, 0.0, 0.0]), x)
        ring.add(t0 + i * 250_000_000, 1, 5.0, np.array([x, 0.0, 0.0]), x)  # no echo


def test_side_looking_wall_trace_gives_one_segment_along_the_wall():
    cfg = SonarSegmentConfig()
    ring = SonarRing(MOUNTS, 5.0, cfg)
    drive_along_wall(ring, 20)
    segs = ring.extract(odom_travelled=19 * 0.12)
    assert len(segs) == 1
    assert segs.source[0] == Sensor.SONAR
    assert segs.rho[0] == pytest.approx(1.5, abs=0.06)
    assert abs(segs.theta[0] - np.pi / 2) < np.deg2rad(5)
    assert segs.lengths[0] > 1.5
    assert segs.k[0] >= 10
    assert segs.oldest_ns[0] == 0
    # t2 (mean range ~1.25 m) and t3 (2.28 m travelled since the oldest reading) widen tρ
    assert segs.t_rho[0, 3] >= cfg.k2 * 1.2 + cfg.k4 * 2.2


def test_the_same_readings_are_not_returned_twice():
    ring = SonarRing(MOUNTS, 5.0, SonarSegmentConfig())
    drive_along_wall(ring, 20)
    assert len(ring.extract(2.3)) == 1
    assert len(ring.extract(2.3)) == 0  # nothing new
    drive_along_wall(ring, 1, seed=9, t0=6_000_000_000)  # one new reading on the same wall
    # a new reading at x = 0 again is far from the trace's end: no new segment
    assert len(ring.extract(2.4)) == 0
    # but a reading that continues the trace is new evidence
    ring2 = SonarRing(MOUNTS, 5.0, SonarSegmentConfig())
    drive_along_wall(ring2, 20)
    ring2.extract(2.3)
    ring2.add(7, 0, 1.25, np.array([20 * 0.12, 0.0, 0.0]), 2.4)
    again = ring2.extract(2.4)
    assert len(again) == 1 and again.k[0] >= 10


def test_buffer_keeps_the_newest_m_readings():
    cfg = SonarSegmentConfig(buffer_size=8)
    ring = SonarRing(MOUNTS, 5.0, cfg)
    drive_along_wall(ring, 30)
    segs = ring.extract(30 * 0.12)
    assert len(segs) == 1 and segs.k[0] <= 8
    assert min(segs.start[0, 0], segs.end[0, 0]) > 21 * 0.12  # only the last 8 readings


def test_long_and_invalid_readings_are_ignored():
    cfg = SonarSegmentConfig(range_threshold=3.0)
    ring = SonarRing(MOUNTS, 5.0, cfg)
    for i in range(20):
        x = i * 0.12
        ring.add(i, 0, 3.5, np.array([x, 0.0, 0.0]), x)  # beyond the threshold
        ring.add(i, 1, float("nan"), np.array([x, 0.0, 0.0]), x)
    assert len(ring.extract(2.4)) == 0


def test_grouping_splits_at_a_corner_and_rejects_a_jump():
    # points along x, then a 90° turn: the direction criterion ends the first group
    line = np.column_stack([np.arange(10) * 0.1, np.zeros(10)])
    turn = np.column_stack([np.full(8, 0.9), 0.1 + np.arange(8) * 0.1])
    groups = group_readings(np.vstack([line, turn]), 0.35, 2, np.deg2rad(15), 4)
    assert len(groups) == 2
    # the first group is the straight run, plus at most the first point past the corner
    assert set(range(10)) <= set(groups[0]) <= set(range(11))
    # one far outlier in the middle of a trace is skipped, not a split
    pts = line.copy()
    pts[5] = (0.5, 2.0)
    groups = group_readings(pts, 0.35, 2, np.deg2rad(15), 4)
    assert len(groups) == 1 and 5 not in groups[0] and len(groups[0]) == 9


def _walk_reference(pts, delta_max, gap, ang, min_points, chord=True):
    """The grouping walk of docs/method.md §3.2 written plainly (the oracle of the kernel)."""
    from fuzzyseg_cli.geometry import wrap

    groups, i, n = [], 0, len(pts)
    while i < n - 1:
        members, outliers, prev_dir = [i], 0, 0.0
        for j in range(i + 1, n):
            u = pts[members[-1]]
            dx, dy = pts[j, 0] - u[0], pts[j, 1] - u[1]
            ok = dx * dx + dy * dy < delta_max * delta_max
            direction = np.arctan2(dy, dx)
            if ok and len(members) >= 2:
                if chord:
                    p1, w = pts[members[0]], members[0]
                    for v in members[::-1]:
                        if ((pts[j] - pts[v]) ** 2).sum() >= delta_max * delta_max:
                            w = v
                            break
                    direction = np.arctan2(pts[j, 1] - pts[w, 1], pts[j, 0] - pts[w, 0])
                    prev_dir = np.arctan2(u[1] - p1[1], u[0] - p1[0])
                ok = abs(wrap(direction - prev_dir)) < ang
            if ok:
                members.append(j)
                prev_dir, outliers = direction, 0
            else:
                outliers += 1
                if outliers > gap:
                    break
        if len(members) >= min_points:
            groups.append(members)
            i = members[-1] + 1
        else:
            i += 1
    return groups


@settings(max_examples=60)
@given(st.integers(0, 10_000), st.booleans(), st.integers(0, 3))
def test_grouping_kernel_matches_the_plain_walk(seed, chord, gap):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 120))
    steps = rng.normal(0.0, 1.0, (n, 2)) * 0.05 + np.array([0.1, 0.0])
    steps[rng.random(n) < 0.1] *= 12.0  # jumps
    pts = np.cumsum(steps, axis=0)
    got = [list(g) for g in group_readings(pts, 0.35, gap, np.deg2rad(15), 4, chord)]
    assert got == _walk_reference(pts, 0.35, gap, np.deg2rad(15), 4, chord)
def test_compiled_sum_is_numpys_to_the_bit():
    """The ring's mean range is numpy's: the same pairwise summation order."""
    from fuzzyseg_cli.segments.sonar import _pairwise_sum

    rng = np.random.default_rng(2)
    for n in [*range(1, 40), 127, 128, 129, 255, 256, 257, 300, 1000, 1031, 4099]:
        a = rng.uniform(0.1, 5.0, n) * 10.0 ** rng.uniform(-3, 3, n)
        assert _pairwise_sum(a, 0, n) == a.sum()
        assert _pairwise_sum(a, 0, n) / n == a.mean()


def test_readings_added_at_once_equal_one_by_one():
    """add_many (compiled) leaves the ring as add() of each reading in order does, blanked,
    invalid and too long readings included; a bad transducer raises as add() does."""
    cfg = SonarSegmentConfig()
    rng = np.random.default_rng(8)
    n = 300
    stamps = np.arange(n, dtype=np.int64) * 25_000_000
    sensor = rng.integers(0, 2, n)
    ranges = rng.uniform(0.0, 6.0, n)
    ranges[::17] = np.nan
    poses = np.column_stack([np.cumsum(rng.uniform(0, 0.05, n)), rng.normal(0, 0.1, n),
                             rng.uniform(-3, 3, n)])
    travelled = np.cumsum(rng.uniform(0, 0.05, n))
    one, many = SonarRing(MOUNTS, 5.0, cfg, 0.2), SonarRing(MOUNTS, 5.0, cfg, 0.2)
    for j in range(n):
        one.add(int(stamps[j]), int(sensor[j]), float(ranges[j]), poses[j], float(travelled[j]))
    many.add_many(stamps, sensor, ranges, poses, travelled)
    for name in ("points", "ranges", "stamps_ns", "travelled", "seq", "_next", "_robot"):
        assert getattr(one, name).tobytes() == getattr(many, name).tobytes()
    assert one._count == many._count
    sensor[5] = 7
    ranges[5] = 1.0
    with pytest.raises(IndexError):
        SonarRing(MOUNTS, 5.0, cfg).add_many(stamps, sensor, ranges, poses, travelled)
