"""The sensor-model kernel with its pair pruning (distance range, extent span, whole-block
extent check) gives bit for bit what the plain scan of every pair gives
(tests/grid/reference_observe.py), on maps with long walls and with many short pieces,
extent margins that prune little and much, sub-cell offsets, windows and both beliefs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from reference_observe import sensor_model_scan
from test_observe_index import random_map, random_segments

from fuzzyseg_cli.config import GridConfig
from fuzzyseg_cli.grid import observe
from fuzzyseg_cli.grid.belief import PossibilityGrid
from fuzzyseg_cli.grid.observe import Observer
from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.records import Sensor


def _clutter_map(rng: np.random.Generator, n: int) -> LineMap:
    """A 7 × 5 m box with ``n`` short (2-15 cm) wall pieces inside."""
    base = random_map(rng, 0)
    mid = rng.uniform([0.2, 0.2], [6.8, 4.8], (n, 2))
    ang = rng.uniform(0, math.pi, n)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1) * rng.uniform(0.01, 0.075, n)[:, None]
    return LineMap(np.concatenate([base.starts, mid - d]), np.concatenate([base.ends, mid + d]),
                   np.array(list(base.materials) + ["wall"] * n))


class _Recorder:
    """Runs the reference scan beside the kernel on the same arguments (own scratch)."""

    def __init__(self, ob: Observer) -> None:
        self.ob = ob
        self.scratch = np.zeros_like(ob._scratch)
        self.touched = np.zeros_like(ob._touched)
        self.pairs: list[tuple] = []

    def __call__(self, band, geom, obs, window, mass, scratch, two):  # noqa: ANN001, ANN204
        got = self.kernel(band, geom, obs, window, mass, scratch, two)
        got = (got[0].copy(), got[1].copy())  # (views of the observer's scratch)
        ref = sensor_model_scan(band[:13], geom, obs, window, mass,
                                (self.scratch, self.touched), two)
        self.pairs.append((got, ref))
        return got


@pytest.mark.parametrize("belief", ["paper", "hypotheses"])
@pytest.mark.parametrize("case", ["walls", "clutter"])
@pytest.mark.parametrize("margin", [0.05, 0.8])
def test_pruned_kernel_equals_the_plain_scan(belief: str, case: str, margin: float,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(7)
    cfg = dataclasses.replace(GridConfig(), belief=belief, extent_margin=margin)
    line_map = random_map(rng, 12) if case == "walls" else _clutter_map(rng, 300)
    grid = PossibilityGrid.ignorance(line_map, cfg)
    grid.offset_x[:] = rng.uniform(-0.5, 0.5, grid.shape)
    grid.offset_y[:] = rng.uniform(-0.5, 0.5, grid.shape)
    ob = Observer(grid, line_map, cfg)
    rec = _Recorder(ob)
    rec.kernel = observe._sensor_model
    monkeypatch.setattr(observe, "_sensor_model", rec)
    rows, cols = grid.shape
    for source in (Sensor.LASER, Sensor.SONAR):
        segs = random_segments(rng, 8, source)
        for i in range(len(segs)):
            ob.model(segs, i, None, grid)
            ob.model(segs, i, None, None)
            r0, c0 = int(rng.integers(0, rows - 3)), int(rng.integers(0, cols - 3))
            ob.model(segs, i, (r0, int(rng.integers(r0 + 1, rows + 1)), c0,
                               int(rng.integers(c0 + 1, cols + 1))), grid)
    touched = 0
    for (cells, o), ref in rec.pairs:
        np.testing.assert_array_equal(cells, ref[0])
        for k in range(9):  # bit for bit, stale second-slot values included
            np.testing.assert_array_equal(o[k].view(np.uint32), ref[k + 1].view(np.uint32))
        touched += len(cells)
    assert touched > 1000  # the observations did land on the map
    assert not ob._marks[0].any()  # the per-segment marks are left zero
