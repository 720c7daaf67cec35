"""The grid stages as they were before they followed the active window (main at bc32a6b):
whole-grid copies, dilation on transposes, widening of every cell, scipy's labelling. Kept
verbatim as the reference the windowed kernels must equal to the digit
(tests/grid/test_window.py)."""

from __future__ import annotations

import numpy as np

from fuzzyseg_cli.grid.belief import PossibilityGrid


def active_window(grid: PossibilityGrid, threshold: float, margin: int
                  ) -> tuple[int, int, int, int]:
    rows, cols = grid.shape
    if threshold <= 0.0 or float(grid.bias.max()) > threshold:
        return 0, rows, 0, cols
    live = grid.height > threshold
    live_r = np.flatnonzero(live.any(axis=1))
    live_c = np.flatnonzero(live.any(axis=0))
    if len(live_r) == 0:
        return 0, rows, 0, cols
    return (max(0, int(live_r[0]) - margin), min(rows, int(live_r[-1]) + margin + 1),
            max(0, int(live_c[0]) - margin), min(cols, int(live_c[-1]) + margin + 1))
