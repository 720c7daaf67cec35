"""Normal and Student-t quantiles of the 0.68 and 0.95 intervals, without scipy.

The trapezoids of docs/method.md §2.1 take the 0.68 interval as core and the 0.95 interval
as support: the 0.84 and 0.975 quantiles. The normal ones are constants; the Student-t
ones for 1 … :data:`T_DOF_MAX` degrees of freedom are a table shipped with the package
(``data/t_quantiles.npy``, made by :func:`build_t_table` with scipy and checked against
it by tests/test_quantiles.py), loaded on first use, so that importing fuzzyseg does not
import scipy.stats (0.7 s).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

#: Normal quantiles: ``scipy.stats.norm.ppf(0.84)`` and ``ppf(0.975)``.
Z_CORE = 0.994457883209753
Z_SUPPORT = 1.959963984540054
#: Largest degrees of freedom in the t table; more use this row (the two differ by < 1e-3).
T_DOF_MAX = 4096
_TABLE = Path(__file__).parent / "data" / "t_quantiles.npy"


@functools.cache
def t_table() -> tuple[np.ndarray, np.ndarray]:
    """``(core, support)``: Student-t 0.84 and 0.975 quantiles, index = degrees of freedom
    (0 … :data:`T_DOF_MAX`; index 0 is ``inf``), each (T_DOF_MAX + 1,)."""
    tab = np.load(_TABLE)
    return tab[0], tab[1]


def build_t_table() -> np.ndarray:
    """The shipped table, recomputed with scipy: (2, T_DOF_MAX + 1)."""
    from scipy import stats

    dof = np.arange(1, T_DOF_MAX + 1)
    return np.stack([np.concatenate([[np.inf], stats.t.ppf(0.84, dof)]),
                     np.concatenate([[np.inf], stats.t.ppf(0.975, dof)])])


def t_quantiles(dof: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Student-t 0.84 and 0.975 quantiles for ``dof`` (≥ 1; integers use the table, other
    values scipy)."""
    d = np.maximum(np.asarray(dof, dtype=float), 1.0)
    if np.all(d == np.round(d)) and np.all(d <= T_DOF_MAX):
        core, support = t_table()
        i = d.astype(np.int64)
        return core[i], support[i]
    from scipy import stats

    return stats.t.ppf(0.84, d), stats.t.ppf(0.975, d)
