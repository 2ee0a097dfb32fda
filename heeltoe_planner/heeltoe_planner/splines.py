"""Small C2 piecewise polynomials: periodic cubic splines, splines clamped to order 2 and
quintic Hermite curves through given knot states.

Each curve is built by solving one small linear system (all output dimensions at once,
as columns of the right-hand side) with LAPACK dgesv directly: numpy.linalg.solve's
checks cost more than the solve for these ~20x20 systems.  The system's assembly and
solve is a ``SystemSolver`` (``solve_system`` here; the optimiser's compiled planner passes
one that does the same operations in compiled code).  It is evaluated, with its
first two derivatives, at all sample times at once (``sample_kernels.polynomial_derivatives``
on each sample's interval coefficients).
"""

from __future__ import annotations

import bisect
import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dgesv

from heeltoe_planner.sample_kernels import polynomial_derivatives

_MAX_DEGREE = 5
_ORDERS = np.arange(_MAX_DEGREE + 1, dtype=float)


class PiecewisePolynomial:
    """A (vector-valued) function of time given on consecutive intervals by polynomials in (t - start).

    ``breaks`` (n+1,) are increasing times (s); ``coefficients`` (n, dims, 6) hold, per
    interval and output dimension, the coefficients of powers 0..5 of the local time
    ((n, 6) is taken as dims = 1).  Outside [breaks[0], breaks[-1]] the first or last
    polynomial is extended.
    """

    def __init__(self, breaks: np.ndarray, coefficients: np.ndarray) -> None:
        self.breaks = np.asarray(breaks, dtype=float)
        coefficients = np.asarray(coefficients, dtype=float)
        if coefficients.ndim == 2:
            coefficients = coefficients[:, None, :]
        self.coefficients = coefficients
        self.dims = coefficients.shape[1]

    @functools.cached_property
    def _power_table(self) -> np.ndarray:
        """The coefficients as (6 * dims, n): power-major rows, one column per interval."""
        return np.ascontiguousarray(self.coefficients.transpose(2, 1, 0)).reshape(-1, self.coefficients.shape[0])

    def __call__(self, times: np.ndarray) -> np.ndarray:
        """Value, first and second time derivative at ``times`` (N,), in any order: array (3, dims, N)."""
        return evaluate_curves([self], [np.asarray(times, dtype=float)])

    def derivatives_at(self, time: float) -> np.ndarray:
        """Value, first and second derivative at one time: array (3, dims)."""
        breaks = self.breaks.tolist()
        index = min(max(bisect.bisect_right(breaks, time) - 1, 0), len(self.coefficients) - 1)
        local = time - breaks[index]
        # Python floats: the same IEEE operations as on arrays, without numpy's per-call cost.
        per_dim = [polynomial_derivatives(c[0], c[1], c[2], c[3], c[4], c[5], local)
                   for c in self.coefficients[index].tolist()]
        return np.array(per_dim).T


def evaluate_curves(curves: Sequence[PiecewisePolynomial], times: Sequence[np.ndarray]) -> np.ndarray:
    """Each curve (all with the same ``dims``) at its own float ``times``, in one numpy pass over
    all samples: value, first and second derivative, array (3, dims, total), the curves' samples
    one after another.  Each sample's numbers are those of evaluating its curve alone."""
    indices = [np.searchsorted(curve.breaks[1:-1], at, side="right") for curve, at in zip(curves, times)]
    tables = [np.take(curve._power_table, index, axis=1) for curve, index in zip(curves, indices)]
    local = [at - curve.breaks[index] for curve, at, index in zip(curves, times, indices)]
    if len(curves) > 1:
        tables, local = [np.concatenate(tables, axis=1)], [np.concatenate(local)]
    c = tables[0].reshape(_MAX_DEGREE + 1, curves[0].dims, -1)
    return np.array(polynomial_derivatives(c[0], c[1], c[2], c[3], c[4], c[5], local[0]))


def _end_rows(degree: int, length: float) -> tuple[list[float], list[float], list[float]]:
    """Rows r with r @ c = value, first and second derivative of sum c_k t^k at t = length."""
    powers = [length**power for power in range(degree + 1)]
    value = powers
    first = [0.0] + [power * powers[power - 1] for power in range(1, degree + 1)]
    second = [0.0, 0.0] + [power * (power - 1) * powers[power - 2] for power in range(2, degree + 1)]
    return value, first, second


@dataclass(frozen=True)
class SystemLayout:
    """Where the entries of one spline system go; it depends only on the degrees and the end
    conditions, so it is built once per shape and the knots only fill in numbers.

    Matrix entry ``cell`` (flat index) = ``factor`` * ``powers[power_index]``, ``powers`` being
    lengths[segment] ** power flattened as segment * 6 + power; afterwards ``joined`` cells get
    ``joined_value`` subtracted (the right-hand polynomial's derivative at its start).
    Right-hand-side rows ``value_rows``/``start_rows``/``end_rows`` take the knot values, start
    and end states; the solution (size, dims), flattened column by column, goes from
    ``solution_index`` to ``coefficient_index`` of the flat (segments, dims, 6) coefficients.
    """

    size: int
    cell: np.ndarray
    factor: np.ndarray
    power_index: np.ndarray
    joined: np.ndarray
    joined_value: np.ndarray
    value_rows: tuple[slice, slice]
    start_rows: slice | None
    end_rows: slice | None
    solution_index: np.ndarray
    coefficient_index: np.ndarray


@functools.lru_cache(maxsize=64)
def system_layout(degrees: tuple[int, ...], periodic: bool, clamped_start: bool, clamped_end: bool,
            dims: int) -> SystemLayout:
    """The layout (cached) of ``_solve``'s system for these degrees and end conditions: per interval the
    value at both ends, per join (and the wrap if ``periodic``) equal first and second
    derivatives, then the start and end velocity and acceleration rows."""
    segments = len(degrees)
    offsets = [0]
    for degree in degrees:
        offsets.append(offsets[-1] + degree + 1)
    size = offsets[-1]
    entries: list[tuple[int, int, float, int, int]] = []  # row, column, factor, segment, power

    def derivative_row(row: int, segment: int, order: int) -> None:
        """Row ``row`` += d^order/dt^order of interval ``segment``'s polynomial at its end."""
        for power in range(order, degrees[segment] + 1):
            factor = float(math.perm(power, order))
            entries.append((row, offsets[segment] + power, factor, segment, power - order))

    for segment in range(segments):
        entries.append((2 * segment, offsets[segment], 1.0, segment, 0))
        derivative_row(2 * segment + 1, segment, 0)
    row = 2 * segments
    joins = [(s, s + 1) for s in range(segments - 1)] + ([(segments - 1, 0)] if periodic else [])
    joined: list[tuple[int, float]] = []
    for left, right in joins:
        for order in (1, 2):
            derivative_row(row, left, order)
            joined.append((row * size + offsets[right] + order, float(order)))
            row += 1
    start_rows = end_rows = None
    if clamped_start:
        entries += [(row, 1, 1.0, 0, 0), (row + 1, 2, 2.0, 0, 0)]
        start_rows = slice(row, row + 2)
        row += 2
    if clamped_end:
        for order in (1, 2):
            derivative_row(row + order - 1, segments - 1, order)
        end_rows = slice(row, row + 2)
    rows, columns, factors, interval, powers = (np.array(column) for column in zip(*entries))
    solution_index, coefficient_index = [], []
    for segment, degree in enumerate(degrees):
        for dim in range(dims):
            for power in range(degree + 1):
                solution_index.append(dim * size + offsets[segment] + power)
                coefficient_index.append((segment * dims + dim) * (_MAX_DEGREE + 1) + power)
    return SystemLayout(
        size=size, cell=rows * size + columns, factor=factors.astype(float),
        power_index=interval * (_MAX_DEGREE + 1) + powers,
        joined=np.array([cell for cell, _ in joined], dtype=np.intp),
        joined_value=np.array([value for _, value in joined], dtype=float),
        value_rows=(slice(0, 2 * segments, 2), slice(1, 2 * segments, 2)),
        start_rows=start_rows, end_rows=end_rows, solution_index=np.array(solution_index),
        coefficient_index=np.array(coefficient_index),
    )


SystemSolver = Callable[[SystemLayout, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None], np.ndarray]
"""``solver(layout, powers, values, start, end)`` -> the coefficients (segments, dims, 6) of
``_solve``'s system: ``powers`` (segments * 6,) each interval's length to the powers 0..5,
``values`` (n+1, dims) the knot values, ``start``/``end`` (2, dims) or None; raises
ValueError for a singular system."""


def solve_system(layout: SystemLayout, powers: np.ndarray, values: np.ndarray, start: np.ndarray | None,
                 end: np.ndarray | None) -> np.ndarray:
    """The ``SystemSolver`` of the planner: the system assembled in numpy, solved by LAPACK dgesv."""
    matrix = np.zeros(layout.size * layout.size)
    matrix[layout.cell] = layout.factor * powers[layout.power_index]
    matrix[layout.joined] -= layout.joined_value
    dims = values.shape[1]
    rhs = np.zeros((layout.size, dims))
    rhs[layout.value_rows[0]] = values[:-1]
    rhs[layout.value_rows[1]] = values[1:]
    if layout.start_rows is not None:
        rhs[layout.start_rows] = start
    if layout.end_rows is not None:
        rhs[layout.end_rows] = end
    _, _, solution, info = dgesv(matrix.reshape(layout.size, layout.size), rhs)
    if info != 0:
        raise ValueError(f"spline system is singular (LAPACK dgesv info {info})")
    coefficients = np.zeros((powers.shape[0] // (_MAX_DEGREE + 1), dims, _MAX_DEGREE + 1))
    coefficients.reshape(-1)[layout.coefficient_index] = solution.ravel(order="F")[layout.solution_index]
    return coefficients


def _solve(
    knots: np.ndarray,
    values: np.ndarray,
    degrees: Sequence[int],
    periodic: bool,
    start: np.ndarray | None,
    end: np.ndarray | None,
    solver: SystemSolver = solve_system,
) -> PiecewisePolynomial:
    """Coefficients of a C2 piecewise polynomial from one square linear system.

    Per interval: the value at both ends; per join (and the wrap if ``periodic``): equal
    first and second derivatives; ``start``/``end`` (2, dims): velocity and acceleration
    at the ends.  ``values`` (n+1, dims); each dimension is one right-hand-side column.
    The system's shape comes from ``system_layout`` (cached), its numbers from the knot spacing;
    ``solver`` assembles and solves it.
    """
    knot_list = knots.tolist()
    lengths = [after - before for before, after in itertools.pairwise(knot_list)]
    if not all(length > 0.0 for length in lengths):
        raise ValueError(f"spline knots must increase strictly, got {knots}")
    layout = system_layout(tuple(degrees), periodic, start is not None, end is not None, values.shape[1])
    # Powers by Python's float power (C pow): numpy's power rounds differently in the last bit.
    powers = np.array([length**power for length in lengths for power in range(_MAX_DEGREE + 1)])
    return PiecewisePolynomial(knots, solver(layout, powers, values, start, end))


def periodic_cubic_spline(knots: ArrayLike, values: ArrayLike, solver: SystemSolver = solve_system
                          ) -> PiecewisePolynomial:
    """C2 periodic cubic spline through (knots[i], values[i]); values[-1] must equal values[0].

    The period is knots[-1] - knots[0]; evaluate it at times reduced into that range.
    ``solver`` solves its linear system (``SystemSolver``).
    """
    knot_times = np.asarray(knots, dtype=float)
    knot_values = np.asarray(values, dtype=float)
    if knot_values[-1] != knot_values[0]:
        raise ValueError("a periodic spline must end at its start value")
    return _solve(knot_times, knot_values[:, None], [3] * (len(knot_times) - 1), True, None, None, solver)


def clamped_degrees(segments: int) -> list[int]:
    """The degrees of a ``clamped_spline``'s ``segments`` intervals."""
    return [5] if segments == 1 else [4] + [3] * (segments - 2) + [4]


def clamped_spline(
    knots: ArrayLike,
    values: ArrayLike,
    start: ArrayLike,
    end: ArrayLike,
    solver: SystemSolver = solve_system,
) -> PiecewisePolynomial:
    """C2 spline through (knots[i], values[i]) with (velocity, acceleration) given at both ends.

    ``values`` (n+1,) or (n+1, dims) for a vector-valued spline, whose ``start`` and
    ``end`` are then (2, dims): velocities, then accelerations.  Interior intervals are
    cubic; the first and last are quartic, which supplies the two extra degrees of freedom
    the end accelerations need (quintic if only one interval).  ``solver`` solves its
    linear system (``SystemSolver``).
    """
    knot_times = np.asarray(knots, dtype=float)
    knot_values = np.asarray(values, dtype=float).reshape(len(knot_times), -1)
    dims = knot_values.shape[1]
    segments = len(knot_times) - 1
    degrees = clamped_degrees(segments)
    start_state = np.asarray(start, dtype=float).reshape(2, dims)
    end_state = np.asarray(end, dtype=float).reshape(2, dims)
    return _solve(knot_times, knot_values, degrees, False, start_state, end_state, solver)


def concatenate(pieces: Sequence[PiecewisePolynomial]) -> PiecewisePolynomial:
    """Join piecewise polynomials whose break ranges meet end to start into one."""
    breaks = [pieces[0].breaks]
    for previous, piece in itertools.pairwise(pieces):
        if piece.breaks[0] != previous.breaks[-1]:
            raise ValueError("concatenated pieces must meet end to start")
        breaks.append(piece.breaks[1:])
    return PiecewisePolynomial(
        np.concatenate(breaks),
        np.concatenate([piece.coefficients for piece in pieces]),
    )


def constant(start: float, stop: float, value: float) -> PiecewisePolynomial:
    """The constant ``value`` on [start, stop]."""
    coefficients = np.zeros((1, 1, _MAX_DEGREE + 1))
    coefficients[0, 0, 0] = value
    return PiecewisePolynomial(np.array([start, stop]), coefficients)


def quintic_hermite(
    knots: ArrayLike, values: ArrayLike, rates: ArrayLike, accelerations: ArrayLike
) -> PiecewisePolynomial:
    """The piecewise quintic taking, at every knot, the given value, rate and acceleration.

    ``values``, ``rates``, ``accelerations`` (n+1, dims) (or (n+1,) for one dimension);
    each interval's quintic is fixed by the six end conditions, so the curve is C2 by
    construction, whatever the knot rates and accelerations are.
    """
    knot_times = np.asarray(knots, dtype=float)
    lengths = np.diff(knot_times)
    if np.any(lengths <= 0.0):
        raise ValueError(f"spline knots must increase strictly, got {knot_times}")
    states = [np.asarray(array, dtype=float).reshape(len(knot_times), -1) for array in (values, rates, accelerations)]
    dims = states[0].shape[1]
    coefficients = np.zeros((len(lengths), dims, _MAX_DEGREE + 1))
    start_rows = np.zeros((3, _MAX_DEGREE + 1))
    start_rows[0, 0], start_rows[1, 1], start_rows[2, 2] = 1.0, 1.0, 2.0
    for segment, length in enumerate(lengths.tolist()):
        matrix = np.vstack((start_rows, np.array(_end_rows(_MAX_DEGREE, length))))
        rhs = np.vstack([state[segment] for state in states] + [state[segment + 1] for state in states])
        coefficients[segment] = np.linalg.solve(matrix, rhs).T
    return PiecewisePolynomial(knot_times, coefficients)


def shape_preserving_rates(knots: ArrayLike, values: ArrayLike) -> np.ndarray:
    """Knot rates (n+1,) of a monotone (Fritsch-Butland, as PCHIP) Hermite interpolant, zero at both ends.

    An interior knot where the neighbouring chords change sign (a local extremum) or one
    is flat gets rate 0; elsewhere the weighted harmonic mean of the two chord slopes (the
    rates with which PCHIP's cubic stays monotone where its knots are).  The zero end rates
    join a curve at rest before and after.
    """
    knot_times = np.asarray(knots, dtype=float)
    lengths = np.diff(knot_times)
    slopes = np.diff(np.asarray(values, dtype=float)) / lengths
    rates = np.zeros(len(knot_times))
    for k in range(1, len(knot_times) - 1):
        before, after = slopes[k - 1], slopes[k]
        if before * after <= 0.0:
            continue
        weight_before = 2.0 * lengths[k] + lengths[k - 1]
        weight_after = lengths[k] + 2.0 * lengths[k - 1]
        rates[k] = (weight_before + weight_after) / (weight_before / before + weight_after / after)
    return rates
