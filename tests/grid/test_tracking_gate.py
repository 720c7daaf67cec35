"""The tracking gate's pieces (docs/method.md §5.7): the tracked hypothesis' height, and an
update undone exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid.belief import PossibilityGrid
from fuzzyseg_cli.grid.estimate import tracked_height, tracked_share_compiled
from fuzzyseg_cli.grid.observe import Observer, observation_floor
from fuzzyseg_cli.grid.update import (
    APPLIED,
    OFF_TRACK,
    OUTLIER,
    gated_update,
    observe_gated,
    update,
)
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.records import FuzzySegments, Sensor

_CELL_ARRAYS = ("height", "heading", "core", "support", "height2", "heading2", "core2",
                "support2")
_ALL_ARRAYS = (*_CELL_ARRAYS, "bias", "offset_x", "offset_y")


def _save_cells(grid: PossibilityGrid, window: tuple[int, int, int, int], cells: np.ndarray
                ) -> tuple:
    """The step-by-step reference of the gate's undo: the window's cell values, those of
    ``cells``, every bias, ``live`` and ``unfull``."""
    r0, r1, c0, c1 = window
    arrays = [getattr(grid, n) for n in _CELL_ARRAYS]
    return (window, cells, [a[r0:r1, c0:c1].copy() for a in arrays],
            [a.reshape(-1)[cells] for a in arrays], grid.bias.copy(), grid.live, grid.unfull)


def _restore_cells(grid: PossibilityGrid, saved: tuple) -> None:
    (r0, r1, c0, c1), cells, win, at, bias, grid.live, grid.unfull = saved
    for name, w, v in zip(_CELL_ARRAYS, win, at, strict=True):
        a = getattr(grid, name)
        a[r0:r1, c0:c1] = w
        a.reshape(-1)[cells] = v
    grid.bias[...] = bias


def _offer_stepwise(grid: PossibilityGrid, model, cfg: GridConfig,  # noqa: ANN001
                    window: tuple[int, int, int, int], gate: bool, prior: np.ndarray | None,
                    angle_deg: float, extra_radius: float, share: float | None
                    ) -> tuple[int, float | None]:
    """The tracking gate as the loop ran it step by step before ``gated_update``: the numpy
    ``tracked_height``, the saved cells, ``update`` and the undo."""
    saved, before = None, None
    if prior is not None:
        before = share if share is not None else tracked_height(
            grid, cfg, prior, window, angle_deg, extra_radius)
        if before > 0.0:
            saved = _save_cells(grid, window, model.cells)
    _, applied = update(grid, model, cfg, window, gate=gate)
    if not applied:
        return OUTLIER, before
    if saved is None:
        return APPLIED, None
    after = tracked_height(grid, cfg, prior, window, angle_deg, extra_radius)
    if after < cfg.track_gate * before:
        _restore_cells(grid, saved)
        return OFF_TRACK, before
    return APPLIED, after

BOX = LineMap(np.array([[0, 0], [6, 0], [6, 4], [0, 4]], float),
              np.array([[6, 0], [6, 4], [0, 4], [0, 0]], float), np.array(["wall"] * 4))


def _blob(grid: PossibilityGrid, x: float, y: float, theta: float, height: float) -> None:
    r, c = grid.cell_of(x, y)
    grid.height[r - 1:r + 2, c - 1:c + 2] = height
    grid.heading[r - 1:r + 2, c - 1:c + 2] = theta
    grid.core[r - 1:r + 2, c - 1:c + 2] = 0.02
    grid.support[r - 1:r + 2, c - 1:c + 2] = 0.05


def _whole(grid: PossibilityGrid) -> tuple[int, int, int, int]:
    return 0, grid.shape[0], 0, grid.shape[1]


def test_tracked_height_is_the_prior_hypothesis_share_of_the_peak() -> None:
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    g.height[:] = 1e-6
    g.bias[:] = 1e-3
    _blob(g, 4.05, 2.55, math.pi / 2, 0.8)  # the peak, 3 m away
    _blob(g, 1.05, 1.05, 0.0, 0.4)  # the prior's hypothesis, half the peak
    prior = np.array([1.1, 1.0, 0.05])
    assert abs(tracked_height(g, cfg, prior, _whole(g)) - 0.5) < 1e-6
    turned = np.array([1.1, 1.0, math.radians(60)])  # facing 60° away: not its hypothesis
    assert tracked_height(g, cfg, turned, _whole(g)) == 0.0
    assert abs(tracked_height(g, cfg, turned, _whole(g), angle_deg=90.0) - 0.5) < 1e-6
    far = np.array([1.9, 1.05, 0.0])  # 0.85 m away: beyond track_radius
    assert tracked_height(g, cfg, far, _whole(g)) == 0.0
    assert abs(tracked_height(g, cfg, far, _whole(g), extra_radius=0.5) - 0.5) < 1e-6


def test_an_update_is_undone_exactly() -> None:
    cfg = GridConfig()
    g = PossibilityGrid.ignorance(BOX, cfg)
    g.height[:] = 0.3
    _blob(g, 4.55, 2.05, 0.0, 1.0)
    ob = Observer(g, BOX, cfg)
    n = np.array([1.0, 0.0])
    seg = FuzzySegments(np.array([1.5]), np.array([0.0]), np.array([[-0.03, -0.015, 0.015, 0.03]]),
                        np.array([[-0.01, -0.005, 0.005, 0.01]]), (1.5 * n - [0, 0.5])[None],
                        (1.5 * n + [0, 0.5])[None], np.array([100]),
                        np.array([Sensor.LASER], np.int8), np.array([0]))
    model = ob.model(seg, 0)
    before = g.copy()
    live, unfull = g.live, g.unfull
    saved = _save_cells(g, _whole(g), model.cells)
    assert update(g, model, cfg, _whole(g))[1]
    assert not np.array_equal(g.height, before.height)
    _restore_cells(g, saved)
    for name in ("height", "heading", "core", "support", "height2", "heading2", "core2",
                 "support2", "bias"):
        assert np.array_equal(getattr(g, name), getattr(before, name)), name
    assert g.live == live and g.unfull == unfull
    # the compiled gate: a prior on a second hypothesis the wall contradicts (at (1.05,
    # 1.05) facing +y no wall is 1.5 m ahead) undoes the update, every array as it was
    _blob(g, 1.05, 1.05, math.pi / 2, 0.9)
    before = g.copy()
    live, unfull = g.live, g.unfull
    model = ob.model(seg, 0)
    outcome, share = gated_update(g, model, cfg, _whole(g), True,
                                  np.array([1.05, 1.05, math.pi / 2]), 30.0)
    assert outcome == OFF_TRACK and abs(share - 0.9) < 1e-6
    for name in _ALL_ARRAYS:
        assert np.array_equal(getattr(g, name), getattr(before, name)), name
    assert g.live == live and g.unfull == unfull


def test_the_gate_reads_the_same_height_as_tracking() -> None:
    # _tracked_best is _tracked's height on random beliefs (two hypotheses, sub-cell offsets)
    from fuzzyseg_cli.grid.estimate import _tracked, _tracked_best

    cfg = GridConfig()
    rng = np.random.default_rng(3)
    g = PossibilityGrid.ignorance(BOX, cfg)
    for _ in range(30):
        shape = g.shape
        g.height[:] = rng.random(shape).astype(np.float32)
        g.height2[:] = (rng.random(shape) * (rng.random(shape) < 0.3)).astype(np.float32)
        for name in ("heading", "heading2"):
            getattr(g, name)[:] = rng.uniform(-math.pi, math.pi, shape).astype(np.float32)
        for name in ("core", "core2"):
            getattr(g, name)[:] = rng.uniform(0.0, 0.6, shape).astype(np.float32)
        g.offset_x[:] = rng.uniform(-0.5, 0.5, shape).astype(g.offset_x.dtype)
        g.offset_y[:] = rng.uniform(-0.5, 0.5, shape).astype(g.offset_y.dtype)
        prior = np.array([rng.uniform(0, 6), rng.uniform(0, 4), rng.uniform(-3, 3)])
        level = float(rng.uniform(0.05, 0.9))
        full = _tracked(g, prior, 0.5, math.radians(30), level, cfg.peak_threshold)
        assert _tracked_best(g, prior, 0.5, math.radians(30), level) == (
            0.0 if full is None else full[3])


def _random_belief(g: PossibilityGrid, rng: np.random.Generator) -> None:
    shape = g.shape
    g.height[:] = (rng.random(shape) ** 3).astype(np.float32)
    g.height2[:] = (g.height * rng.random(shape) * (rng.random(shape) < 0.3)).astype(np.float32)
    for name in ("heading", "heading2"):
        getattr(g, name)[:] = rng.uniform(-math.pi, math.pi, shape).astype(np.float32)
    for core, support in (("core", "support"), ("core2", "support2")):
        k = rng.uniform(0.0, 0.8, shape).astype(np.float32)
        k[rng.random(shape) < 0.1] = np.float32(math.pi)
        getattr(g, core)[:] = k
        getattr(g, support)[:] = np.minimum(k + rng.uniform(0.0, 0.5, shape), math.pi
                                            ).astype(np.float32)
    g.bias[:] = (rng.random(shape) * 0.01).astype(np.float32)
    g.offset_x[:] = rng.uniform(-0.5, 0.5, shape).astype(np.float32)
    g.offset_y[:] = rng.uniform(-0.5, 0.5, shape).astype(np.float32)
    g.live, g.unfull = None, None


def test_the_compiled_share_is_tracked_height() -> None:
    cfg = GridConfig()
    rng = np.random.default_rng(7)
    g = PossibilityGrid.ignorance(BOX, cfg)
    rows, cols = g.shape
    for _ in range(40):
        _random_belief(g, rng)
        prior = np.array([rng.uniform(-0.5, 6.5), rng.uniform(-0.5, 4.5), rng.uniform(-4, 4)])
        r0, c0 = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        window = (r0, int(rng.integers(r0, rows + 1)), c0, int(rng.integers(c0, cols + 1)))
        angle, extra = float(rng.choice([30.0, 120.0])), float(rng.choice([0.0, 0.7]))
        assert tracked_share_compiled(g, cfg, prior, window, angle, extra) == tracked_height(
            g, cfg, prior, window, angle, extra)


@pytest.mark.parametrize("whole_model", [False, True])
def test_the_gated_update_is_the_step_by_step_gate(whole_model: bool) -> None:
    # one compiled call (update, tracked share before and after, undo) against the loop's
    # former steps, on random beliefs, observations, windows, priors and known shares;
    # with whole_model the sensor model covers the whole grid, so that observed cells may
    # lie outside the update's window (the gate then saves and undoes instead of deciding
    # from the dry pass)
    rng = np.random.default_rng(13 if whole_model else 11)
    outcomes = set()
    outside = False
    for belief in ("hypotheses", "paper"):
        cfg = GridConfig(belief=belief)
        g = PossibilityGrid.ignorance(BOX, cfg)
        ob = Observer(g, BOX, cfg)
        rows, cols = g.shape
        for _ in range(60):
            _random_belief(g, rng)
            if belief == "paper":
                g.height2[:] = 0.0
            rho, theta = rng.uniform(0.3, 5.0), rng.uniform(-math.pi, math.pi)
            n, t = np.array([math.cos(theta), math.sin(theta)]), np.array(
                [-math.sin(theta), math.cos(theta)])
            half = rng.uniform(0.1, 1.5)
            w = rng.uniform(0.01, 0.1)
            seg = FuzzySegments(np.array([rho]), np.array([theta]),
                                np.array([[-2 * w, -w, w, 2 * w]]),
                                np.array([[-0.04, -0.02, 0.02, 0.04]]),
                                (rho * n - half * t)[None], (rho * n + half * t)[None],
                                np.array([50]), np.array([rng.choice([Sensor.LASER, Sensor.SONAR])],
                                                         np.int8), np.array([0]))
            r0, c0 = int(rng.integers(0, rows // 2)), int(rng.integers(0, cols // 2))
            window = (r0, int(rng.integers(r0 + 1, rows + 1)), c0,
                      int(rng.integers(c0 + 1, cols + 1)))
            if rng.random() < 0.3:
                window = (0, rows, 0, cols)
            model = ob.model(seg, 0, (0, rows, 0, cols) if whole_model else window, g)
            prior = None if rng.random() < 0.2 else np.array(
                [rng.uniform(0, 6), rng.uniform(0, 4), rng.uniform(-3, 3)])
            share = None if rng.random() < 0.6 else float(rng.uniform(0.0, 1.0))
            gate = bool(rng.random() < 0.8)
            angle, extra = float(rng.choice([30.0, 120.0])), float(rng.choice([0.0, 0.5]))
            ref = g.copy()
            ref.live, ref.unfull = g.live, g.unfull
            fused = g.copy()
            fused.live, fused.unfull = g.live, g.unfull
            want = _offer_stepwise(ref, model, cfg, window, gate, prior, angle, extra, share)
            got = gated_update(g, model, cfg, window, gate, prior, angle, extra, share)
            # the sensor model in the same compiled call (the loop's path)
            got2 = observe_gated(ob, ob.prepare(seg), 0, fused, cfg, window, gate, prior,
                                 angle, extra, share)
            assert got == want
            outcomes.add(got[0])
            for name in _ALL_ARRAYS:
                assert np.array_equal(getattr(g, name), getattr(ref, name)), name
            assert g.live == ref.live and g.unfull == ref.unfull
            if whole_model:  # observe_gated evaluates the model in the window
                outside = outside or not np.all(
                    (model.cells // cols >= window[0]) & (model.cells // cols < window[1])
                    & (model.cells % cols >= window[2]) & (model.cells % cols < window[3]))
                continue
            assert got2 == want
            for name in _ALL_ARRAYS:
                assert np.array_equal(getattr(fused, name), getattr(ref, name)), name
            assert fused.live == ref.live and fused.unfull == ref.unfull
    # (a model over the whole grid peaks high somewhere: no outlier among these draws)
    assert outcomes == ({APPLIED, OFF_TRACK} if whole_model else {APPLIED, OUTLIER, OFF_TRACK})
    assert outside == whole_model  # the saved path was taken


def test_the_rows_prepared_at_once_are_the_row_by_row_terms() -> None:
    # Observer.prepare computes every row's terms with numpy; model() of one row and the
    # rows of a whole cycle give the same sensor model, bit for bit
    cfg = GridConfig()
    rng = np.random.default_rng(5)
    g = PossibilityGrid.ignorance(BOX, cfg)
    ob = Observer(g, BOX, cfg)
    n = 12
    theta = rng.uniform(-math.pi, math.pi, n)
    rho = rng.uniform(0.3, 5.0, n)
    nrm = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    tan = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    half = rng.uniform(0.05, 2.0, n)[:, None]
    w = rng.uniform(0.0, 0.1, n)[:, None]
    segs = FuzzySegments(rho, theta, np.hstack([-2 * w, -w, w, 2 * w]),
                         np.hstack([-2 * w, -w, w, 2 * w]) * 0.5, rho[:, None] * nrm - half * tan,
                         rho[:, None] * nrm + half * tan, rng.integers(3, 90, n),
                         rng.choice([Sensor.LASER, Sensor.SONAR], n).astype(np.int8),
                         np.zeros(n, np.int64))
    rows = ob.prepare(segs)
    for i in range(n):  # the row-by-row arithmetic Observer.model had before prepare
        t = segs.t_rho[i].tolist()
        v1 = max(0.5 * (t[2] - t[1]), cfg.rho_core_min)
        v0 = max(0.5 * (t[3] - t[0]), cfg.rho_support_min, v1)
        tt = segs.t_theta[i].tolist()
        k_th = 0.5 * (tt[2] - tt[1]) + math.radians(cfg.heading_core_map_deg)
        s_th = max(0.5 * (tt[3] - tt[0]) + math.radians(cfg.heading_support_map_deg), k_th)
        if int(segs.source[i]) == Sensor.SONAR:
            k_th += math.radians(cfg.sonar_heading_extra_deg)
            s_th += math.radians(cfg.sonar_heading_extra_deg)
        dx, dy = segs.end[i, 0] - segs.start[i, 0], segs.end[i, 1] - segs.start[i, 1]
        length = math.sqrt(dx * dx + dy * dy)
        assert rows.t_rho[i].tolist() == [-v0, -v1, v1, v0]
        assert (rows.k_th[i], rows.s_th[i]) == (k_th, s_th)
        assert rows.margin[i] == cfg.extent_margin + cfg.extent_margin_rel * length
        assert rows.floor[i] == observation_floor(length, cfg)
        assert bool(rows.sonar[i]) == (int(segs.source[i]) == Sensor.SONAR)
        assert rows.ends[i].tolist() == [segs.start[i].tolist(), segs.end[i].tolist()]
