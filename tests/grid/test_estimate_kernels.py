"""The compiled pieces of the estimate (grid/estimate.py) against the numpy they replace."""

from __future__ import annotations

import numpy as np

from fuzzyseg_cli.grid.estimate import _at_least, _max_outside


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
