"""The compiled pieces of the estimate (grid/estimate.py) against the numpy they replace."""

from __future__ import annotations

import math

import numpy as np

from fuzzyseg_cli.grid.belief import FULL
from fuzzyseg_cli.grid.estimate import _at_least, _max_outside, heading_interval


def test_max_outside_is_the_numpy_maximum_outside_the_rectangle() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        rows, cols = int(rng.integers(1, 30)), int(rng.integers(1, 30))
        h = (rng.random((rows, cols)) ** 4).astype(np.float32)
        r0 = int(rng.integers(0, rows + 1))
        c0 = int(rng.integers(0, cols + 1))
        r1, c1 = int(rng.integers(r0, rows + 1)), int(rng.integers(c0, cols + 1))
        parts = (h[:r0], h[r1:], h[r0:r1, :c0], h[r0:r1, c1:])
        want = max([0.0] + [float(p.max()) for p in parts if p.size])
        assert _max_outside(h, r0, r1, c0, c1) == want


def test_at_least_is_nonzero_of_the_float32_comparison() -> None:
    rng = np.random.default_rng(4)
    for thr in (0.05, 0.7, 0.3):
        a = rng.random((40, 33)).astype(np.float32)
        a[::3, ::2] = np.float32(thr)  # on the threshold: numpy compares in float32
        rr, cc = _at_least(a, np.float32(thr))
        wr, wc = np.nonzero(a >= thr)
        assert np.array_equal(rr, wr) and np.array_equal(cc, wc)


def _interval_numpy(centres: np.ndarray, half_widths: np.ndarray) -> tuple[float, float]:
    """heading_interval as numpy computed it before the compiled bin pass."""
    bins = 720
    if len(centres) == 0:
        return -math.pi, math.pi
    if np.any(half_widths >= FULL - 1e-6):
        return -math.pi, math.pi
    step = 2 * math.pi / bins
    lo = np.floor((centres - half_widths + math.pi) / step).astype(np.int64)
    hi = np.floor((centres + half_widths + math.pi) / step).astype(np.int64)
    cover = np.zeros(bins + 1, np.int64)
    lo_m, n_b = lo % bins, hi - lo + 1
    if np.any(n_b >= bins):
        return -math.pi, math.pi
    end = lo_m + n_b
    wraps = end > bins
    np.add.at(cover, lo_m, 1)
    np.add.at(cover, np.minimum(end, bins), -1)
    np.add.at(cover, np.zeros(int(wraps.sum()), np.int64), 1)
    np.add.at(cover, end[wraps] - bins, -1)
    covered = np.cumsum(cover[:bins]) > 0
    if covered.all():
        return -math.pi, math.pi
    free = ~covered
    start0 = int(np.argmax(~free))
    rolled = np.roll(free, -start0)
    edges = np.flatnonzero(np.diff(np.concatenate([[False], rolled, [False]]).astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]
    j = int(np.argmax(ends - starts))
    best_len, best_end = int(ends[j] - starts[j]), int(ends[j]) - 1
    first_cov = ((best_end + start0) % bins + 1) % bins
    lo_a = -math.pi + first_cov * step
    return lo_a, lo_a + (bins - best_len) * step


def test_the_compiled_heading_interval_is_the_numpy_one() -> None:
    # the estimate's inputs: float32 centres (two hypotheses' sets), float64 half-widths
    # from trapezoid cuts; few and many headings, narrow and wide, wrapping across ±π,
    # ties between equal gaps, sets that cover the circle
    rng = np.random.default_rng(8)
    kinds = set()
    for _ in range(400):
        n = int(rng.choice([0, 1, 2, 5, 40, 800]))
        c = rng.uniform(-math.pi, math.pi, n).astype(np.float32).astype(float)
        if rng.random() < 0.3:
            c = np.round(c, 1)
        w = rng.uniform(0.0, float(rng.choice([0.01, 0.3, 1.5, 3.2])), n)
        if rng.random() < 0.2:
            w = np.full(n, 0.2)
        want = _interval_numpy(c, w)
        got = heading_interval(c, w)
        assert got == want and all(type(v) is float for v in got)
        kinds.add(want[1] - want[0] >= 2 * math.pi - 1e-9)
    assert kinds == {True, False}
