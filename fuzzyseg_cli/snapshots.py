"""Belief snapshots for ``/belief`` (docs/formats.md "Localization results"), bounded.

A run keeps at most one snapshot per ``period`` [s], each cropped to the cells where the
belief has mass (:func:`crop`: the cells that are not written as 0 in the int8 ``/belief``
message, plus a margin), and at most ``max_mb`` of them in all: when the total passes it,
every other snapshot is dropped and the period doubles (:class:`SnapshotLog`), so that the
snapshots still cover the whole log evenly. A converged belief crops to its peak: a few
kilobytes a snapshot instead of the whole grid.
"""

from __future__ import annotations

import numpy as np

from .records import BeliefSnapshot

#: Heights below this are written as 0 in ``/belief`` (heights × 100, rounded).
WRITTEN_ZERO = 0.005


def crop(heights: np.ndarray, origin: tuple[float, float], cell_size: float,
         floor: float = WRITTEN_ZERO, margin: int = 2) -> tuple[np.ndarray, tuple[float, float]]:
    """``heights`` (rows, cols) cut to the box of cells ≥ ``floor`` grown by ``margin``
    cells (a copy), and the box's ``origin`` (x, y) [m]; one cell when none is."""
    h = np.asarray(heights)
    mass = np.nan_to_num(h) >= floor
    rows, cols = np.flatnonzero(mass.any(axis=1)), np.flatnonzero(mass.any(axis=0))
    if len(rows) == 0:
        r0 = r1 = c0 = c1 = 0
    else:
        r0, r1 = max(int(rows[0]) - margin, 0), min(int(rows[-1]) + 1 + margin, h.shape[0])
        c0, c1 = max(int(cols[0]) - margin, 0), min(int(cols[-1]) + 1 + margin, h.shape[1])
    r1, c1 = max(r1, r0 + 1), max(c1, c0 + 1)
    return (h[r0:r1, c0:c1].copy(),
            (float(origin[0] + c0 * cell_size), float(origin[1] + r0 * cell_size)))


class SnapshotLog:
    """At most one snapshot per ``period`` [s], cropped, ``max_mb`` [MB] in all (see the
    module docstring); ``period = 0`` keeps one every cycle until the cap."""

    def __init__(self, period: float, max_mb: float = 64.0) -> None:
        self.period_ns = period * 1e9
        self.max_bytes = max(max_mb, 0.0) * 1e6
        self.snapshots: list[BeliefSnapshot] = []
        self.bytes = 0
        self._last: int | None = None

    def offer(self, stamp_ns: int, heights: np.ndarray, cell_size: float,
              origin: tuple[float, float]) -> None:
        """The grid's heights at ``stamp_ns``: kept when a snapshot is due."""
        if self._last is not None and stamp_ns - self._last < self.period_ns:
            return
        self._last = stamp_ns
        part, corner = crop(heights, origin, cell_size)
        self.snapshots.append(BeliefSnapshot(stamp_ns, part, cell_size, corner))
        self.bytes += part.nbytes
        while self.bytes > self.max_bytes and len(self.snapshots) > 1:
            self.snapshots = self.snapshots[::2]
            self.bytes = sum(s.heights.nbytes for s in self.snapshots)
            self.period_ns = max(2 * self.period_ns, 1.0)
