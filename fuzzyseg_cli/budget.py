"""Memory budget: refuse a computation before allocating it when it would not fit.

The default budget is half of the machine's RAM (``grid.max_memory = 0``); ``--max-memory``
or ``--set grid.max_memory=BYTES`` sets another. Sizes are estimated from measured peaks.
"""

from __future__ import annotations

import math
import os

from .config import GridConfig
from .errors import FuzzysegError
from .linemap import LineMap

# bytes per grid cell at peak: the grid's seven float32 layers, the observer's scratch
# arrays and the band index of (cell, segment) pairs. Measured peak RSS of `localize` on
# the office world: ~1.0 kB/cell at 0.05 m, ~1.25 kB/cell at 0.02-0.03 m (finer cells see
# more segments through the visibility slack); 1.5 kB leaves a margin.
GRID_BYTES_PER_CELL = 1500
DEFAULT_SHARE = 0.5  # -, share of the machine's RAM the default budget allows


def machine_memory() -> float:
    """Physical RAM of the machine [bytes] (8 GiB when it cannot be read)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8.0 * 2**30


def budget(max_memory: float = 0.0) -> float:
    """The memory budget [bytes]: ``max_memory`` or, when 0, half of the machine's RAM."""
    return float(max_memory) if max_memory > 0 else DEFAULT_SHARE * machine_memory()


def gib(n: float) -> str:
    return f"{n / 2**30:.1f} GB" if n >= 2**30 else f"{n / 2**20:.0f} MB"


def grid_shape(line_map: LineMap, config: GridConfig) -> tuple[int, int]:
    """(rows, cols) of the possibility grid over ``line_map`` (as grid/belief.py makes it)."""
    x0, y0, x1, y1 = line_map.bounds(config.margin)
    s = float(config.cell_size)
    return max(1, math.ceil((y1 - y0) / s)), max(1, math.ceil((x1 - x0) / s))


def check_grid(line_map: LineMap, config: GridConfig) -> None:
    """Refuse, in one line saying what to change, a grid beyond the memory budget."""
    rows, cols = grid_shape(line_map, config)
    need = rows * cols * GRID_BYTES_PER_CELL
    have = budget(config.max_memory)
    if need > have:
        x0, y0, x1, y1 = line_map.bounds()
        coarser = config.cell_size * math.sqrt(need / have) * 1.05
        raise FuzzysegError(
            f"a grid of {rows} x {cols} cells ({x1 - x0:.0f} x {y1 - y0:.0f} m at "
            f"{config.cell_size:g} m) needs about {gib(need)}, more than the budget of "
            f"{gib(have)}; use --set grid.cell_size={coarser:.2g} or more, or raise "
            "--max-memory")


def check_pixels(count: int, bytes_per_pixel: float, what: str, max_memory: float = 0.0
                 ) -> None:
    """Refuse an image of ``count`` pixels that would need more than the budget."""
    need, have = count * bytes_per_pixel, budget(max_memory)
    if need > have:
        raise FuzzysegError(f"{what}: {count:,} pixels need about {gib(need)}, more than the "
                            f"budget of {gib(have)}")
