"""The grid stages follow the active window (predict, update, estimate, active_window):
on random beliefs, sequences of cycles give the same grids and estimates to the digit as
the whole-grid stages they replace (tests/grid/reference_whole_grid), for both beliefs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_whole_grid import active_window as whole_window
from reference_whole_grid import estimate as whole_estimate
from reference_whole_grid import predict as whole_predict
from reference_whole_grid import update as whole_update

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid.belief import FULL, PossibilityGrid, active_window
from fuzzyseg_cli.grid.estimate import estimate, heading_interval
from fuzzyseg_cli.grid.observe import SensorModel
from fuzzyseg_cli.grid.predict import predict
from fuzzyseg_cli.grid.update import update

ARRAYS = ("height", "heading", "core", "support", "bias", "offset_x", "offset_y", "height2")
SLOT2 = ("heading2", "core2", "support2")  # read only while height2 > 0


def _belief(rng: np.random.Generator, shape: tuple[int, int], lifted: bool) -> PossibilityGrid:
    """A belief at the floor outside a random rectangle, random inside it (one or two
    hypotheses per cell, some full heading sets), its highest cell 1."""
    rows, cols = shape
    f32 = np.float32
    g = PossibilityGrid(0.1, (-1.0, 2.0), np.full(shape, 1e-6, f32), np.zeros(shape, f32),
                        np.full(shape, FULL, f32), np.full(shape, FULL, f32),
                        np.full(shape, 1e-3, f32))
    g.core2[:] = rng.uniform(0, 1, shape)  # an empty slot's set: never read
    r0, c0 = rng.integers(0, rows - 8), rng.integers(0, cols - 8)
    r1, c1 = r0 + rng.integers(4, min(20, rows - r0)), c0 + rng.integers(4, min(20, cols - c0))
    sub = (slice(r0, r1), slice(c0, c1))
    n = (r1 - r0, c1 - c0)
    h = rng.uniform(0, 1, n) ** 3
    h[rng.uniform(0, 1, n) < 0.3] = 1e-6
    h.flat[rng.integers(h.size)] = 1.0
    g.height[sub] = h
    g.heading[sub] = rng.uniform(-math.pi, math.pi, n)
    core = rng.uniform(0, 0.4, n)
    core[rng.uniform(0, 1, n) < 0.15] = FULL
    g.core[sub] = core
    g.support[sub] = np.minimum(core + rng.uniform(0, 0.4, n), FULL)
    two = (rng.uniform(0, 1, n) < 0.3) & (core < FULL)
    g.height2[sub] = np.where(two, h * rng.uniform(0, 1, n), 0.0)
    g.heading2[sub] = g.heading[sub] + math.pi
    g.core2[sub] = np.where(two, 0.1, g.core2[sub])
    g.support2[sub] = np.where(two, 0.2, g.support2[sub])
    g.offset_x[sub] = rng.uniform(-0.5, 0.5, n)
    g.offset_y[sub] = rng.uniform(-0.5, 0.5, n)
    # a halo just below the window threshold (an update may lift it above), and cells at
    # the floor that were observed once (heading sets not yet widened back to full)
    halo = (slice(max(0, r0 - 3), r1 + 3), slice(max(0, c0 - 3), c1 + 3))
    ring = g.height[halo] <= 1e-6
    g.height[halo] = np.where(ring, rng.uniform(1e-3, 2e-3, ring.shape), g.height[halo])
    seen = rng.uniform(0, 1, shape) < 0.05
    seen[sub] = False
    g.core[seen] = rng.uniform(0, 0.5, int(seen.sum()))
    g.support[seen] = g.core[seen] + 0.1
    if lifted:  # a bias above the window threshold: the whole grid is live
        g.bias[sub] = rng.uniform(1e-3, 0.01, n)
    return g


def _model(rng: np.random.Generator, window: tuple[int, int, int, int], cols: int,
           two: bool) -> SensorModel:
    """An observation touching random cells of ``window`` once each."""
    r0, r1, c0, c1 = window
    cells = np.array([r * cols + c for r in range(r0, r1) for c in range(c0, c1)], np.int32)
    cells = np.sort(rng.choice(cells, size=max(1, len(cells) // 3), replace=False))
    m = len(cells)

    def f32(x: np.ndarray) -> np.ndarray:
        return np.asarray(x, np.float32)

    h = rng.uniform(0.2, 1.0, m)
    k = rng.uniform(0.02, 0.3, m)
    h2 = np.where(rng.uniform(0, 1, m) < 0.3, h * 0.5, 0.0) if two else np.zeros(m)
    return SensorModel(cells, f32(h), f32(rng.uniform(-math.pi, math.pi, m)), f32(k),
                       f32(k + 0.2), f32(rng.uniform(0, 0.05, m)), float(rng.uniform(0.2, 0.9)),
                       f32(h2), f32(rng.uniform(-math.pi, math.pi, m)), f32(np.full(m, 0.1)),
                       f32(np.full(m, 0.2)))


def _same(a: PossibilityGrid, b: PossibilityGrid) -> None:
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    full = a.height2 > 0
    for name in SLOT2:
        np.testing.assert_array_equal(getattr(a, name)[full], getattr(b, name)[full],
                                      err_msg=name)
    assert a.blur_debt == b.blur_debt


def _same_estimate(a, b) -> None:  # noqa: ANN001
    np.testing.assert_array_equal(a.pose, b.pose)
    assert a.reliability == b.reliability and a.converged == b.converged
    for name in ("box_x", "box_y", "box_theta"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def _cycles(seed: int, belief: str, lifted: bool, steps: int = 8) -> None:
    rng = np.random.default_rng(seed)
    config = dataclasses.replace(GridConfig(), belief=belief, blur_min=0.04)
    new = _belief(rng, (36, 44), lifted)
    old = new.copy()
    for step in range(steps):
        window = active_window(new, config.window_threshold, config.window_margin)
        assert window == whole_window(old, config.window_threshold, config.window_margin)
        delta = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1),
                          rng.uniform(-0.4, 0.4)])
        predict(new, delta, config, window)
        whole_predict.predict(old, delta, config, window)
        _same(new, old)
        for _ in range(3):  # several observations per cycle, each in its own window
            window = active_window(new, config.window_threshold, config.window_margin)
            assert window == whole_window(old, config.window_threshold, config.window_margin)
            model = _model(rng, window, new.shape[1], belief != "paper")
            assert (update(new, model, config, window)
                    == whole_update.update(old, model, config, window))
            _same(new, old)
        prior = None if step % 2 else np.array([rng.uniform(0, 3), rng.uniform(2, 5),
                                                rng.uniform(-3, 3)])
        _same_estimate(estimate(new, config, prior), whole_estimate.estimate(old, config, prior))


@pytest.mark.parametrize("belief", ["hypotheses", "paper"])
@pytest.mark.parametrize("lifted", [False, True])
def test_window_stages_equal_whole_grid(belief: str, lifted: bool) -> None:
    for seed in range(6):
        _cycles(seed, belief, lifted)


def test_large_blob_labelled_whole_grid_equal(monkeypatch: pytest.MonkeyPatch) -> None:
    """A blob past the flood fill's limit is labelled over the whole grid: same estimates."""
    import importlib

    monkeypatch.setattr(importlib.import_module("fuzzyseg_cli.grid.estimate"),
                        "_BLOB_FILL_MAX", 3)
    for seed in range(4):
        _cycles(seed, "hypotheses", False, steps=3)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), belief=st.sampled_from(["hypotheses", "paper"]),
       lifted=st.booleans())
def test_window_stages_equal_whole_grid_property(seed: int, belief: str, lifted: bool) -> None:
    _cycles(seed, belief, lifted, steps=5)


def test_window_reads_only_the_live_rectangle() -> None:
    """After the first cycle the window comes from the rectangle known to hold every live
    cell; a belief changed behind predict's and update's back is not seen (the grid says
    so: they keep that rectangle, code writing the arrays otherwise resets it)."""
    rng = np.random.default_rng(5)
    config = GridConfig()
    g = _belief(rng, (36, 44), lifted=False)
    first = active_window(g, config.window_threshold, config.window_margin)
    assert g.live is not None and first != (0, 36, 0, 44)
    g.height[0, 0] = 0.5  # outside the live rectangle
    assert active_window(g, config.window_threshold, config.window_margin) == first
    g.live = None
    assert active_window(g, config.window_threshold, config.window_margin)[0] == 0


def _interval_loop(centres: np.ndarray, half_widths: np.ndarray) -> tuple[float, float]:
    """heading_interval with the largest gap found by walking the bins (as it was)."""
    bins = 720
    if len(centres) == 0 or np.any(half_widths >= FULL - 1e-6):
        return -math.pi, math.pi
    step = 2 * math.pi / bins
    lo = np.floor((centres - half_widths + math.pi) / step).astype(np.int64)
    hi = np.floor((centres + half_widths + math.pi) / step).astype(np.int64)
    covered = np.zeros(bins, bool)
    for a, b in zip(lo, hi, strict=True):
        if b - a + 1 >= bins:
            return -math.pi, math.pi
        covered[np.arange(a, b + 1) % bins] = True
    if covered.all():
        return -math.pi, math.pi
    start0 = int(np.argmax(covered))
    rolled = np.roll(~covered, -start0)
    best_len, best_end, run = 0, 0, 0
    for i, f in enumerate(rolled):
        run = run + 1 if f else 0
        if run > best_len:
            best_len, best_end = run, i
    first_cov = ((best_end + start0) % bins + 1) % bins
    return -math.pi + first_cov * step, -math.pi + first_cov * step + (bins - best_len) * step


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8),
       width=st.sampled_from([0.05, 0.5, 1.5]), ties=st.booleans())
def test_heading_interval_equals_the_bin_walk(seed: int, n: int, width: float,
                                              ties: bool) -> None:
    rng = np.random.default_rng(seed)
    c = rng.uniform(-math.pi, math.pi, n)
    w = rng.uniform(0, width, n)
    if ties:  # equal gaps: the first largest one is kept
        c, w = np.round(c, 1), np.full(n, 0.2)
    assert heading_interval(c, w) == _interval_loop(c, w)


@pytest.mark.parametrize("belief", ["hypotheses", "paper"])
def test_window_sees_what_an_update_lifts_outside_the_live_cells(belief: str) -> None:
    """A cell just below the window threshold, in the window's margin, that an observation
    explains better than the peak rises above it (the normalisation, without a conflict
    large enough to lift every bias): the next window holds it."""
    config = dataclasses.replace(GridConfig(), belief=belief)
    shape = (30, 30)
    f32 = np.float32
    g = PossibilityGrid(0.1, (0.0, 0.0), np.full(shape, 1e-6, f32), np.zeros(shape, f32),
                        np.full(shape, FULL, f32), np.full(shape, FULL, f32),
                        np.full(shape, 1e-3, f32))
    for c, h in ((10, 1.0), (13, 0.001998)):
        g.height[10, c], g.core[10, c], g.support[10, c] = h, 0.1, 0.2
    thr, margin = config.window_threshold, config.window_margin
    window = active_window(g, thr, margin)
    assert window == (7, 14, 7, 14)
    one = np.ones(1, f32)
    model = SensorModel(np.array([10 * 30 + 13], np.int32), one, 0 * one, 0.1 * one,
                        0.2 * one, 0 * one, 0.9985)  # the peak unexplained: m = 0.9985
    assert update(g, model, config, window) == (0.9985, True)
    assert g.height[10, 13] > thr
    assert active_window(g, thr, margin) == whole_window(g, thr, margin) == (7, 14, 7, 17)


def _ignorance(rng: np.random.Generator, shape: tuple[int, int]) -> PossibilityGrid:
    """Total ignorance after a first observation: most cells alike (one height, any
    heading), a few regions of another height, cells the observation touched (heading
    sets, biases, second hypotheses) and some with sub-cell offsets."""
    f32 = np.float32
    g = PossibilityGrid(0.1, (-1.0, 2.0), np.full(shape, 0.25, f32), np.zeros(shape, f32),
                        np.full(shape, FULL, f32), np.full(shape, FULL, f32),
                        np.full(shape, 1e-3, f32))
    rows, cols = shape
    g.height[10:40, 20:70] = 0.5
    g.heading[60:90, 30:60] = 0.3  # alike, another centre
    g.offset_x[70:100, 80:120], g.offset_y[70:100, 80:120] = 0.25, -0.125
    touched = rng.uniform(0, 1, shape) < 0.0005
    touched[5:15, 100:140] = True
    n = int(touched.sum())
    g.height[touched] = rng.uniform(0, 1, n)
    g.heading[touched] = rng.uniform(-math.pi, math.pi, n)
    g.core[touched] = rng.uniform(0, 0.4, n)
    g.support[touched] = g.core[touched] + 0.2
    g.height2[touched] = g.height[touched] * rng.uniform(0, 1, n) * (rng.uniform(0, 1, n) < 0.5)
    g.heading2[touched] = g.heading[touched] + math.pi
    g.core2[touched], g.support2[touched] = 0.1, 0.2
    g.bias[rng.uniform(0, 1, shape) < 0.0005] = 0.6  # above the height: not moved
    return g


@pytest.mark.parametrize("seed", [0, 1])
def test_predict_from_ignorance_equals_whole_grid(seed: int,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Regions of alike full heading sets are written directly, and the moves are made in
    chunks of rows: the grids equal the whole-grid reference to the digit, cycle after
    cycle (the offsets the first move leaves are alike again)."""
    import importlib

    monkeypatch.setattr(importlib.import_module("fuzzyseg_cli.grid.predict"), "_CHUNK", 20_000)
    rng = np.random.default_rng(seed)
    config = dataclasses.replace(GridConfig(), blur_min=0.04)
    new = _ignorance(rng, (110, 150))
    old = new.copy()
    rows, cols = new.shape
    # (a move of round numbers lands some sample on a rounding boundary: no region is alike)
    for delta in ([0.7123, 0.0517, 0.2], [0.0, 0.0, 0.0], [-0.3117, 0.4213, -0.5],
                  [0.7, 0.05, 0.2], [0.0011, 0.0, 0.01], [1.2034, -0.3021, 0.1]):
        predict(new, np.array(delta), config, (0, rows, 0, cols))
        whole_predict.predict(old, np.array(delta), config, (0, rows, 0, cols))
        _same(new, old)
