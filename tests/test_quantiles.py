"""The shipped quantile table is scipy's, to the last digit."""

import numpy as np
from scipy import stats

from fuzzyseg_cli import quantiles


def test_t_table_is_scipys():
    core, support = quantiles.t_table()
    assert np.array_equal(np.stack([core, support]), quantiles.build_t_table())


def test_normal_constants_are_scipys():
    assert quantiles.Z_CORE == float(stats.norm.ppf(0.84))
    assert quantiles.Z_SUPPORT == float(stats.norm.ppf(0.975))


def test_non_integer_dof_falls_back_to_scipy():
    q1, q0 = quantiles.t_quantiles(np.array([2.5, 7.0]))
    assert np.allclose(q1, stats.t.ppf(0.84, [2.5, 7.0]))
    assert np.allclose(q0, stats.t.ppf(0.975, [2.5, 7.0]))
