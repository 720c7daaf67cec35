"""geometry: the scalar path of compose / inverse / relative (one (3,) pose) gives the bits
of the array path."""

from __future__ import annotations

import math

import numpy as np

from fuzzyseg_cli.geometry import compose, inverse, relative


def _bits(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


def test_one_pose_equals_the_array_path_to_the_bit():
    rng = np.random.default_rng(0)
    n = 20_000
    a = np.column_stack([rng.uniform(-50, 50, (n, 2)), rng.uniform(-10, 10, n)])
    b = np.column_stack([rng.normal(0, 2, (n, 2)), rng.uniform(-7, 7, n)])
    a[:50, 2] = math.pi
    b[25:75, 2] = -math.pi
    b[75:100] = 0.0
    a[100:110, 2] = -0.0
    batch_c, batch_i = compose(a, b), inverse(a)
    batch_r = compose(inverse(a), b)
    for i in range(n):
        pa, pb = a[i].copy(), b[i].copy()
        assert (_bits(compose(pa, pb)) == _bits(batch_c[i])).all()
        assert (_bits(inverse(pa)) == _bits(batch_i[i])).all()
        assert (_bits(relative(pa, pb)) == _bits(batch_r[i])).all()


def test_one_pose_results_are_new_float_arrays():
    a, b = np.array([1.0, 2.0, 0.5]), np.array([0.5, -0.25, 3.0])
    c = compose(a, b)
    assert c.shape == (3,) and c.dtype == np.float64 and c is not a
    assert np.allclose(relative(a, c), b)
    assert np.allclose(compose(inverse(a), a), 0.0, atol=1e-12)
    # other shapes and types keep the array path
    assert compose([1.0, 2.0, 0.5], [0.5, -0.25, 3.0]).tolist() == c.tolist()
    assert compose(a[None], b[None]).shape == (1, 3)
