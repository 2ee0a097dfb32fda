"""``plan_cycle`` with its samples computed in one numba loop: the optimiser's evaluation path.

The per-sample maths is ``sample_kernels``' (the same functions the numpy planner runs on
whole arrays), compiled here by numba; this module adds the loop over samples and feet and
the interval look-ups, and, for the feet's default curves (the evaluation's), the splines'
set-up from the planner's knots (``hip_knots``, ``foot_knots``) in the same compiled call, so
that planning a gait is ``validate`` and one call.  It lives with the other compiled kernels, in the package
that depends on numba, so that the planner package (and the pattern server on top of it)
stays free of numba (tests/test_layout.py); the optimiser's evaluation imports it.  Compilation
happens in ``warm_up``, which callers run before they time or parallelise anything; numba
caches the machine code on disk, so later processes load it.  Division follows numpy's
rules (a straight leg's rates are inf, as in the numpy planner, and that sample is reported).
"""

from __future__ import annotations

import functools
from array import array
from collections.abc import Callable

import numba
import numpy as np
from numba.extending import register_jitable

from heeltoe_planner import sample_kernels
from heeltoe_planner.foot_trajectory import (
    FIRST_HEEL_PHASE,
    PHASE_ORDER,
    SWING_PHASE,
    FootInterpolation,
    PitchInterpolation,
    SwingInterpolation,
    foot_contacts,
    foot_knots,
)
from heeltoe_planner.gait import (
    GaitCycle,
    GaitTrajectory,
    computed_times,
    gait_cycle,
    whole_cycle,
)
from heeltoe_planner.gait_parameters import GaitParameters, validate
from heeltoe_planner.hip_trajectory import hip_knots
from heeltoe_planner.inverse_kinematics import DEFAULT_MIN_KNEE_ANGLE, leg_constants, raise_first_failure
from heeltoe_planner.robot_model import RobotModel
from heeltoe_planner.splines import SystemLayout, clamped_degrees, solve_system, system_layout

from .model_cache import feet_alike, legs_alike, per_model

_compile = numba.njit(cache=True, error_model="numpy")
# A kernel that calls another one: numba compiles the callee where it is called.
register_jitable(error_model="numpy")(sample_kernels.rotated_with_derivative)
_polynomial: Callable[..., tuple[float, float, float]] = _compile(sample_kernels.polynomial_derivatives)
_periodic_time: Callable[..., float] = _compile(sample_kernels.periodic_time)
_foot_clock: Callable[..., tuple[float, float]] = _compile(sample_kernels.foot_clock)
_rolling_ankle: Callable[..., tuple[float, ...]] = _compile(sample_kernels.rolling_ankle)
_leg_joints: Callable[..., tuple[float, ...]] = _compile(sample_kernels.leg_joints)


@_compile
def _curve(breaks: np.ndarray, coefficients: np.ndarray, time: float) -> tuple[float, float, float]:
    """Value and two derivatives of one dimension of a piecewise polynomial (breaks (n+1,), that
    dimension's coefficients (n, 6), a ``splines.PiecewisePolynomial``'s [:, dim]) at ``time``.
    (The dimension is picked by the caller, not passed: numba would compile one ``_curve`` per
    literal dimension.)"""
    index = 0
    while index < breaks.shape[0] - 2 and breaks[index + 1] <= time:
        index += 1
    c = coefficients[index]
    return _polynomial(c[0], c[1], c[2], c[3], c[4], c[5], time - breaks[index])


@_compile
def _sample_kernel(
    times: np.ndarray, hip_x_breaks: np.ndarray, hip_x: np.ndarray, hip_z_breaks: np.ndarray, hip_z: np.ndarray,
    speed: float, period: float, step_period: float, step_length: float, phase_starts: np.ndarray,
    phase_order: np.ndarray, pitch_breaks: np.ndarray, pitch: np.ndarray, swing_breaks: np.ndarray,
    right_swing: np.ndarray, left_swing: np.ndarray, right_pivots: np.ndarray, left_pivots: np.ndarray,
    hip_offsets: np.ndarray, legs: np.ndarray, min_knee_angle: float, count: int,
    coordinates: np.ndarray, ankle: np.ndarray, phase: np.ndarray, knee: np.ndarray, shortfall: np.ndarray,
) -> bool:
    """Fill the output arrays (as ``gait_cycle`` takes them, ``shortfall`` (3, 2, N)) for the
    first ``count`` samples: piecewise polynomials as breaks and (n, dims, 6) coefficients, each
    foot's swing (n, 2, 6) and pivots (2, 4), ``hip_offsets`` (2, 2) and ``legs`` (2, 4) as
    ``inverse_kinematics.leg_constants``.  Returns whether any shortfall is positive (a leg fails)."""
    # Three passes over the samples (hip, feet, legs), each short enough for the processor to
    # overlap consecutive samples; the legs read back the stored hip and ankle values.
    for sample in range(count):
        time = times[sample]
        hx, hx_rate, hx_acceleration = _curve(hip_x_breaks, hip_x[:, 0], _periodic_time(time, hip_x_breaks[0], period))
        hz, hz_rate, hz_acceleration = _curve(hip_z_breaks, hip_z[:, 0], _periodic_time(time, hip_z_breaks[0], period))
        coordinates[0, sample, 6], coordinates[0, sample, 7] = hx + speed * time, hz
        coordinates[1, sample, 6], coordinates[1, sample, 7] = hx_rate + speed, hz_rate
        coordinates[2, sample, 6], coordinates[2, sample, 7] = hx_acceleration, hz_acceleration
    for side in range(2):
        swing = right_swing if side == 0 else left_swing
        pivots = right_pivots if side == 0 else left_pivots
        for sample in range(count):
            local, x_offset = _foot_clock(times[sample], side, step_period, step_length)
            foot_phase = 0
            while foot_phase < phase_starts.shape[0] and phase_starts[foot_phase] <= local:
                foot_phase += 1
            foot_phase -= 1
            phase[sample, side] = phase_order[foot_phase]
            foot = _curve(pitch_breaks, pitch[:, 0], local)
            if foot_phase == SWING_PHASE:
                x, x_rate, x_acceleration = _curve(swing_breaks, swing[:, 0], local)
                z, z_rate, z_acceleration = _curve(swing_breaks, swing[:, 1], local)
            else:
                pivot = pivots[1 if foot_phase >= FIRST_HEEL_PHASE else 0]
                x, z, x_rate, z_rate, x_acceleration, z_acceleration = _rolling_ankle(
                    pivot[0], pivot[1], pivot[2], pivot[3], foot[0], foot[1], foot[2])
            ankle[0, 0, side, sample], ankle[0, 1, side, sample], ankle[0, 2, side, sample] = x + x_offset, z, foot[0]
            ankle[1, 0, side, sample], ankle[1, 1, side, sample], ankle[1, 2, side, sample] = x_rate, z_rate, foot[1]
            ankle[2, 0, side, sample], ankle[2, 1, side, sample], ankle[2, 2, side, sample] = (
                x_acceleration, z_acceleration, foot[2])
    failed = False
    for side in range(2):
        thigh, shank, thigh_offset, shank_offset = legs[side, 0], legs[side, 1], legs[side, 2], legs[side, 3]
        for sample in range(count):
            joint_x = coordinates[0, sample, 6] + hip_offsets[0, side]
            joint_z = coordinates[0, sample, 7] + hip_offsets[1, side]
            relative = (ankle[0, 0, side, sample] - joint_x, ankle[0, 1, side, sample] - joint_z,
                        ankle[1, 0, side, sample] - coordinates[1, sample, 6],
                        ankle[1, 1, side, sample] - coordinates[1, sample, 7],
                        ankle[2, 0, side, sample] - coordinates[2, sample, 6],
                        ankle[2, 1, side, sample] - coordinates[2, sample, 7])
            foot = (ankle[0, 2, side, sample], ankle[1, 2, side, sample], ankle[2, 2, side, sample])
            joints = _leg_joints(joint_x, joint_z, relative, foot, thigh, shank, thigh_offset, shank_offset,
                                 min_knee_angle)
            for order in range(3):
                for joint in range(3):
                    coordinates[order, sample, 3 * side + joint] = joints[3 * order + joint]
            knee[0, side, sample] = joints[9]
            knee[1, side, sample] = joints[10]
            for row in range(3):
                shortfall[row, side, sample] = joints[11 + row]
                failed = failed or joints[11 + row] > 0.0
    return failed


@_compile
def _mirror_first_step(step_length: float, coordinates: np.ndarray, ankle: np.ndarray, phase: np.ndarray,
                       knee: np.ndarray, shortfall: np.ndarray) -> None:
    """Fill the second half of ``_sample_kernel``'s output arrays (N even) from the first: on
    a robot whose legs are alike, sample k + N/2 (one step period T_c later) is sample k with
    the legs swapped and every world x D_c = ``step_length`` (m) ahead, the hip's drift being
    periodic in T_c and V T_c = D_c; rates and accelerations, heights and pitches are equal
    (``gait.with_mirrored_step``'s operations, so its numbers to the bit)."""
    half = coordinates.shape[1] // 2
    for sample in range(half):
        later = sample + half
        for order in range(3):
            for joint in range(3):
                coordinates[order, later, joint] = coordinates[order, sample, 3 + joint]
                coordinates[order, later, 3 + joint] = coordinates[order, sample, joint]
            coordinates[order, later, 7] = coordinates[order, sample, 7]
            coordinates[order, later, 8] = coordinates[order, sample, 8]
        coordinates[0, later, 6] = coordinates[0, sample, 6] + step_length
        coordinates[1, later, 6] = coordinates[1, sample, 6]
        coordinates[2, later, 6] = coordinates[2, sample, 6]
        for side in range(2):
            other = 1 - side
            for order in range(3):
                for axis in range(3):
                    ankle[order, axis, side, later] = ankle[order, axis, other, sample]
            ankle[0, 0, side, later] += step_length
            phase[later, side] = phase[sample, other]
            knee[0, side, later] = knee[0, other, sample] + step_length
            knee[1, side, later] = knee[1, other, sample]
            for row in range(3):
                shortfall[row, side, later] = shortfall[row, other, sample]


@_compile
def _spline_system_kernel(size: int, cell: np.ndarray, factor: np.ndarray, power_index: np.ndarray,
                          joined: np.ndarray, joined_value: np.ndarray, start_row: int, end_row: int,
                          solution_index: np.ndarray, coefficient_index: np.ndarray, powers: np.ndarray,
                          values: np.ndarray, start: np.ndarray, end: np.ndarray, coefficients: np.ndarray) -> None:
    """``splines.solve_system``'s operations, in the same order, into ``coefficients`` (flat,
    zeros): the layout's arrays and its start and end rows (-1: none), ``start``/``end``
    (2, dims) read only when their row is given.  numba's solve calls the same LAPACK dgesv as
    scipy's wrapper (scipy.linalg.cython_lapack), so the solution is the same to the bit; it
    raises LinAlgError for a singular or non-finite system."""
    matrix = np.zeros(size * size)
    for entry in range(cell.shape[0]):
        matrix[cell[entry]] = factor[entry] * powers[power_index[entry]]
    for entry in range(joined.shape[0]):
        matrix[joined[entry]] -= joined_value[entry]
    dims = values.shape[1]
    rhs = np.zeros((size, dims))
    for knot in range(values.shape[0] - 1):
        for dim in range(dims):
            rhs[2 * knot, dim] = values[knot, dim]
            rhs[2 * knot + 1, dim] = values[knot + 1, dim]
    for row in range(2):
        for dim in range(dims):
            if start_row >= 0:
                rhs[start_row + row, dim] = start[row, dim]
            if end_row >= 0:
                rhs[end_row + row, dim] = end[row, dim]
    solution = np.linalg.solve(matrix.reshape(size, size), rhs)
    for entry in range(coefficient_index.shape[0]):
        index = solution_index[entry]
        coefficients[coefficient_index[entry]] = solution[index % size, index // size]


_NO_END_STATE = np.zeros((2, 1))
"""``_spline_system_kernel``'s start or end input of a spline without that end condition."""


def compiled_system_solver(layout: SystemLayout, powers: np.ndarray, values: np.ndarray, start: np.ndarray | None,
                           end: np.ndarray | None) -> np.ndarray:
    """``splines.solve_system`` by the compiled kernel, the same numbers to the bit; a system
    the kernel refuses (singular, or not finite) goes to ``solve_system`` itself, which reports it."""
    values = np.ascontiguousarray(values, dtype=float)
    coefficients = np.zeros((powers.shape[0] // 6, values.shape[1], 6))
    start_row = -1 if layout.start_rows is None else layout.start_rows.start
    end_row = -1 if layout.end_rows is None else layout.end_rows.start
    try:
        _spline_system_kernel(layout.size, layout.cell, layout.factor, layout.power_index, layout.joined,
                              layout.joined_value, start_row, end_row, layout.solution_index,
                              layout.coefficient_index, powers, values,
                              _NO_END_STATE if start is None else np.ascontiguousarray(start, dtype=float),
                              _NO_END_STATE if end is None else np.ascontiguousarray(end, dtype=float),
                              coefficients.reshape(-1))
    except np.linalg.LinAlgError:
        return solve_system(layout, powers, values, start, end)
    return coefficients


@per_model
def _leg_arrays(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's model-only inputs: hip joint offsets (2, 2) [x, z] x side (m) and
    ``inverse_kinematics.leg_constants`` (2, 4), read-only."""
    hip_offsets = np.array([leg.hip for leg in model.legs]).T
    hip_offsets.flags.writeable = False
    return hip_offsets, leg_constants(model.legs)


def evaluate(trajectory: GaitTrajectory, times: np.ndarray, min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE) -> GaitCycle:
    """``trajectory.evaluate(times, min_knee_angle)`` computed by the compiled kernel (same
    results to rounding, same InverseKinematicsError)."""
    times = np.ascontiguousarray(times, dtype=float)
    count = times.shape[0]
    hip, feet = trajectory.hip, trajectory.feet
    coordinates = np.zeros((3, count, 9))
    ankle = np.empty((3, 3, 2, count))
    phase = np.empty((count, 2), dtype=np.int8)
    knee = np.empty((2, 2, count))
    shortfall = np.empty((3, 2, count))
    model = trajectory.model
    hip_offsets, legs = _leg_arrays(model)
    if _sample_kernel(
            times, hip.x_drift.breaks, hip.x_drift.coefficients, hip.z.breaks, hip.z.coefficients, hip.speed,
            hip.period, trajectory.params.step_period, trajectory.params.step_length, feet[0].phase_starts,
            PHASE_ORDER, feet[0].pitch.breaks, feet[0].pitch.coefficients, feet[0].swing.breaks,
            feet[0].swing.coefficients, feet[1].swing.coefficients, feet[0].pivots, feet[1].pivots,
            hip_offsets, legs, min_knee_angle, count, coordinates, ankle, phase, knee, shortfall):
        raise_first_failure(times, overreach=shortfall[0], underreach=shortfall[1], knee_straight=shortfall[2])
    return gait_cycle(trajectory.params, model, times, coordinates, ankle, phase, knee)


_HIP_SYSTEM, _Z_SYSTEM, _PITCH_SYSTEM, _SWING_SYSTEM = range(4)
"""``_plan_kernel``'s spline systems: the hip's x drift and z, the foot pitch's rolling part, the swing ankle."""
_EXPONENTS = np.arange(6.0)
"""The powers 0..5 an interval's length is raised to, read by ``_plan_kernel`` at run time: a
power the compiler sees as a constant may become a multiplication, which can round otherwise
than the C pow that ``splines._solve`` calls."""


@functools.cache
def _packed_layouts(pitch_segments: int) -> tuple[np.ndarray, ...]:
    """The ``SystemLayout`` of each of ``_plan_kernel``'s four systems (the default feet's
    clamped curves, the pitch's of ``pitch_segments`` intervals), packed into few arrays:
    ``meta`` (4, 9) int per system [size, start row, end row (-1: none), then the start and stop
    of its cell entries, its joined cells and its solution entries]; ``cells`` (2, n) [cell,
    power_index]; ``factors`` (n,); ``joined`` (m,); ``joined_values`` (m,); ``solution`` (2, k)
    [solution_index, coefficient_index].  Shared by every call: not to be written to (left
    writeable, as ``SystemLayout``'s arrays are, so that numba compiles ``_spline_system_kernel``
    once for both)."""
    layouts = (
        system_layout((3,) * 4, True, False, False, 1),
        system_layout((3,) * 4, True, False, False, 1),
        system_layout(tuple(clamped_degrees(pitch_segments)), False, True, True, 1),
        system_layout(tuple(clamped_degrees(2)), False, True, True, 2),
    )
    meta, ends = [], [0, 0, 0]
    for layout in layouts:
        row = [layout.size, -1 if layout.start_rows is None else layout.start_rows.start,
               -1 if layout.end_rows is None else layout.end_rows.start]
        for part, length in enumerate((layout.cell.shape[0], layout.joined.shape[0], layout.solution_index.shape[0])):
            row += [ends[part], ends[part] + length]
            ends[part] += length
        meta.append(row)
    packed = (
        np.array(meta, dtype=np.intp),
        np.array([np.concatenate([layout.cell for layout in layouts]),
                  np.concatenate([layout.power_index for layout in layouts])], dtype=np.intp),
        np.concatenate([layout.factor for layout in layouts]),
        np.concatenate([layout.joined for layout in layouts]).astype(np.intp),
        np.concatenate([layout.joined_value for layout in layouts]),
        np.array([np.concatenate([layout.solution_index for layout in layouts]),
                  np.concatenate([layout.coefficient_index for layout in layouts])], dtype=np.intp),
    )
    return packed


@_compile
def _increasing(knots: np.ndarray) -> bool:
    """Whether ``knots`` increase strictly, as ``splines._solve`` requires (its lengths all > 0)."""
    for index in range(knots.shape[0] - 1):  # noqa: SIM110 - a loop numba compiles, not a generator
        if not knots[index + 1] - knots[index] > 0.0:
            return False
    return True


@_compile
def _solve_spline(layout: np.ndarray, knots: np.ndarray, values: np.ndarray, start: np.ndarray, end: np.ndarray,
                  exponents: np.ndarray, cells: np.ndarray, factors: np.ndarray, joined: np.ndarray,
                  joined_values: np.ndarray, solution: np.ndarray) -> np.ndarray:
    """``splines._solve``'s coefficients (segments, dims, 6) of the system whose ``meta`` row of
    ``_packed_layouts`` is ``layout`` (a row, not its index: numba would compile one function per
    literal index) through ``knots`` (n+1,) and ``values`` (n+1, dims), ``start``/``end`` (2, dims) read if that
    system has them, the knots increasing strictly (``_increasing``).  The same operations: the
    interval lengths' powers by pow (``exponents`` 0..5), then ``_spline_system_kernel``."""
    segments = knots.shape[0] - 1
    powers = np.empty(6 * segments)
    for segment in range(segments):
        length = knots[segment + 1] - knots[segment]
        for power in range(6):
            powers[6 * segment + power] = length ** exponents[power]
    size, start_row, end_row, cell_start, cell_stop, joined_start, joined_stop, solution_start, solution_stop = (
        layout[0], layout[1], layout[2], layout[3], layout[4], layout[5], layout[6], layout[7], layout[8])
    coefficients = np.zeros((segments, values.shape[1], 6))
    _spline_system_kernel(size, cells[0, cell_start:cell_stop], factors[cell_start:cell_stop],
                          cells[1, cell_start:cell_stop], joined[joined_start:joined_stop],
                          joined_values[joined_start:joined_stop], start_row, end_row,
                          solution[0, solution_start:solution_stop], solution[1, solution_start:solution_stop],
                          powers, values, start, end, coefficients.reshape(-1))
    return coefficients


_PLANNED, _LEG_FAILS, _KNOTS_REFUSED = range(3)
"""``_plan_kernel``'s outcomes: every sample planned; a leg fails (a shortfall is positive); a
spline's knots do not increase strictly (the splines' own code reports it)."""


_HIP = 0
_PHASE_STARTS = _HIP + 4 * 5  # the hip's 2 splines x (5 knot times, 5 values)
_SWING_KNOTS = _PHASE_STARTS + 5  # the foot's 5 phase starts
_FEET = _SWING_KNOTS + 3  # the swing's 3 knots
_SCALARS = _FEET + 2 * 10  # per side 2 pivots x 4 numbers and the mid-swing ankle x, z
_PITCH = _SCALARS + 5  # speed, cycle and step periods, step length, sample spacing
"""Where each part of ``_plan_kernel``'s numbers starts (see ``_gait_numbers``): each offset is
the one before plus that part's length."""


def _gait_numbers(params: GaitParameters, model: RobotModel, count: int) -> np.ndarray:
    """The per-gait numbers ``_plan_kernel`` reads, in one array: from ``_HIP`` the hip's knots
    (4 x 5, ``hip_knots``); from ``_PHASE_STARTS`` and ``_SWING_KNOTS`` those of ``foot_knots``;
    from ``_FEET`` per side its pivots (2 x 4, as ``FootTrajectory.pivots``) and its mid-swing
    ankle x, z (m); from ``_SCALARS`` the speed (m/s), the cycle and step periods (s), the step
    length (m) and the spacing of the ``count`` samples (s); from ``_PITCH`` the rolling pitch's
    knots (s), then its values (rad)."""
    phase_starts, pitch_knots, pitch_values, swing_knots = foot_knots(params)
    x_times, x_values, z_times, z_values = hip_knots(params)
    numbers = [*x_times, *x_values, *z_times, *z_values, *phase_starts, *swing_knots]
    for leg in model.legs:
        toe_contact, heel_contact = foot_contacts(params, leg)
        numbers += [*toe_contact, *leg.toe, *heel_contact, *leg.heel, params.swing_mid_x,
                    leg.ankle_height + params.swing_height]
    period = params.cycle_period
    numbers += [params.speed, period, params.step_period, params.step_length, period / count, *pitch_knots,
                *pitch_values]
    return np.frombuffer(array("d", numbers))  # np.array parses a list of floats several times slower


@_compile
def _plan_kernel(
    numbers: np.ndarray, phase_order: np.ndarray, alike: bool, mirrored: bool, exponents: np.ndarray, meta: np.ndarray,
    cells: np.ndarray, factors: np.ndarray, joined: np.ndarray, joined_values: np.ndarray, solution: np.ndarray,
    hip_offsets: np.ndarray, legs: np.ndarray, min_knee_angle: float, times: np.ndarray, coordinates: np.ndarray,
    ankle: np.ndarray, phase: np.ndarray, knee: np.ndarray, shortfall: np.ndarray,
) -> int:
    """``GaitTrajectory`` with the default ``FootInterpolation`` and its ``_sample_kernel`` at the
    uniform sample times (written to ``times``), the same operations in one call: ``numbers`` as
    ``_gait_numbers`` gives them, ``phase_order`` the FootPhase of each phase; ``alike``: the
    right foot's swing serves both (``gait.alike_feet``); ``mirrored``: the second step's samples are
    the first's (``_mirror_first_step``; the legs alike and N even); the systems' layouts from
    ``_packed_layouts``.  Returns ``_PLANNED``, ``_LEG_FAILS`` or ``_KNOTS_REFUSED``."""
    hip = numbers[_HIP:_PHASE_STARTS].copy().reshape(4, 5)
    phase_starts = numbers[_PHASE_STARTS:_SWING_KNOTS].copy()
    swing_knots = numbers[_SWING_KNOTS:_FEET].copy()
    feet = numbers[_FEET:_SCALARS].copy().reshape(2, 10)
    pivots = feet[:, :8].copy().reshape(2, 2, 4)
    speed, period, step_period, step_length, spacing = (
        numbers[_SCALARS], numbers[_SCALARS + 1], numbers[_SCALARS + 2], numbers[_SCALARS + 3], numbers[_SCALARS + 4])
    pitch_curve = numbers[_PITCH:].copy().reshape(2, -1)
    if not (_increasing(hip[0]) and _increasing(hip[2]) and _increasing(pitch_curve[0]) and _increasing(swing_knots)):
        return _KNOTS_REFUSED
    none = np.zeros((2, 1))
    hip_x = _solve_spline(meta[_HIP_SYSTEM], hip[0], hip[1].copy().reshape(-1, 1), none, none, exponents, cells,
                          factors, joined, joined_values, solution)
    hip_z = _solve_spline(meta[_Z_SYSTEM], hip[2], hip[3].copy().reshape(-1, 1), none, none, exponents, cells,
                          factors, joined, joined_values, solution)
    rolling = _solve_spline(meta[_PITCH_SYSTEM], pitch_curve[0], pitch_curve[1].copy().reshape(-1, 1), none, none,
                            exponents, cells, factors, joined, joined_values, solution)
    # The pitch: 0 before the first rolling knot, the rolling curve, 0 after the last (``concatenate``).
    knots = pitch_curve.shape[1]
    pitch_breaks = np.empty(knots + 2)
    pitch_breaks[0] = 0.0
    pitch_breaks[1:knots + 1] = pitch_curve[0]
    pitch_breaks[knots + 1] = period
    pitch = np.zeros((knots + 1, 1, 6))
    pitch[1:knots] = rolling
    lift_off = _curve(pitch_breaks, pitch[:, 0], swing_knots[0])
    strike = _curve(pitch_breaks, pitch[:, 0], swing_knots[2])
    swings = np.empty((2, 2, 2, 6))
    for side in range(1 if alike else 2):
        values = np.empty((3, 2))
        ends = np.empty((2, 2, 2))  # lift-off, strike x [rate, acceleration] x [x, z]
        for end in range(2):
            pivot, state = pivots[side, end], lift_off if end == 0 else strike
            rolled = _rolling_ankle(pivot[0], pivot[1], pivot[2], pivot[3], state[0], state[1], state[2])
            values[2 * end, 0], values[2 * end, 1] = rolled[0], rolled[1]
            ends[end, 0, 0], ends[end, 0, 1] = rolled[2], rolled[3]
            ends[end, 1, 0], ends[end, 1, 1] = rolled[4], rolled[5]
        values[1, 0], values[1, 1] = feet[side, 8], feet[side, 9]
        swings[side] = _solve_spline(meta[_SWING_SYSTEM], swing_knots, values, ends[0], ends[1], exponents, cells,
                                     factors, joined, joined_values, solution)
    if alike:
        swings[1] = swings[0]
    for sample in range(times.shape[0]):
        times[sample] = sample * spacing
    hip_x_breaks = hip[0].copy()
    hip_z_breaks = hip[2].copy()
    computed = times.shape[0] // 2 if mirrored else times.shape[0]
    failed = _sample_kernel(times, hip_x_breaks, hip_x, hip_z_breaks, hip_z, speed, period, step_period, step_length,
                            phase_starts, phase_order, pitch_breaks, pitch, swing_knots, swings[0], swings[1],
                            pivots[0], pivots[1], hip_offsets, legs, min_knee_angle, computed, coordinates, ankle,
                            phase, knee, shortfall)
    if mirrored:
        _mirror_first_step(step_length, coordinates, ankle, phase, knee, shortfall)
    return _LEG_FAILS if failed else _PLANNED


def plan_cycle(
    params: GaitParameters, model: RobotModel, min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE,
    interpolation: FootInterpolation = FootInterpolation(),
) -> GaitCycle:
    """``gait.plan_cycle`` with the splines' systems and the samples from the compiled kernels,
    the same numbers and errors as the ``GaitTrajectory`` built with ``compiled_system_solver``
    and ``evaluate`` at its ``sample_times``.  For the default feet's curves (the evaluation's)
    everything after ``validate`` is one compiled call (``_plan_kernel``); on a robot whose legs
    are alike it computes the first step's samples and mirrors the second step's from them, as
    ``gait.plan_cycle`` does (``_mirror_first_step``, the same operations as ``with_mirrored_step``)."""
    if interpolation.pitch is not PitchInterpolation.CLAMPED or interpolation.swing is not SwingInterpolation.CLAMPED:
        return _plan_by_trajectory(params, model, min_knee_angle, interpolation)
    validate(params, model)
    count = params.sample_count
    numbers = _gait_numbers(params, model, count)
    times = np.empty(count)
    coordinates = np.zeros((3, count, 9))
    ankle = np.empty((3, 3, 2, count))
    phase = np.empty((count, 2), dtype=np.int8)
    knee = np.empty((2, 2, count))
    shortfall = np.empty((3, 2, count))
    hip_offsets, legs = _leg_arrays(model)
    meta, cells, factors, joined, joined_values, solution = _packed_layouts((numbers.shape[0] - _PITCH) // 2 - 1)
    try:
        outcome = _plan_kernel(numbers, PHASE_ORDER, feet_alike(model), legs_alike(model), _EXPONENTS, meta, cells,
                               factors, joined, joined_values, solution, hip_offsets, legs, min_knee_angle, times,
                               coordinates, ankle, phase, knee, shortfall)
    except np.linalg.LinAlgError:
        outcome = _KNOTS_REFUSED  # a singular or non-finite system: ``compiled_system_solver`` reports it
    if outcome == _KNOTS_REFUSED:
        return _plan_by_trajectory(params, model, min_knee_angle, interpolation)
    if outcome == _LEG_FAILS:
        raise_first_failure(times, overreach=shortfall[0], underreach=shortfall[1], knee_straight=shortfall[2])
    return gait_cycle(params, model, times, coordinates, ankle, phase, knee)


def _plan_by_trajectory(params: GaitParameters, model: RobotModel, min_knee_angle: float,
                        interpolation: FootInterpolation) -> GaitCycle:
    """``plan_cycle`` through a ``GaitTrajectory`` and ``evaluate`` at its ``computed_times``."""
    trajectory = GaitTrajectory(params, model, interpolation, compiled_system_solver)
    times = trajectory.sample_times()
    return whole_cycle(evaluate(trajectory, computed_times(model, times), min_knee_angle), times)


def warm_up(model: RobotModel) -> None:
    """Compile (or load from numba's cache) the kernels by planning one coarse cycle on ``model``
    with the default feet's curves (``_plan_kernel``) and with others (``_sample_kernel``)."""
    coarse = GaitParameters(sample_rate=10.0)
    plan_cycle(coarse, model)
    plan_cycle(coarse, model, interpolation=FootInterpolation(swing=SwingInterpolation.APEX_QUINTIC))
