"""Property tests for the trapezoidal fuzzy-set algebra (docs/method.md §1)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzyseg_cli import fuzzy

finite = st.floats(-50, 50, allow_nan=False)
width = st.floats(0.01, 10, allow_nan=False)


@st.composite
def trapezoids(draw):
    a = draw(finite)
    w1, w2, w3 = draw(width), draw(st.floats(0, 10)), draw(width)
    return np.array([a, a + w1, a + w1 + w2, a + w1 + w2 + w3])


def numeric_min_area(x, y, n=200001):
    lo, hi = min(x[0], y[0]), max(x[3], y[3])
    grid = np.linspace(lo, hi, n)
    m = np.minimum(fuzzy.membership(x, grid), fuzzy.membership(y, grid))
    return np.trapezoid(m, grid)


@given(trapezoids())
def test_matching_with_itself_is_one(x):
    assert np.isclose(fuzzy.matching_degree(x, x), 1.0)


@given(trapezoids(), trapezoids())
def test_matching_is_symmetric_and_bounded(x, y):
    m = fuzzy.matching_degree(x, y)
    assert np.isclose(m, fuzzy.matching_degree(y, x))
    assert 0.0 <= m <= 1.0


@given(trapezoids(), st.floats(0.1, 5))
def test_disjoint_sets_do_not_match(x, gap):
    y = x + (x[3] - x[0]) + gap
    assert fuzzy.matching_degree(x, y) == 0.0
    assert fuzzy.intersect_envelope(x, y)[1] == 0.0


@settings(max_examples=40, deadline=None)
@given(trapezoids(), trapezoids())
def test_intersection_area_is_exact(x, y):
    exact = fuzzy.intersection_area(x, y)
    assert abs(exact - numeric_min_area(x, y)) < 1e-3 * max(1.0, exact)


@given(trapezoids(), trapezoids())
def test_envelope_contains_pointwise_minimum(x, y):
    t, h = fuzzy.intersect_envelope(x, y)
    grid = np.linspace(min(x[0], y[0]) - 1, max(x[3], y[3]) + 1, 2001)
    grid = np.sort(np.concatenate([grid, x, y]))
    m = np.minimum(fuzzy.membership(x, grid), fuzzy.membership(y, grid))
    assert np.all(h * fuzzy.membership(t, grid) >= m - 1e-9)
    lo, hi = max(x[0], y[0]), min(x[3], y[3])
    if hi > lo:  # the height is the supremum of the minimum
        fine = np.linspace(lo, hi, 100001)
        peak = np.minimum(fuzzy.membership(x, fine), fuzzy.membership(y, fine)).max()
        assert peak - 1e-9 <= h <= peak + 1e-3
    assert np.all(np.diff(t) >= -1e-12)


@given(width, width, width, width)
def test_sum_of_centred_trapezoids_adds_widths(c1, s1, c2, s2):
    t = fuzzy.tsum(fuzzy.centred(c1, c1 + s1), fuzzy.centred(c2, c2 + s2))
    assert np.allclose(t, fuzzy.centred(c1 + c2, c1 + s1 + c2 + s2))
    assert np.isclose(fuzzy.area(t), fuzzy.area(fuzzy.centred(c1, c1 + s1))
                      + fuzzy.area(fuzzy.centred(c2, c2 + s2)))


def test_area_and_membership_of_a_known_trapezoid():
    t = np.array([0.0, 1.0, 3.0, 5.0])
    assert fuzzy.area(t) == 3.5
    assert np.allclose(fuzzy.membership(t, [-1, 0.5, 2, 4, 6]), [0, 0.5, 1, 0.5, 0])
    assert np.allclose(fuzzy.alpha_cut(t, 0.5), [0.5, 4.0])


def test_confidence_trapezoid_uses_student_t():
    t = fuzzy.from_confidence(1.0, dof=4)
    assert np.isclose(t[3], 2.7764451, atol=1e-6) and np.isclose(t[2], 1.1343966, atol=1e-6)


@given(st.floats(-np.pi, np.pi), st.floats(0.01, 0.5), st.floats(-0.3, 0.3))
def test_angles_match_across_the_seam(c, w, d):
    t = fuzzy.centred(w, 2 * w)
    near = fuzzy.angular_matching_degree(c, t, c + d, t)
    wrapped = fuzzy.angular_matching_degree(c, t, c + d + 2 * np.pi, t)
    assert np.isclose(near, wrapped)
    assert np.isclose(fuzzy.angular_matching_degree(np.pi - 0.01, t, -np.pi + 0.01, t),
                      fuzzy.matching_degree(t, t + 0.02))


def test_angular_envelope_across_the_seam():
    t = fuzzy.centred(0.05, 0.1)
    c, env, h = fuzzy.angular_intersect_envelope(np.pi - 0.02, t, -np.pi + 0.02, t)
    assert h > 0.5
    assert abs(abs(c) - np.pi) < 1e-9
    assert fuzzy.angular_membership(c, env, np.pi) == 1.0


def test_vectorised_over_leading_shape():
    x = np.tile([0.0, 1, 2, 3], (5, 1))
    y = x + np.arange(5)[:, None]
    m = fuzzy.matching_degree(x, y)
    assert m.shape == (5,) and m[0] == 1.0 and m[-1] == 0.0 and np.all(np.diff(m) <= 0)
