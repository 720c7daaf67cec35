"""The band index cached on disk (fuzzyseg_cli/io/cache.py): per map, grid geometry, sensor
and grid parameters, so that a second run on the same map skips building it.

The key is a content hash of everything :func:`~fuzzyseg_cli.grid.observe.build_band_index`
reads: the line map (its JSON form), the grid's shape, origin and cell size, the sensor kind
and range, every grid parameter, and the fuzzyseg version (through the cache folder). Any
change builds a new entry; no cache (``--no-cache``, unwritable folder) builds every time.
"""

from __future__ import annotations

import dataclasses

from ..config import GridConfig
from ..io import cache
from ..linemap import LineMap
from .belief import PossibilityGrid
from .observe import BandIndex, build_band_index

KIND = "band-index"
FORMAT = 3  # the layout of BandIndex: entries grouped by block, then segment (2: a draft)


def band_key(grid: PossibilityGrid, line_map: LineMap, config: GridConfig, kind: str,
             max_range: float) -> str:
    """The cache key of one band index (SHA-256 hex)."""
    return cache.content_key(KIND, FORMAT, kind, float(max_range), tuple(grid.shape),
                             tuple(float(v) for v in grid.origin), float(grid.cell_size),
                             line_map.to_json(), dataclasses.asdict(config))


def cached_band_index(grid: PossibilityGrid, line_map: LineMap, config: GridConfig, kind: str,
                      max_range: float) -> BandIndex:
    """:func:`build_band_index`, from the cache when it holds this one."""

    def build() -> dict:
        band = build_band_index(grid, line_map, config, kind, max_range)
        return {f.name: getattr(band, f.name) for f in dataclasses.fields(band)}

    return BandIndex(**cache.cached(KIND, band_key(grid, line_map, config, kind, max_range),
                                    build))
