"""The compiled fusion kernels equal the numpy functions of fusion.py to the last bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fuzzyseg_cli import fusion, fuzzy
from fuzzyseg_cli.config import FusionConfig
from fuzzyseg_cli.records import FuzzySegments, Sensor


def random_segments(rng: np.random.Generator, n: int) -> FuzzySegments:
    """``n`` short segments on a few nearby walls (many collinear pairs, some flipped
    normals, lines through the origin), mixed sources and k."""
    walls = rng.uniform(-np.pi, np.pi, 3)
    offsets = rng.uniform(-0.5, 3.0, 3)
    w = rng.integers(0, 3, n)
    theta = walls[w] + rng.normal(0, 0.03, n)
    rho = offsets[w] + rng.normal(0, 0.03, n)
    s0 = rng.uniform(-3, 3, n)
    s1 = s0 + rng.uniform(0.1, 1.5, n)
    nrm = np.stack([np.cos(theta), np.sin(theta)], 1)
    u = np.stack([-np.sin(theta), np.cos(theta)], 1)
    start = rho[:, None] * nrm + s0[:, None] * u
    end = rho[:, None] * nrm + s1[:, None] * u
    flip = rho < 0
    theta = np.where(flip, fuzzy.wrap_angle(theta + np.pi), theta)
    rho = np.abs(rho)
    t_rho = fuzzy.centred(rng.uniform(0.005, 0.05, n), rng.uniform(0.01, 0.12, n))
    t_theta = fusion.theta_from_rho(t_rho, np.linalg.norm(end - start, axis=1))
    k = rng.integers(2, 60, n).astype(np.int64)
    source = np.where(rng.random(n) < 0.6, Sensor.LASER, Sensor.SONAR).astype(np.int8)
    return FuzzySegments(rho, theta, t_rho, t_theta, start, end, k, source,
                         rng.integers(0, 10**9, n).astype(np.int64))


def assert_same(a: FuzzySegments, b: FuzzySegments) -> None:
    for f in ("rho", "theta", "t_rho", "t_theta", "start", "end", "k", "source", "oldest_ns"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and np.array_equal(x, y), f


@pytest.mark.parametrize("laser_dominates", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_scored_pairs_and_fused_pairs_equal_numpy(seed: int, laser_dominates: bool) -> None:
    rng = np.random.default_rng(seed)
    cfg = dataclasses.replace(FusionConfig(), laser_dominates=laser_dominates)
    segs = random_segments(rng, 40)
    active = rng.random(40) < 0.5
    for act in (None, active):
        p0, s0 = fusion._scored_pairs(segs, cfg, act)
        p1, s1 = fusion._scored_pairs_compiled(segs, cfg, act)
        assert len(p0) > 5  # the inputs do have collinear pairs
        assert np.array_equal(p0, p1) and np.array_equal(s0, s1)
    I, J = p0[:, 0], p0[:, 1]
    assert_same(fusion._fuse_pairs(segs, I, J, cfg), fusion._fuse_pairs_compiled(segs, I, J, cfg))


@pytest.mark.parametrize("seed", range(4))
def test_fuse_all_and_the_local_map_equal_numpy(seed: int, monkeypatch) -> None:
    rng = np.random.default_rng(100 + seed)
    cfg = FusionConfig()
    batches = [random_segments(rng, int(rng.integers(0, 25))) for _ in range(8)]
    out = {}
    for compiled in (False, True):
        monkeypatch.setattr(fusion, "COMPILED", compiled)
        lm = fusion.LocalMap(cfg)
        seen = []
        for i, b in enumerate(batches):
            lm.insert(b, 0.3 * i)
            seen.append(lm.observations(np.array([0.1 * i, 0.0, 0.05 * i])))
        out[compiled] = (fusion.fuse_all(FuzzySegments.concat(batches), cfg), lm.segments, seen)
    assert_same(out[False][0], out[True][0])
    assert_same(out[False][1], out[True][1])
    for a, b in zip(out[False][2], out[True][2], strict=True):
        assert_same(a, b)
    assert len(out[True][0]) < sum(len(b) for b in batches)  # something was fused
