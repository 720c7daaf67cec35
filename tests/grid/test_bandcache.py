"""The band index from the on-disk cache is the one built; a second run skips the build;
any change of map or parameters builds anew."""

import dataclasses

import numpy as np
import pytest

from fuzzyseg_cli.config import Config
from fuzzyseg_cli.grid import bandcache
from fuzzyseg_cli.grid.belief import PossibilityGrid
from fuzzyseg_cli.io import cache
from fuzzyseg_cli.sim.worlds import load_world


@pytest.fixture
def counted(tmp_path, monkeypatch):
    monkeypatch.setenv("FUZZYSEG_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(cache, "_enabled", None)
    calls = []
    real = bandcache.build_band_index

    def build(*args):
        calls.append(args[3])
        return real(*args)

    monkeypatch.setattr(bandcache, "build_band_index", build)
    return calls


def test_second_run_reads_the_band_index(counted):
    world = load_world("office")
    cfg = Config().grid
    grid = PossibilityGrid.ignorance(world, cfg)
    built = bandcache.cached_band_index(grid, world, cfg, "laser", 8.0)
    again = bandcache.cached_band_index(grid, world, cfg, "laser", 8.0)
    assert counted == ["laser"]
    for f in dataclasses.fields(built):
        a, b = getattr(built, f.name), getattr(again, f.name)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    bandcache.cached_band_index(grid, world, cfg, "laser", 6.0)  # another range
    bandcache.cached_band_index(grid, world, dataclasses.replace(cfg, visibility_slack=0.3),
                                "laser", 8.0)
    assert counted == ["laser"] * 3
