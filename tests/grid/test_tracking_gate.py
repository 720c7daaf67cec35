"""The tracking gate's pieces (docs/method.md §5.7): the tracked hypothesis' height, and an
update undone exactly."""

from __future__ import annotations

import math

import numpy as np

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid.belief import PossibilityGrid
from fuzzyseg_cli.grid.estimate import tracked_height
from fuzzyseg_cli.grid.observe import Observer
from fuzzyseg_cli.grid.update import update
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.localize import _restore_cells, _save_cells
from fuzzyseg_cli.records import FuzzySegments, Sensor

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
