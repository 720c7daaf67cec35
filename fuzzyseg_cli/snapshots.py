"""Belief snapshots for ``/belief`` (docs/formats.md "Localization results"), bounded.

A run keeps at most one snapshot per ``period`` [s], each cropped to the cells where the
belief has mass (:func:`crop`: the cells that are not written as 0 in the int8 ``/belief``
message, plus a margin), and at most ``max_mb`` of them in all: when the total passes it,
every other snapshot is dropped and the period doubles (:class:`SnapshotLog`), so that the
snapshots still cover the whole log evenly. A converged belief crops to its peak: a few
kilobytes a snapshot instead of the whole grid.

A snapshot is kept as what ``/belief`` will hold, the heights in hundredths (0-100, the
int8 of the message), deflated: a belief that is mostly at one level takes a few hundred
bytes, so that the memory of a run does not grow with the length of its log. It reads
back (:attr:`SnapshotLog.snapshots`) as heights of exactly those hundredths.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator, Sequence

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


def hundredths(heights: np.ndarray) -> np.ndarray:
    """Heights in [0, 1] as the int8 hundredths ``/belief`` carries (NaN as 0)."""
    return np.clip(np.rint(np.nan_to_num(heights) * 100.0), 0, 100).astype(np.int8)


class _Kept(Sequence):
    """The kept snapshots, inflated one at a time as they are read."""

    def __init__(self, kept: list[tuple]) -> None:
        self._kept = kept

    def __len__(self) -> int:
        return len(self._kept)

    def __getitem__(self, i: int) -> BeliefSnapshot:  # type: ignore[override]
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]  # type: ignore[return-value]
        stamp_ns, shape, resolution, origin, blob = self._kept[i]
        q = np.frombuffer(zlib.decompress(blob), dtype=np.int8).reshape(shape)
        return BeliefSnapshot(stamp_ns, q.astype(np.float32) / np.float32(100.0), resolution,
                              origin)

    def __iter__(self) -> Iterator[BeliefSnapshot]:
        return (self[i] for i in range(len(self)))


class SnapshotLog:
    """At most one snapshot per ``period`` [s], cropped, ``max_mb`` [MB] in all (see the
    module docstring); ``period = 0`` keeps one every cycle until the cap."""

    def __init__(self, period: float, max_mb: float = 64.0) -> None:
        self.period_ns = period * 1e9
        self.max_bytes = max(max_mb, 0.0) * 1e6
        self._kept: list[tuple] = []  # (stamp_ns, shape, resolution, origin, deflated int8)
        self.bytes = 0
        self._last: int | None = None

    @property
    def snapshots(self) -> Sequence[BeliefSnapshot]:
        """The snapshots kept so far, in time order (inflated as they are read)."""
        return _Kept(self._kept)

    def offer(self, stamp_ns: int, heights: np.ndarray, cell_size: float,
              origin: tuple[float, float]) -> None:
        """The grid's heights at ``stamp_ns``: kept when a snapshot is due."""
        if self._last is not None and stamp_ns - self._last < self.period_ns:
            return
        self._last = stamp_ns
        part, corner = crop(heights, origin, cell_size)
        blob = zlib.compress(hundredths(part).tobytes(), 1)
        self._kept.append((stamp_ns, part.shape, cell_size, corner, blob))
        self.bytes += len(blob)
        while self.bytes > self.max_bytes and len(self._kept) > 1:
            self._kept = self._kept[::2]
            self.bytes = sum(len(k[4]) for k in self._kept)
            self.period_ns = max(2 * self.period_ns, 1.0)
