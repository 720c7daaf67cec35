"""Laser fuzzy segments on synthetic scans of known walls (docs/method.md §2, §3.1)."""

import numpy as np
import pytest

from fuzzyseg_cli import fuzzy
from fuzzyseg_cli.config import LaserSegmentConfig
from fuzzyseg_cli.segments.laser import extract_laser_segments
from fuzzyseg_cli.sim.sensors import cast_rays

ANGLES = np.linspace(-np.pi / 2, np.pi / 2, 181)


def scan(starts, ends, pose=(0.0, 0.0, 0.0), noise=0.0, seed=0, dropout=0.0):
    """Ranges of a 181-beam laser at ``pose`` (in the walls' frame)."""
    pose = np.asarray(pose, dtype=float)
    d, _ = cast_rays(np.repeat(pose[None, :2], len(ANGLES), 0), ANGLES + pose[2],
                     np.asarray(starts, float), np.asarray(ends, float))
    rng = np.random.default_rng(seed)
    d = d + rng.normal(0.0, noise, d.shape)
    d[rng.random(d.shape) < dropout] = np.nan
    return d


def wall_line(p, q):
    """(ρ, θ) of the line through p and q, ρ ≥ 0."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    n = np.array([-(q - p)[1], (q - p)[0]]) / np.linalg.norm(q - p)
    rho = float(p @ n)
    if rho < 0:
        rho, n = -rho, -n
    return rho, float(np.arctan2(n[1], n[0]))


def ang_diff(a, b):
    return abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def test_corner_gives_two_segments_on_the_two_walls():
    starts, ends = [[-5.0, 2.0], [1.5, -5.0]], [[1.5, 2.0], [1.5, 2.0]]
    segs = extract_laser_segments(scan(starts, ends, noise=0.01), ANGLES, np.zeros(3),
                                  LaserSegmentConfig())
    assert len(segs) == 2
    assert np.all(segs.rho >= 0)
    got = sorted(zip(segs.rho, segs.theta, strict=True))
    assert got[0][0] == pytest.approx(1.5, abs=0.01) and ang_diff(got[0][1], 0.0) < np.deg2rad(1)
    assert got[1][0] == pytest.approx(2.0, abs=0.01)
    assert ang_diff(got[1][1], np.pi / 2) < np.deg2rad(1)
    # the endpoints meet near the corner
    corner = np.array([1.5, 2.0])
    near = np.min(np.linalg.norm(np.vstack([segs.start, segs.end]) - corner, axis=1))
    assert near < 0.1


def test_noisy_oblique_wall_is_one_accurate_segment():
    p, q = np.array([3.0, -4.0]), np.array([1.0, 4.0])
    segs = extract_laser_segments(scan([p], [q], noise=0.01, seed=3), ANGLES, np.zeros(3),
                                  LaserSegmentConfig())
    assert len(segs) == 1
    rho, theta = wall_line(p, q)
    assert segs.rho[0] == pytest.approx(rho, abs=0.01)
    assert ang_diff(segs.theta[0], theta) < np.deg2rad(0.5)
    assert segs.k[0] > 100
    t = segs.t_rho[0]
    assert t[0] < t[1] < 0 < t[2] < t[3]  # a proper centred trapezoid
    # eq. 4: tθ from tρ and the length
    length = segs.lengths[0]
    assert segs.t_theta[0, 3] == pytest.approx(np.arctan(2 * t[3] / length))


def test_dropouts_do_not_split_but_a_gap_in_the_wall_does():
    cfg = LaserSegmentConfig()
    one = extract_laser_segments(scan([[2.0, -3.0]], [[2.0, 3.0]], noise=0.01, dropout=0.05),
                                 ANGLES, np.zeros(3), cfg)
    assert len(one) == 1
    # two collinear pieces with a 0.6 m doorway, and a wall behind it
    starts, ends = [[2.0, -3.0], [2.0, 0.3], [4.0, -1.0]], [[2.0, -0.3], [2.0, 3.0], [4.0, 1.0]]
    segs = extract_laser_segments(scan(starts, ends, noise=0.01), ANGLES, np.zeros(3), cfg)
    assert len(segs) == 3
    assert np.sum(np.abs(segs.rho - 2.0) < 0.02) == 2
    assert np.sum(np.abs(segs.rho - 4.0) < 0.03) == 1


def test_a_doorway_into_open_space_is_not_bridged():
    # a 0.6 m doorway 5 m away with nothing behind it within range: the beams through it
    # return nothing, and the two wall pieces must stay two segments (the opening spans
    # less than the breakpoint angle λ, so only the missing returns reveal it)
    starts, ends = [[5.0, -3.0], [5.0, 0.3]], [[5.0, -0.3], [5.0, 3.0]]
    segs = extract_laser_segments(scan(starts, ends, noise=0.01), ANGLES, np.zeros(3),
                                  LaserSegmentConfig())
    assert len(segs) == 2
    ys = np.sort(np.concatenate([segs.start[:, 1], segs.end[:, 1]]))
    assert ys[1] < -0.2 and ys[2] > 0.2  # no segment spans the opening


def test_short_pieces_and_invalid_ranges_give_nothing():
    cfg = LaserSegmentConfig()
    short = scan([[2.0, -0.1]], [[2.0, 0.1]], noise=0.005)  # 0.2 m < min_length
    assert len(extract_laser_segments(short, ANGLES, np.zeros(3), cfg)) == 0
    assert len(extract_laser_segments(np.full(181, np.nan), ANGLES, np.zeros(3), cfg)) == 0
    assert len(extract_laser_segments(np.full(181, np.inf), ANGLES, np.zeros(3), cfg)) == 0


def test_segments_are_in_base_link_for_a_mounted_laser():
    mount = np.array([0.3, -0.1, 0.4])
    # a wall in base_link at x = 2.5; the scan sees it from the mount
    p, q = np.array([2.5, -4.0]), np.array([2.5, 4.0])
    segs = extract_laser_segments(scan([p], [q], pose=mount, noise=0.005), ANGLES, mount,
                                  LaserSegmentConfig(), stamp_ns=123)
    assert len(segs) == 1
    assert segs.rho[0] == pytest.approx(2.5, abs=0.01)
    assert ang_diff(segs.theta[0], 0.0) < np.deg2rad(0.5)
    assert segs.oldest_ns[0] == 123


def test_support_holds_the_true_line_on_noisy_walls():
    rng = np.random.default_rng(42)
    cfg = LaserSegmentConfig()
    inside = total = 0
    for trial in range(150):
        # a random wall 1-6 m away, seen at a random angle, partly to the side
        rho, theta = rng.uniform(1.0, 6.0), rng.uniform(-1.2, 1.2)
        n, u = np.array([np.cos(theta), np.sin(theta)]), np.array([-np.sin(theta), np.cos(theta)])
        a, b = np.sort(rng.uniform(-5.0, 5.0, 2))
        if b - a < 1.0:
            continue
        p, q = rho * n + a * u, rho * n + b * u
        segs = extract_laser_segments(scan([p], [q], noise=0.01, seed=trial), ANGLES,
                                      np.zeros(3), cfg)
        good = (np.abs(segs.rho - rho) < 0.1) & (ang_diff(segs.theta, theta) < np.deg2rad(3))
        for i in np.flatnonzero(good):
            total += 1
            inside += fuzzy.membership(segs.t_rho[i], rho - segs.rho[i]) > 0
    assert total > 80
    assert inside / total >= 0.9


def test_a_scan_in_reverse_beam_order_gives_the_same_segments():
    starts, ends = [[-5.0, 2.0], [1.5, -5.0]], [[1.5, 2.0], [1.5, 2.0]]
    r = scan(starts, ends, noise=0.01, seed=4)
    cfg = LaserSegmentConfig()
    fwd = extract_laser_segments(r, ANGLES, np.zeros(3), cfg)
    rev = extract_laser_segments(r[::-1], ANGLES[::-1], np.zeros(3), cfg)
    assert len(fwd) == len(rev) == 2
    assert np.allclose(np.sort(fwd.rho), np.sort(rev.rho), atol=1e-3)
