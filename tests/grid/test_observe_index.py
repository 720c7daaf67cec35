"""The indexes of the sensor model give what a scan of everything gives: the windowed band
query (blocks) equals the scan of every segment's whole band, and the bucketed visibility
sweep finds the same (cell, segment) pairs as the brute force over every segment."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid import observe
from fuzzyseg_cli.grid.belief import PossibilityGrid
from fuzzyseg_cli.grid.observe import Observer, build_band_index
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.records import FuzzySegments, Sensor


def random_map(rng: np.random.Generator, n_clutter: int, w: float = 7.0, h: float = 5.0
               ) -> LineMap:
    """A box of walls with ``n_clutter`` random segments inside (walls, dark and glass)."""
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
    starts, ends = [corners], [np.roll(corners, -1, axis=0)]
    mid = rng.uniform([0.3, 0.3], [w - 0.3, h - 0.3], (n_clutter, 2))
    ang = rng.uniform(0, math.pi, n_clutter)
    half = rng.uniform(0.05, 1.0, n_clutter)[:, None]
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1) * half
    starts.append(mid - d)
    ends.append(mid + d)
    mats = ["wall"] * 4 + list(rng.choice(["wall", "wall", "dark", "glass"], n_clutter))
    return LineMap(np.concatenate(starts), np.concatenate(ends), np.array(mats))


def random_segments(rng: np.random.Generator, n: int, source: int) -> FuzzySegments:
    rho = rng.uniform(0.3, 4.0, n)
    theta = rng.uniform(-math.pi, math.pi, n)
    nrm = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    u = np.stack([-nrm[:, 1], nrm[:, 0]], axis=1)
    foot = rho[:, None] * nrm
    a, b = rng.uniform(-1.5, 0.0, n)[:, None], rng.uniform(0.0, 1.5, n)[:, None]
    tr = np.sort(rng.uniform(-0.08, 0.08, (n, 4)), axis=1)
    tt = np.sort(rng.uniform(-0.05, 0.05, (n, 4)), axis=1)
    return FuzzySegments(rho, theta, tr, tt, foot + a * u, foot + b * u, np.full(n, 50),
                         np.full(n, source, np.int8), np.zeros(n, np.int64))


def _observer(grid, line_map, cfg, block):  # noqa: ANN001, ANN202
    ob = Observer(grid, line_map, cfg)
    for kind, rng_ in (("laser", cfg.laser_range), ("sonar", cfg.sonar_range)):
        band = build_band_index(grid, line_map, cfg, kind, rng_, block)
        ob._bands[kind] = band
        ob._band_arrays[kind] = band.arrays()
    return ob


def _by_cell(sm) -> list[np.ndarray]:  # noqa: ANN001
    order = np.argsort(sm.cells)
    return [sm.cells[order]] + [getattr(sm, f)[order] for f in (
        "height", "heading", "core", "support", "low", "height2", "heading2", "core2",
        "support2")]


@pytest.mark.parametrize("belief", ["paper", "hypotheses"])
@pytest.mark.parametrize("seed", range(4))
def test_windowed_band_query_equals_the_full_scan(belief: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    cfg = dataclasses.replace(GridConfig(), belief=belief)
    line_map = random_map(rng, 12)
    grid = PossibilityGrid.ignorance(line_map, cfg)
    grid.offset_x[:] = rng.uniform(-0.5, 0.5, grid.shape)
    grid.offset_y[:] = rng.uniform(-0.5, 0.5, grid.shape)
    blocked = _observer(grid, line_map, cfg, observe.BLOCK)
    full = _observer(grid, line_map, cfg, 10**6)  # one block: every segment's whole band
    rows, cols = grid.shape
    touched = 0
    for source in (Sensor.LASER, Sensor.SONAR):
        segs = random_segments(rng, 6, source)
        for i in range(len(segs)):
            for _ in range(4):
                r0, r1 = np.sort(rng.integers(0, rows + 1, 2))
                c0, c1 = np.sort(rng.integers(0, cols + 1, 2))
                window = (int(r0), int(r1), int(c0), int(c1))
                for g in (grid, None):
                    a, b = blocked.model(segs, i, window, g), full.model(segs, i, window, g)
                    assert a.floor == b.floor
                    for x, y in zip(_by_cell(a), _by_cell(b), strict=True):
                        assert x.dtype == y.dtype and np.array_equal(x, y)
                    touched += len(a.cells)
            # the whole grid, and the whole grid against any window's share of it
            whole = blocked.model(segs, i, None, grid)
            assert np.array_equal(np.sort(whole.cells),
                                  np.sort(full.model(segs, i, None, grid).cells))
    assert touched > 0


@pytest.mark.parametrize("seed", range(4))
def test_bucketed_visibility_finds_the_brute_force_pairs(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    cfg = GridConfig()
    # seed 3: dense clutter (buckets of many segments, most hidden behind nearer ones)
    n = 1500 if seed == 3 else int(rng.integers(20, 300))
    line_map = random_map(rng, n, w=9.0, h=6.0)
    grid = PossibilityGrid.ignorance(line_map, cfg)
    rows, cols = grid.shape
    mats = line_map.materials
    target = np.isin(mats, observe.LASER_TARGETS)
    occluder = np.isin(mats, observe.LASER_OCCLUDERS)
    for max_range in (2.0, 8.5):
        args = (grid.origin[0], grid.origin[1], grid.cell_size, rows, cols, line_map.starts,
                line_map.ends, occluder, target, max_range, int(cfg.visibility_bins),
                rows * cols * 64)
        brute = observe._visibility(*args)
        for bucket in (3, 16, 32):
            fast = observe._visibility_buckets(*args, bucket)
            assert brute[2] and fast[2]
            assert len(brute[0]) > 0
            assert np.array_equal(brute[0], fast[0]) and np.array_equal(brute[1], fast[1])


def test_dilation_and_collinear_candidates_match_the_plain_forms() -> None:
    from scipy import ndimage

    from fuzzyseg_cli.geometry import line_from_endpoints

    rng = np.random.default_rng(7)
    rows, cols, n_seg = 40, 50, 30
    cells = rng.integers(0, rows * cols, 400).astype(np.int32)
    segs = rng.integers(0, n_seg, 400).astype(np.int32)
    keep = np.unique(segs.astype(np.int64) * rows * cols + cells, return_index=True)[1]
    cells, segs = cells[keep], segs[keep]
    radius = 2.6
    got_c, got_s = observe._dilate_visibility(cells, segs, rows, cols, n_seg, radius)
    r = int(radius)
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    disc = xx * xx + yy * yy <= radius * radius
    want_c, want_s = [], []
    for j in range(n_seg):
        mask = np.zeros((rows, cols), bool)
        mask.flat[cells[segs == j]] = True
        idx = np.flatnonzero(ndimage.binary_dilation(mask, structure=disc))
        want_c.append(idx)
        want_s.append(np.full(len(idx), j))
    assert np.array_equal(got_c, np.concatenate(want_c))
    assert np.array_equal(got_s, np.concatenate(want_s))
    # the collinear candidates hold every pair the exact test keeps
    line_map = random_map(rng, 200)
    starts = np.concatenate([line_map.starts, line_map.starts + [[0.5, 0.0]]])
    ends = np.concatenate([line_map.ends, line_map.ends + [[0.5, 0.0]]])  # shifted copies
    p, phi = line_from_endpoints(starts, ends)
    mid = 0.5 * (starts + ends)
    d = ends - starts
    length = np.linalg.norm(d, axis=1)
    unit = d / length[:, None]
    # with a gap wider than the map, every collinear segment is reachable
    beg, near = observe._collinear_candidates(phi, p, mid, starts, ends, unit, length, 0.15,
                                              math.radians(5.0), 1e6)
    for j in range(len(phi)):
        dphi = np.abs(np.angle(np.exp(2j * (phi - phi[j])))) / 2
        off = np.abs(mid @ np.array([np.cos(phi[j]), np.sin(phi[j])]) - p[j])
        same = (off < 0.15) & (dphi < math.radians(5.0))
        same[j] = False
        assert set(np.nonzero(same)[0]) <= set(near[beg[j]:beg[j + 1]].tolist())


def _plain_collinear_extents(line_map, p, phi, gap, offset, angle):  # noqa: ANN001, ANN202
    """collinear_extents as first written: every segment against every other one."""
    d = line_map.ends - line_map.starts
    length = np.linalg.norm(d, axis=1)
    unit = d / np.maximum(length, 1e-12)[:, None]
    start = np.array(line_map.starts, dtype=float)
    lo, hi = np.zeros(len(length)), length.copy()
    mid = 0.5 * (line_map.starts + line_map.ends)
    for j in range(len(length)):
        dphi = np.abs(np.angle(np.exp(2j * (phi - phi[j])))) / 2
        off = np.abs(mid @ np.array([np.cos(phi[j]), np.sin(phi[j])]) - p[j])
        same = (off < offset) & (dphi < angle)
        same[j] = False
        ks = np.nonzero(same)[0]
        if len(ks) == 0:
            continue
        ta = (line_map.starts[ks] - start[j]) @ unit[j]
        tb = (line_map.ends[ks] - start[j]) @ unit[j]
        k_lo, k_hi = np.minimum(ta, tb), np.maximum(ta, tb)
        changed = True
        while changed:
            changed = False
            near = (k_lo <= hi[j] + gap) & (k_hi >= lo[j] - gap)
            if near.any():
                new_lo, new_hi = min(lo[j], k_lo[near].min()), max(hi[j], k_hi[near].max())
                if new_lo < lo[j] or new_hi > hi[j]:
                    lo[j], hi[j], changed = new_lo, new_hi, True
    return start + lo[:, None] * unit, unit, hi - lo


@pytest.mark.parametrize("seed", range(3))
def test_collinear_extents_equal_the_all_pairs_form(seed: int) -> None:
    from fuzzyseg_cli.geometry import line_from_endpoints

    rng = np.random.default_rng(seed)
    base = random_map(rng, 60)
    # walls cut into collinear pieces with gaps, plus the clutter
    cut = []
    for s, e in zip(base.starts, base.ends, strict=True):
        ts = np.sort(rng.uniform(0, 1, 6))
        cut += [(s + (e - s) * ts[i], s + (e - s) * ts[i + 1]) for i in range(0, 6, 2)]
    starts = np.array([a for a, _ in cut])
    ends = np.array([b for _, b in cut])
    line_map = LineMap(starts, ends, np.array(["wall"] * len(cut)))
    p, phi = line_from_endpoints(starts, ends)
    for gap, offset, ang in ((1.2, 0.15, 5.0), (0.3, 0.03, 1.0), (5.0, 1.0, 60.0)):
        got = observe.collinear_extents(line_map, p, phi, gap, offset, math.radians(ang))
        want = _plain_collinear_extents(line_map, p, phi, gap, offset, math.radians(ang))
        for x, y in zip(got, want, strict=True):
            assert np.array_equal(x, y)
        assert (got[2] > np.linalg.norm(ends - starts, axis=1) + 1e-9).any()


def test_compiled_collinear_growth_agrees_with_the_exact_form() -> None:
    from fuzzyseg_cli.geometry import line_from_endpoints

    rng = np.random.default_rng(5)
    base = random_map(rng, 80)
    cut = []
    for s, e in zip(base.starts, base.ends, strict=True):
        ts = np.sort(rng.uniform(0, 1, 6))
        cut += [(s + (e - s) * ts[i], s + (e - s) * ts[i + 1]) for i in range(0, 6, 2)]
    starts = np.array([a for a, _ in cut])
    ends = np.array([b for _, b in cut])
    line_map = LineMap(starts, ends, np.array(["wall"] * len(cut)))
    p, phi = line_from_endpoints(starts, ends)
    want = observe.collinear_extents(line_map, p, phi, 1.2, 0.15, math.radians(5.0))
    d = ends - starts
    length = np.linalg.norm(d, axis=1)
    unit = d / length[:, None]
    lo, hi = observe._collinear_growth(phi, p, 0.5 * (starts + ends), starts, ends, unit, length,
                                       0.15, math.radians(5.0), 1.2)
    assert np.allclose(hi - lo, want[2], rtol=0, atol=1e-9)
    assert np.allclose(starts + lo[:, None] * unit, want[0], rtol=0, atol=1e-9)
