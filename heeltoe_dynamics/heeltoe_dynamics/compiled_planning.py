"""``plan_cycle`` with its samples computed in one numba loop: the optimiser's evaluation path.

The per-sample maths is ``sample_kernels``' (the same functions the numpy planner runs on
whole arrays), compiled here by numba; this module only adds the loop over samples and
feet and the interval look-ups.  It lives with the other compiled kernels, in the package
that depends on numba, so that the planner package (and the pattern server on top of it)
stays free of numba (tests/test_layout.py); the optimiser's evaluation imports it.  Compilation
happens in ``warm_up``, which callers run before they time or parallelise anything; numba
caches the machine code on disk, so later processes load it.  Division follows numpy's
rules (a straight leg's rates are inf, as in the numpy planner, and that sample is reported).
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np
from numba.extending import register_jitable

from heeltoe_planner import sample_kernels
from heeltoe_planner.foot_trajectory import FIRST_HEEL_PHASE, PHASE_ORDER, SWING_PHASE, FootInterpolation
from heeltoe_planner.gait import GaitCycle, GaitTrajectory, gait_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.inverse_kinematics import DEFAULT_MIN_KNEE_ANGLE, leg_constants, raise_first_failure
from heeltoe_planner.robot_model import RobotModel
from heeltoe_planner.splines import SystemLayout, solve_system

from .model_cache import per_model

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
    hip_offsets: np.ndarray, legs: np.ndarray, min_knee_angle: float,
    coordinates: np.ndarray, ankle: np.ndarray, phase: np.ndarray, knee: np.ndarray, shortfall: np.ndarray,
) -> bool:
    """Fill the output arrays (as ``gait_cycle`` takes them, ``shortfall`` (3, 2, N)) for every
    sample: piecewise polynomials as breaks and (n, dims, 6) coefficients, each foot's swing
    (n, 2, 6) and pivots (2, 4), ``hip_offsets`` (2, 2) and ``legs`` (2, 4) as
    ``inverse_kinematics.leg_constants``.  Returns whether any shortfall is positive (a leg fails)."""
    failed = False
    for sample in range(times.shape[0]):
        time = times[sample]
        hx, hx_rate, hx_acceleration = _curve(hip_x_breaks, hip_x[:, 0], _periodic_time(time, hip_x_breaks[0], period))
        hx += speed * time
        hx_rate += speed
        hz, hz_rate, hz_acceleration = _curve(hip_z_breaks, hip_z[:, 0], _periodic_time(time, hip_z_breaks[0], period))
        hip = ((hx, hz), (hx_rate, hz_rate), (hx_acceleration, hz_acceleration))
        for order in range(3):
            coordinates[order, sample, 6] = hip[order][0]
            coordinates[order, sample, 7] = hip[order][1]
        for side in range(2):
            local, x_offset = _foot_clock(time, side, step_period, step_length)
            count = 0
            while count < phase_starts.shape[0] and phase_starts[count] <= local:
                count += 1
            phase[sample, side] = phase_order[count - 1]
            foot = _curve(pitch_breaks, pitch[:, 0], local)
            if count - 1 == SWING_PHASE:
                swing = right_swing if side == 0 else left_swing
                x, x_rate, x_acceleration = _curve(swing_breaks, swing[:, 0], local)
                z, z_rate, z_acceleration = _curve(swing_breaks, swing[:, 1], local)
            else:
                pivot = (right_pivots if side == 0 else left_pivots)[1 if count - 1 >= FIRST_HEEL_PHASE else 0]
                x, z, x_rate, z_rate, x_acceleration, z_acceleration = _rolling_ankle(
                    pivot[0], pivot[1], pivot[2], pivot[3], foot[0], foot[1], foot[2])
            x += x_offset
            target = ((x, z), (x_rate, z_rate), (x_acceleration, z_acceleration))
            for order in range(3):
                ankle[order, 0, side, sample] = target[order][0]
                ankle[order, 1, side, sample] = target[order][1]
                ankle[order, 2, side, sample] = foot[order]
            joint_x, joint_z = hx + hip_offsets[0, side], hz + hip_offsets[1, side]
            relative = (x - joint_x, z - joint_z, x_rate - hx_rate, z_rate - hz_rate,
                        x_acceleration - hx_acceleration, z_acceleration - hz_acceleration)
            joints = _leg_joints(joint_x, joint_z, relative, foot, legs[side, 0], legs[side, 1], legs[side, 2],
                                 legs[side, 3], min_knee_angle)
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
            hip_offsets, legs, min_knee_angle, coordinates, ankle, phase, knee, shortfall):
        raise_first_failure(times, overreach=shortfall[0], underreach=shortfall[1], knee_straight=shortfall[2])
    return gait_cycle(trajectory.params, model, times, coordinates, ankle, phase, knee)


def plan_cycle(
    params: GaitParameters, model: RobotModel, min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE,
    interpolation: FootInterpolation = FootInterpolation(),
) -> GaitCycle:
    """``gait.plan_cycle`` with the splines' systems and the samples from the compiled kernels."""
    trajectory = GaitTrajectory(params, model, interpolation, compiled_system_solver)
    return evaluate(trajectory, trajectory.sample_times(), min_knee_angle)


def warm_up(model: RobotModel) -> None:
    """Compile (or load from numba's cache) the kernel by planning one coarse cycle on ``model``."""
    plan_cycle(GaitParameters(sample_rate=10.0), model)
