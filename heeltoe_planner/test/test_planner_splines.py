"""The C2 spline builders: interpolation, end conditions, continuity, periodicity."""

import numpy as np
import pytest
from scipy.interpolate import PPoly

from heeltoe_planner.splines import clamped_spline, concatenate, constant, periodic_cubic_spline

EPSILON = 1e-8


def jumps(curve, time):
    """|right limit - left limit| of value, first and second derivative at ``time``.

    Each limit is the linear extrapolation from two points on its side, exact to O(EPSILON^2).
    """
    offsets = np.array([-2.0, -1.0, 1.0, 2.0]) * EPSILON
    samples = curve(time + offsets)[:, 0]
    left = 2 * samples[:, 1] - samples[:, 0]
    right = 2 * samples[:, 2] - samples[:, 3]
    return np.abs(right - left)


@pytest.mark.parametrize("knots", [[0.0, 0.7, 1.5], [0.0, 0.3, 0.5, 1.2, 2.0], [1.0, 1.1, 1.9, 2.0]])
def test_clamped_spline_interpolates_and_meets_end_derivatives(knots):
    values = np.sin(np.arange(len(knots)) * 1.3)
    start, end = (0.4, -2.0), (-1.1, 3.0)
    curve = clamped_spline(knots, values, start, end)
    value, first, second = curve(np.array(knots))[:, 0]
    np.testing.assert_allclose(value, values, atol=1e-12)
    assert (first[0], second[0]) == pytest.approx(start, abs=1e-10)
    # The last knot is evaluated on the last interval's own polynomial (the search clips).
    assert (first[-1], second[-1]) == pytest.approx(end, abs=1e-10)
    for knot in knots[1:-1]:
        assert np.all(jumps(curve, knot) < 1e-6)


def test_periodic_spline_wraps_with_c2():
    knots = [0.0, 0.4, 1.0, 1.3, 2.0]
    values = [1.0, 2.0, -1.0, 0.5, 1.0]
    curve = periodic_cubic_spline(knots, values)
    np.testing.assert_allclose(curve(np.array(knots))[0, 0], values, atol=1e-12)
    start = curve.derivatives_at(0.0)
    end = curve.derivatives_at(2.0)
    np.testing.assert_allclose(start, end, atol=1e-10)
    with pytest.raises(ValueError):
        periodic_cubic_spline(knots, [1.0, 2.0, -1.0, 0.5, 1.1])


def test_concatenate_keeps_each_piece():
    joined = concatenate([constant(0.0, 1.0, 2.0), clamped_spline([1.0, 2.0, 3.0], [2.0, 5.0, 2.0], (0, 0), (0, 0))])
    value = joined(np.array([0.5, 1.0, 2.0, 3.0]))[0, 0]
    np.testing.assert_allclose(value, [2.0, 2.0, 5.0, 2.0], atol=1e-12)
    with pytest.raises(ValueError):
        concatenate([constant(0.0, 1.0, 2.0), constant(1.5, 2.0, 2.0)])
    with pytest.raises(ValueError):
        clamped_spline([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], (0, 0), (0, 0))


def test_vector_valued_spline_equals_one_spline_per_dimension():
    knots = [0.0, 0.5, 1.0]
    first = clamped_spline(knots, [0.0, 1.0, 0.0], (0, 0), (0, 0))
    second = clamped_spline(knots, [1.0, -1.0, 2.0], (1, 0), (0, 3))
    both = clamped_spline(knots, [[0.0, 1.0], [1.0, -1.0], [0.0, 2.0]], [[0, 1], [0, 0]], [[0, 0], [0, 3]])
    times = np.linspace(-0.1, 1.1, 9)
    np.testing.assert_allclose(both(times), np.concatenate((first(times), second(times)), axis=1), atol=1e-12, rtol=0)


def reference(curve, times):
    """The curve by scipy's PPoly (value, first, second derivative), an independent evaluator."""
    ppoly = PPoly(curve.coefficients[:, 0, ::-1].T, curve.breaks)
    return np.array([ppoly(times, nu) for nu in range(3)])[:, None, :]


def test_piecewise_evaluation_matches_scipy_in_any_order():
    """Sorted, wrapped (sorted runs) and shuffled times give scipy's values at every sample."""
    curve = concatenate(
        [constant(0.0, 0.3, 0.0), clamped_spline([0.3, 0.5, 0.9, 1.4], [0.0, 0.2, -0.1, 0.0], (0, 0), (0, 0)),
         constant(1.4, 2.0, 0.0)]
    )
    rng = np.random.default_rng(5)
    sorted_times = np.linspace(-0.2, 2.2, 301)
    for times in (sorted_times, np.roll(sorted_times, 97), rng.permutation(sorted_times), np.array([0.7])):
        np.testing.assert_allclose(curve(times), reference(curve, times), atol=1e-12, rtol=0)
