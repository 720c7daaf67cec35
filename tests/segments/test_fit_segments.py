"""One fuzzy segment from points, and moving segments between frames (docs/method.md §2)."""

import numpy as np
import pytest

from fuzzyseg_cli import fuzzy, geometry
from fuzzyseg_cli.config import LaserSegmentConfig, SonarSegmentConfig
from fuzzyseg_cli.records import FuzzySegments, Sensor
from fuzzyseg_cli.segments.fit import fuzzy_segment_from_points, transform_segments


def test_segment_from_points_fits_line_endpoints_and_trapezoids():
    rng = np.random.default_rng(0)
    x = np.linspace(-1.0, 2.0, 40)
    pts = np.column_stack([x, -1.5 + rng.normal(0.0, 0.01, len(x))])
    rng.shuffle(pts)  # the endpoints come from the extreme projections, not the order
    extra = fuzzy.centred(0.02, 0.05)
    seg = fuzzy_segment_from_points(pts, extra, SonarSegmentConfig(), Sensor.SONAR, 77)
    assert len(seg) == 1 and seg.source[0] == Sensor.SONAR and seg.oldest_ns[0] == 77
    assert seg.rho[0] == pytest.approx(1.5, abs=0.01)
    assert seg.theta[0] == pytest.approx(-np.pi / 2, abs=np.deg2rad(1))
    assert sorted([seg.start[0, 0], seg.end[0, 0]]) == pytest.approx([-1.0, 2.0], abs=0.02)
    plain = fuzzy_segment_from_points(pts, None, SonarSegmentConfig(), Sensor.SONAR, 77)
    assert seg.t_rho[0] == pytest.approx(plain.t_rho[0] + extra)  # t1 ⊕ extra
    assert seg.t_theta[0, 3] == pytest.approx(np.arctan(2 * seg.t_rho[0, 3] / 3.0), rel=0.02)


def test_sensor_floor_widens_t1():
    pts = np.column_stack([np.linspace(0, 1, 20), np.full(20, 2.0)])  # noise-free
    L = Sensor.LASER
    zero = fuzzy_segment_from_points(pts, None, LaserSegmentConfig(rho_floor=0.0), L, 0)
    floor = fuzzy_segment_from_points(pts, None, LaserSegmentConfig(rho_floor=0.01), L, 0)
    assert zero.t_rho[0, 3] == pytest.approx(0.0, abs=1e-9)
    assert floor.t_rho[0, 3] == pytest.approx(0.0196, abs=1e-3)  # 1.96 σ support
    assert floor.t_rho[0, 2] == pytest.approx(0.0099, abs=1e-3)  # 0.99 σ core


def test_transform_segments_round_trips_and_keeps_rho_non_negative():
    rng = np.random.default_rng(5)
    parts = []
    for _ in range(20):
        p = rng.uniform(-3, 3, 2)
        q = p + rng.uniform(-2, 2, 2)
        pts = np.linspace(p, q, 10) + rng.normal(0, 0.005, (10, 2))
        parts.append(fuzzy_segment_from_points(pts, None, LaserSegmentConfig(), Sensor.LASER, 0))
    segs = FuzzySegments.concat(parts)
    pose = np.array([1.3, -2.2, 2.5])
    moved = transform_segments(segs, pose)
    assert np.all(moved.rho >= 0)
    assert np.allclose(moved.t_rho, segs.t_rho) and np.allclose(moved.t_theta, segs.t_theta)
    # endpoints still lie on the moved line
    d = geometry.point_line_distance(moved.start, moved.rho, moved.theta)
    assert np.allclose(d, 0.0, atol=1e-9)
    back = transform_segments(moved, geometry.inverse(pose))
    assert np.allclose(back.rho, segs.rho)
    assert np.allclose(geometry.wrap_angle(back.theta - segs.theta), 0.0, atol=1e-9)
    assert np.allclose(back.start, segs.start) and np.allclose(back.end, segs.end)
    assert len(transform_segments(FuzzySegments.empty(), pose)) == 0
