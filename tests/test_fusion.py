"""Fusion of fuzzy segments (docs/method.md §4): collinearity, eq. 11-12, the local map."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzyseg_cli import fuzzy
from fuzzyseg_cli.config import FusionConfig, LaserSegmentConfig
from fuzzyseg_cli.fusion import (
    LocalMap,
    collinear_pairs,
    fuse_all,
    fuse_pair,
    line_map_to_segments,
    segments_to_line_map,
)
from fuzzyseg_cli.geometry import point_line_distance
from fuzzyseg_cli.records import FuzzySegments, Sensor
from fuzzyseg_cli.segments.fit import fuzzy_segment_from_points

CFG = FusionConfig()
T3 = fuzzy.centred(0.01, 0.025)  # dead reckoning of ~0.5 m travel (eq. 7), as in the local map


def wall_segment(p, q, noise=0.01, n=60, rng=None, source=Sensor.LASER, stamp=0, t_extra=T3):
    """A fuzzy segment fitted to ``n`` noisy points between ``p`` and ``q``."""
    rng = rng or np.random.default_rng(0)
    p, q = np.asarray(p, float), np.asarray(q, float)
    s = np.linspace(0, 1, n)[:, None]
    d = q - p
    normal = np.array([-d[1], d[0]]) / np.hypot(*d)
    pts = p + s * d + rng.normal(0, noise, (n, 1)) * normal
    return fuzzy_segment_from_points(pts, t_extra, LaserSegmentConfig(), source, stamp)


def cat(*segs):
    return FuzzySegments.concat(list(segs))


def test_two_noisy_halves_of_one_wall_fuse_into_one_spanning_both():
    rng = np.random.default_rng(1)
    a = wall_segment((0.0, 2.0), (2.0, 2.0), rng=rng)
    b = wall_segment((2.1, 2.0), (4.0, 2.0), rng=rng)
    segs = cat(a, b)
    assert collinear_pairs(segs, CFG).tolist() == [[0, 1]]
    f = fuse_pair(segs, 0, 1, CFG)
    assert len(f) == 1
    xs = sorted([f.start[0, 0], f.end[0, 0]])
    assert xs[0] == pytest.approx(0.0, abs=0.03) and xs[1] == pytest.approx(4.0, abs=0.03)
    lo, hi = sorted([a.rho[0], b.rho[0]])
    assert lo - 1e-9 <= f.rho[0] <= hi + 1e-9
    tlo, thi = sorted([a.theta[0], b.theta[0]])
    assert tlo - 1e-9 <= f.theta[0] <= thi + 1e-9
    assert f.k[0] == min(a.k[0] + b.k[0], CFG.k_cap)
    # the longer segment is better oriented (eq. 4)
    assert f.t_theta[0, 3] < min(a.t_theta[0, 3], b.t_theta[0, 3])


def test_perpendicular_parallel_offset_and_distant_segments_do_not_fuse():
    a = wall_segment((0.0, 0.0), (2.0, 0.0))
    perpendicular = wall_segment((1.0, 0.1), (1.0, 2.0))
    parallel = wall_segment((0.0, 0.3), (2.0, 0.3))
    far = wall_segment((4.0, 0.0), (6.0, 0.0))
    segs = cat(a, perpendicular, parallel, far)
    assert len(collinear_pairs(segs, CFG)) == 0
    assert len(fuse_all(segs, CFG)) == 4


def test_theta_and_theta_plus_pi_near_the_origin_fuse_into_the_right_line():
    # y = +3 mm (θ = +π/2, ρ = 0.003) and y = −2 mm (θ = −π/2, ρ = 0.002): the same wall
    a = wall_segment((-2.0, 0.003), (-0.2, 0.003), noise=0.002)
    b = wall_segment((0.2, -0.002), (2.0, -0.002), noise=0.002)
    assert np.sign(np.sin(a.theta[0])) != np.sign(np.sin(b.theta[0]))
    segs = cat(a, b)
    assert collinear_pairs(segs, CFG).tolist() == [[0, 1]]
    f = fuse_pair(segs, 0, 1, CFG)
    assert f.rho[0] >= 0 and f.rho[0] < 0.005
    assert abs(np.cos(f.theta[0])) < 0.01  # normal along ±y
    ends = np.vstack([a.start, a.end, b.start, b.end])
    assert np.all(np.abs(point_line_distance(ends, f.rho[0], f.theta[0])) < 0.006)
    assert f.lengths[0] == pytest.approx(4.0, abs=0.05)


def test_fusing_disagreeing_segments_does_not_shrink_t_rho():
    a = wall_segment((0.0, 1.0), (2.0, 1.0), noise=0.0)
    b_same = wall_segment((1.0, 1.0), (3.0, 1.0), noise=0.0)
    b_off = wall_segment((1.0, 1.02), (3.0, 1.02), noise=0.0)
    same = fuse_pair(cat(a, b_same), 0, 1, CFG)
    assert np.allclose(same.t_rho[0], a.t_rho[0], atol=1e-6)  # agreement: no widening
    segs = cat(a, b_off)
    assert collinear_pairs(segs, CFG).tolist() == [[0, 1]]
    off = fuse_pair(segs, 0, 1, CFG)
    for t in (a.t_rho[0], b_off.t_rho[0]):
        assert off.t_rho[0, 3] > t[3] and off.t_rho[0, 2] > t[2]
    # widened by the gain times 2·w1·w2 times the 2 cm between the lines
    w = a.k[0] / (a.k[0] + b_off.k[0])
    widen = CFG.widen_gain * 2 * w * (1 - w) * 0.02
    assert off.t_rho[0, 3] - a.t_rho[0, 3] == pytest.approx(widen, abs=1e-3)
    # a precise laser segment and a vague one: never below the more precise of the two
    vague = wall_segment((1.0, 1.01), (3.0, 1.01), noise=0.0, t_extra=fuzzy.centred(0.05, 0.1))
    f = fuse_pair(cat(a, vague), 0, 1, CFG)
    assert f.t_rho[0, 3] >= min(a.t_rho[0, 3], vague.t_rho[0, 3])


def test_source_is_laser_if_either_is_and_oldest_stamp_is_kept():
    a = wall_segment((0.0, 1.0), (2.0, 1.0), source=Sensor.SONAR, stamp=50)
    b = wall_segment((1.5, 1.0), (3.0, 1.0), source=Sensor.LASER, stamp=20)
    c = wall_segment((2.5, 1.0), (4.0, 1.0), source=Sensor.SONAR, stamp=70)
    f = fuse_pair(cat(a, b), 0, 1, CFG)
    assert f.source[0] == Sensor.LASER and f.oldest_ns[0] == 20
    g = fuse_pair(cat(a, c), 0, 1, CFG)
    assert g.source[0] == Sensor.SONAR and g.oldest_ns[0] == 50


def test_fuse_all_terminates_and_leaves_no_collinear_pair():
    rng = np.random.default_rng(7)
    walls = [((0, 0), (6, 0)), ((6, 0), (6, 4)), ((6, 4), (0, 4)), ((0, 4), (0, 0)),
             ((2, 1.5), (4, 1.5))]
    parts = []
    for p, q in walls:
        p, q = np.array(p, float), np.array(q, float)
        for _ in range(12):  # overlapping pieces, as from successive scans
            s0, s1 = np.sort(rng.uniform(0.05, 0.95, 2))
            if s1 - s0 < 0.15:
                continue
            parts.append(wall_segment(p + s0 * (q - p), p + s1 * (q - p), rng=rng))
    segs = FuzzySegments.concat(parts)
    out = fuse_all(segs, CFG)
    assert len(collinear_pairs(out, CFG)) == 0
    assert len(walls) <= len(out) <= 2 * len(walls)
    assert out.k.max() <= CFG.k_cap


def test_local_map_marks_new_evidence_once_and_only_once():
    lm = LocalMap(CFG)
    lm.insert(wall_segment((0.0, 1.0), (2.0, 1.0)), 0.0)
    assert len(lm.observations(np.zeros(3))) == 1
    assert len(lm.observations(np.zeros(3))) == 0  # same evidence is not handed out twice
    lm.insert(FuzzySegments.empty(), 0.1)
    assert len(lm.observations(np.zeros(3))) == 0
    # a new wall elsewhere: only it is new evidence
    lm.insert(wall_segment((3.0, -1.0), (3.0, 1.0)), 0.2)
    obs = lm.observations(np.zeros(3))
    assert len(obs) == 1 and obs.rho[0] == pytest.approx(3.0, abs=0.02)
    # more of the first wall: the fused segment is new evidence, spanning both pieces
    lm.insert(wall_segment((1.5, 1.0), (2.8, 1.0)), 0.3)
    assert len(lm.segments) == 2
    obs = lm.observations(np.zeros(3))
    assert len(obs) == 1 and obs.lengths[0] == pytest.approx(2.8, abs=0.05)
    assert len(lm.observations(np.zeros(3))) == 0


def test_observations_are_in_base_link_at_the_given_pose():
    lm = LocalMap(CFG)
    lm.insert(wall_segment((2.0, -1.0), (2.0, 1.0), noise=0.0), 0.0)
    obs = lm.observations(np.array([1.0, 0.5, np.pi / 2]))  # robot at (1, 0.5) facing +y
    # the wall x = 2 is 1 m to the robot's right: normal along −y of base_link
    assert obs.rho[0] == pytest.approx(1.0, abs=1e-6)
    assert np.sin(obs.theta[0]) == pytest.approx(-1.0, abs=1e-6)
    assert np.allclose(lm.segments.rho, 2.0, atol=1e-6)  # the map itself stays in odom


def test_inflation_grows_with_travel_and_stale_segments_drop():
    lm = LocalMap(CFG)
    seg = wall_segment((0.0, 1.0), (2.0, 1.0))
    lm.insert(seg, 10.0)
    t0 = lm.segments.t_rho[0].copy()
    th0 = lm.segments.t_theta[0].copy()
    lm.insert(FuzzySegments.empty(), 11.0)
    t1 = lm.segments.t_rho[0].copy()
    assert t1[3] - t0[3] == pytest.approx(CFG.inflate_support_per_m, rel=1e-6)
    assert t1[2] - t0[2] == pytest.approx(CFG.inflate_core_per_m, rel=1e-6)
    assert lm.segments.t_theta[0, 3] > th0[3]  # tθ recomputed by eq. 4
    lm.insert(FuzzySegments.empty(), 13.0)
    assert lm.segments.t_rho[0, 3] > t1[3]
    lm.insert(FuzzySegments.empty(), 10.0 + CFG.max_travel + 0.5)
    assert len(lm.segments) == 0


def test_line_map_round_trip_keeps_fuzzy_fields_and_materials():
    segs = cat(wall_segment((0.0, 1.0), (2.0, 1.0)),
               wall_segment((3.0, -1.0), (3.0, 1.0), source=Sensor.SONAR))
    m = segments_to_line_map(segs)
    assert m.is_fuzzy and list(m.materials) == ["wall", "glass"]
    back = line_map_to_segments(m)
    assert np.allclose(back.rho, segs.rho) and np.allclose(back.t_rho, segs.t_rho)
    assert list(back.source) == [Sensor.LASER, Sensor.SONAR]


def test_sonar_confirms_a_laser_segment_without_moving_blurring_or_extending_it():
    laser = wall_segment((0.0, 1.0), (2.0, 1.0), noise=0.0)
    sonar = wall_segment((1.0, 1.05), (3.0, 1.05), noise=0.0, source=Sensor.SONAR,
                         t_extra=fuzzy.centred(0.1, 0.25))
    segs = cat(laser, sonar)
    assert collinear_pairs(segs, CFG).tolist() == [[0, 1]]
    f = fuse_pair(segs, 0, 1, CFG)
    assert f.source[0] == Sensor.LASER and f.k[0] == min(laser.k[0] + sonar.k[0], CFG.k_cap)
    assert f.rho[0] == pytest.approx(laser.rho[0], abs=1e-9)
    assert np.allclose(f.t_rho[0], laser.t_rho[0])
    assert sorted([f.start[0, 0], f.end[0, 0]]) == pytest.approx([0.0, 2.0], abs=1e-6)
    # the paper's plain rule (option off): k-weighted line, ends from all four endpoints
    import dataclasses
    plain = fuse_pair(segs, 0, 1, dataclasses.replace(CFG, laser_dominates=False))
    assert laser.rho[0] < plain.rho[0] < sonar.rho[0]
    assert max(plain.start[0, 0], plain.end[0, 0]) == pytest.approx(3.0, abs=1e-6)


def test_global_map_of_a_short_simulated_log_lies_on_the_true_walls(tmp_path):
    import dataclasses

    from fuzzyseg_cli.config import Config
    from fuzzyseg_cli.errors import FuzzysegError
    from fuzzyseg_cli.fusion import build_global_map
    from fuzzyseg_cli.records import PoseTrack
    from fuzzyseg_cli.sim.simulate import simulate
    from fuzzyseg_cli.sim.worlds import load_world

    cfg = Config()
    cfg.sim = dataclasses.replace(cfg.sim, duration=20.0, seed=1)
    world = load_world("office")
    log = simulate(world, cfg.sim)
    m = build_global_map(log, log.ground_truth, cfg)
    assert m.is_fuzzy and len(m) >= 5
    assert set(m.materials) <= {"wall", "glass"}
    assert np.all(m.t_rho[:, 3] >= m.t_rho[:, 2]) and np.all(m.k >= cfg.fusion.global_min_k)
    # every fused point (every 5 cm) within 10 cm of a true wall: nearly all the length
    near, total = 0, 0
    for p, q in zip(m.starts, m.ends, strict=True):
        s = np.linspace(0, 1, max(int(np.linalg.norm(q - p) / 0.05), 2))[:, None]
        pts = p + s * (q - p)
        a, b = world.starts[None], world.ends[None]
        d = b - a
        t = np.clip(((pts[:, None] - a) * d).sum(2) / (d * d).sum(2), 0, 1)
        dist = np.linalg.norm(pts[:, None] - (a + t[..., None] * d), axis=2).min(1)
        near += (dist < 0.10).sum()
        total += len(pts)
    assert near / total > 0.9
    with pytest.raises(FuzzysegError):
        build_global_map(log, PoseTrack(np.zeros(1, np.int64), np.zeros((1, 3))), cfg)


def test_global_map_keeps_a_window_pane_that_continues_a_laser_wall():
    # a wall y = 0 for x in [0, 3] (laser) continued by a glass pane x in [3, 5] (sonar only):
    # the sonar trace covering both must survive as glass along the pane only
    from fuzzyseg_cli.fusion import _clip_by_laser

    rng = np.random.default_rng(3)
    laser = wall_segment((0.0, 0.0), (3.0, 0.0), rng=rng)
    sonar = wall_segment((1.0, 0.0), (5.0, 0.0), noise=0.03, n=40, rng=rng, source=Sensor.SONAR)
    # the joint fusion (laser dominates) drops the pane: one laser segment ending at x = 3
    joint = fuse_all(cat(laser, sonar), CFG)
    assert len(joint) == 1 and max(joint.start[0, 0], joint.end[0, 0]) < 3.1
    glass = _clip_by_laser(sonar, laser, CFG)
    assert len(glass) == 1 and np.all(glass.source == Sensor.SONAR)
    xs = sorted([glass.start[0, 0], glass.end[0, 0]])
    assert xs == pytest.approx([3.0 + CFG.global_sonar_margin, 5.0], abs=0.05)
    assert 0 < glass.k[0] < sonar.k[0]
    # a parallel laser wall 1 m away covers nothing of it
    other = wall_segment((0.0, 1.0), (5.0, 1.0), rng=rng)
    assert len(_clip_by_laser(sonar, other, CFG)) == 1
