"""The compiled planner (heeltoe_dynamics.compiled_planning): the numpy planner's samples, the
planner of commit e4da256's, rates and accelerations that are the derivatives of the positions,
joint angles whose forward kinematics reach the planned ankles and knees, the same errors; its
spline systems solved to the bit as the planner's LAPACK path solves them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from heeltoe_dynamics.compiled_planning import compiled_system_solver, evaluate, plan_cycle, warm_up
from heeltoe_planner import gait, splines
from heeltoe_planner.errors import InverseKinematicsError
from heeltoe_planner.foot_trajectory import FootInterpolation, PitchInterpolation, SwingInterpolation
from heeltoe_planner.gait_parameters import GaitParameters, variant
from heeltoe_planner.kinematics import TRUNK_PITCH, forward_kinematics, point_velocities
from heeltoe_planner.robot_model import load_robot_model

MODEL = load_robot_model()
LOW_HIPS = dict(hip_height_min=0.85 * MODEL.right.length, hip_height_max=0.88 * MODEL.right.length)
CASES = {
    "table3-1kmh": dataclasses.replace(GaitParameters.table3(MODEL, speed=1.0 / 3.6), sample_rate=200.0),
    "fast": GaitParameters(speed=2.0 / 3.6),
    "mid-stride-xam": GaitParameters(swing_mid_x_ratio=1.0, q_fm=0.05),
    "toe-and-heel": GaitParameters(heel_roll_ratio=0.6, toe_roll_start_ratio=0.4),
    **{name: variant(GaitParameters(**LOW_HIPS), name) for name in ("full", "no-heel-off", "no-toe-off", "neither")},
}
INTERPOLATIONS = {
    "default": FootInterpolation(),
    "quintic": FootInterpolation(PitchInterpolation.REST_QUINTIC, SwingInterpolation.APEX_QUINTIC),
    "shape-preserving": FootInterpolation(PitchInterpolation.SHAPE_PRESERVING),
}
FIELDS = ("time", "q", "qd", "qdd", "ankle", "ankle_d", "ankle_dd", "knee")


@pytest.fixture(scope="module", autouse=True)
def compiled():
    warm_up(MODEL)


def assert_same(cycle, other) -> None:
    for field in FIELDS:
        np.testing.assert_allclose(getattr(cycle, field), getattr(other, field), rtol=1e-13, atol=1e-12,
                                   err_msg=field)
    np.testing.assert_array_equal(cycle.phase, other.phase)


@pytest.mark.parametrize("interpolation", list(INTERPOLATIONS))
@pytest.mark.parametrize("case", list(CASES))
def test_compiled_plan_is_the_numpy_plan(case, interpolation):
    assert_same(plan_cycle(CASES[case], MODEL, interpolation=INTERPOLATIONS[interpolation]),
                gait.plan_cycle(CASES[case], MODEL, interpolation=INTERPOLATIONS[interpolation]))


def test_compiled_plan_is_the_planner_of_e4da256():
    from pathlib import Path
    stored = np.load(Path(__file__).resolve().parents[2] / "heeltoe_planner" / "test" / "data" / "plan_cycle_e4da256.npz")
    cycle = plan_cycle(CASES["table3-1kmh"], MODEL)
    for field in FIELDS:
        np.testing.assert_allclose(getattr(cycle, field), stored[f"table3-1kmh/default/{field}"], rtol=1e-13,
                                   atol=1e-12, err_msg=field)
    np.testing.assert_array_equal(cycle.phase, stored["table3-1kmh/default/phase"])


def test_any_times_and_feet_that_differ():
    """Unsorted times over two cycles, on a model whose left toe is longer than the right."""
    left = dataclasses.replace(MODEL.left, toe=(MODEL.left.toe[0] + 0.02, MODEL.left.toe[1]))
    model = dataclasses.replace(MODEL, legs=(MODEL.right, left))
    params = GaitParameters()
    trajectory = gait.GaitTrajectory(params, model)
    assert trajectory.feet[0] is not trajectory.feet[1]
    times = np.random.default_rng(3).uniform(-0.2, 2.2 * params.cycle_period, 301)
    assert_same(evaluate(trajectory, times), trajectory.evaluate(times))


def test_rates_and_accelerations_are_derivatives_of_the_positions():
    params = CASES["table3-1kmh"]
    trajectory = gait.GaitTrajectory(params, MODEL)
    times = trajectory.sample_times()
    step = 1e-6
    centre, ahead, behind = (evaluate(trajectory, times + offset) for offset in (0.0, step, -step))
    for value, rate, acceleration in (("q", "qd", "qdd"), ("ankle", "ankle_d", "ankle_dd")):
        # Central differences: O(step^2) error where the curves are smooth, O(step) at a knot,
        # where the third derivative jumps; rounding adds ~1e-16 * value / step.
        np.testing.assert_allclose((getattr(ahead, value) - getattr(behind, value)) / (2 * step),
                                   getattr(centre, rate), rtol=0, atol=1e-7, err_msg=rate)
        np.testing.assert_allclose((getattr(ahead, rate) - getattr(behind, rate)) / (2 * step),
                                   getattr(centre, acceleration), rtol=0, atol=1e-3, err_msg=acceleration)


def test_forward_kinematics_reaches_the_planned_ankles_and_knees():
    cycle = plan_cycle(CASES["table3-1kmh"], MODEL)
    points = forward_kinematics(cycle.q, MODEL)
    velocities = point_velocities(cycle.q, cycle.qd, MODEL)
    for side in range(2):
        np.testing.assert_allclose(points[side].ankle, cycle.ankle[:, side, :2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(points[side].knee, cycle.knee[:, side], rtol=0, atol=1e-12)
        np.testing.assert_allclose(velocities[side].ankle, cycle.ankle_d[:, side, :2], rtol=0, atol=1e-11)
        foot_pitch = cycle.q[:, TRUNK_PITCH] + cycle.q[:, 3 * side:3 * side + 3].sum(axis=1)
        np.testing.assert_allclose(foot_pitch, cycle.ankle[:, side, 2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(cycle.q[:, 6:8], np.stack(
        [gait.GaitTrajectory(cycle.params, MODEL).hip.evaluate(cycle.time)[0, axis] for axis in (0, 1)], axis=1),
        rtol=0, atol=1e-12)


def test_an_unreachable_ankle_is_the_same_error():
    params = variant(GaitParameters(), "no-heel-off")
    with pytest.raises(InverseKinematicsError) as numpy_error:
        gait.plan_cycle(params, MODEL)
    with pytest.raises(InverseKinematicsError) as compiled_error:
        plan_cycle(params, MODEL)
    assert str(compiled_error.value) == str(numpy_error.value)


def _splines(trajectory: gait.GaitTrajectory) -> list:
    return [trajectory.hip.x_drift, trajectory.hip.z] + [curve for foot in trajectory.feet
                                                         for curve in (foot.pitch, foot.swing)]


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_spline_systems_are_lapacks_to_the_bit(case):
    """The compiled planner's spline systems (compiled_system_solver) against the planner's
    numpy assembly and scipy's dgesv (splines.solve_system): the same coefficients exactly."""
    params = CASES[case]
    planner = gait.GaitTrajectory(params, MODEL)
    compiled = gait.GaitTrajectory(params, MODEL, spline_solver=compiled_system_solver)
    for expected, curve in zip(_splines(planner), _splines(compiled), strict=True):
        np.testing.assert_array_equal(curve.breaks, expected.breaks)
        np.testing.assert_array_equal(curve.coefficients, expected.coefficients)


def test_a_spline_system_the_kernel_refuses_is_solved_as_before():
    """Non-finite knot values (numba's solve refuses them) give the planner's NaN coefficients,
    and a system the compiled kernel accepts gives exactly dgesv's on a quartic-ended spline."""
    knots = [0.0, 0.3, 0.7, 1.0]
    values = [[0.0, 1.0], [np.nan, 2.0], [0.5, -1.0], [0.0, 0.0]]
    ends = ([[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [2.0, 3.0]])
    expected = splines.clamped_spline(knots, values, *ends)
    refused = splines.clamped_spline(knots, values, *ends, solver=compiled_system_solver)
    np.testing.assert_array_equal(refused.coefficients, expected.coefficients)
    assert np.isnan(refused.coefficients).any()
    finite = [[0.0, 1.0], [0.4, 2.0], [0.5, -1.0], [0.0, 0.0]]
    np.testing.assert_array_equal(splines.clamped_spline(knots, finite, *ends, solver=compiled_system_solver).coefficients,
                                  splines.clamped_spline(knots, finite, *ends).coefficients)


DIFFERENT_FEET = dataclasses.replace(MODEL, legs=(MODEL.right, dataclasses.replace(
    MODEL.left, toe=(MODEL.left.toe[0] + 0.02, MODEL.left.toe[1]), heel=(MODEL.left.heel[0] - 0.01, MODEL.left.heel[1]))))


@pytest.mark.parametrize("model", [MODEL, DIFFERENT_FEET], ids=["alike-feet", "different-feet"])
@pytest.mark.parametrize("case", list(CASES))
def test_the_one_call_plan_is_the_trajectorys_to_the_bit(case, model):
    """plan_cycle with the default curves (everything in one compiled call) against the
    GaitTrajectory built with the compiled spline solver and evaluated at its sample times:
    every array the same to the bit, on alike feet and on feet that differ (two swings).  On
    alike legs both plan the first step and mirror the second (gait.with_mirrored_step)."""
    params = CASES[case]
    trajectory = gait.GaitTrajectory(params, model, spline_solver=compiled_system_solver)
    times = trajectory.sample_times()
    expected = evaluate(trajectory, gait.computed_times(model, times))
    if model is MODEL:
        expected = gait.with_mirrored_step(expected, times)
    cycle = plan_cycle(params, model)
    for field in (*FIELDS, "phase"):
        np.testing.assert_array_equal(getattr(cycle, field), getattr(expected, field), err_msg=field)
        assert getattr(cycle, field).dtype == getattr(expected, field).dtype


@pytest.mark.parametrize("changes", [dict(speed=-1.0), dict(x_ed=0.3, x_sd=0.2), dict(q_fb=0.0)])
def test_refused_parameters_are_the_same_error(changes):
    params = dataclasses.replace(GaitParameters(), **changes)
    with pytest.raises(gait.GaitParameterError) as numpy_error:
        gait.plan_cycle(params, MODEL)
    with pytest.raises(gait.GaitParameterError) as compiled_error:
        plan_cycle(params, MODEL)
    assert str(compiled_error.value) == str(numpy_error.value)
