"""The conflict's lift after the write pass skips the window (grid/update._lift_outside):
on random biases whose window cells were stored as the write pass stores them, it leaves
every bias, bit for bit, as the lift of every cell does."""

from __future__ import annotations

import numpy as np
import pytest

from fuzzyseg_cli.grid.update import _lift_outside


def _lift_all(b: np.ndarray, add: float) -> None:
    for q in range(len(b)):
        if b[q] < add:
            b[q] = add


@pytest.mark.parametrize("seed", range(6))
def test_the_lift_outside_the_window_is_the_lift_of_every_cell(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(1, 30)), int(rng.integers(1, 30))
    b_floor = 1e-3
    lifted = 0
    for _ in range(40):
        add = float(rng.choice([rng.uniform(0.0, 0.5), rng.uniform(0.5, 1.0),
                                rng.uniform(1.0, 1.5)]))  # > 1: the whole-grid loop
        r0, c0 = int(rng.integers(0, rows + 1)), int(rng.integers(0, cols + 1))
        r1, c1 = int(rng.integers(r0, rows + 1)), int(rng.integers(c0, cols + 1))
        b = rng.uniform(0.0, 0.6, rows * cols).astype(np.float32)
        # the window's biases as _write2 stores them: float32(max(min(max(x, add), 1), floor))
        x = rng.uniform(0.0, 1.2, rows * cols)
        x[rng.random(rows * cols) < 0.5] = add  # the lift's own value, rounded to float32
        w = np.zeros((rows, cols), bool)
        w[r0:r1, c0:c1] = True
        w = w.reshape(-1)
        b[w] = np.maximum(np.minimum(np.maximum(x[w], add), 1.0), b_floor).astype(np.float32)
        want, got = b.copy(), b.copy()
        _lift_all(want, add)
        _lift_outside(got, add, cols, r0, r1, c0, c1)
        np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))
        lifted += int(np.count_nonzero(want != b))
    assert lifted > 0  # the lift did change biases outside the window
