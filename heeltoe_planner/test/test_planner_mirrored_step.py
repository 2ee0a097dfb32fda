"""A planned cycle's second step, mirrored from its first (gait.with_mirrored_step), against the
trajectory itself evaluated one step later; the sample count that makes both steps share their
sample instants; a robot whose legs differ planned sample by sample."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from heeltoe_planner import gait
from heeltoe_planner.foot_trajectory import FootInterpolation, PitchInterpolation, SwingInterpolation
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.sample_kernels import foot_clock

MODEL = load_robot_model()
CASES = {
    "table3-1kmh": dataclasses.replace(GaitParameters.table3(MODEL, speed=1.0 / 3.6), sample_rate=200.0),
    "fast-50Hz": GaitParameters(speed=2.0 / 3.6, sample_rate=50.0),
    "slow-137Hz": GaitParameters(speed=0.5 / 3.6, sample_rate=137.0),
    "toe-and-heel": GaitParameters(heel_roll_ratio=0.6, toe_roll_start_ratio=0.4),
}
INTERPOLATIONS = {
    "default": FootInterpolation(),
    "quintic": FootInterpolation(PitchInterpolation.REST_QUINTIC, SwingInterpolation.APEX_QUINTIC),
}
FIELDS = ("q", "qd", "qdd", "ankle", "ankle_d", "ankle_dd", "knee")
HEAVIER_LEFT_SHANK = dataclasses.replace(MODEL, legs=(MODEL.right, dataclasses.replace(
    MODEL.left, shank=dataclasses.replace(MODEL.left.shank, mass=MODEL.left.shank.mass + 0.5))))


@pytest.mark.parametrize("case", list(CASES))
def test_both_steps_get_the_same_sample_instants(case):
    """N = 2 round(T_c rate) is even and sample k + N/2 falls one step period after sample k."""
    params = CASES[case]
    times = gait.GaitTrajectory(params, MODEL).sample_times()
    half = times.shape[0] // 2
    assert times.shape[0] == params.sample_count == 2 * round(params.step_period * params.sample_rate)
    np.testing.assert_allclose(times[half:] - times[:half], params.step_period, rtol=0, atol=1e-12)


def near_a_phase_start(params: GaitParameters, times: np.ndarray, trajectory: gait.GaitTrajectory) -> np.ndarray:
    """(N,) whether either foot's cycle time at ``times`` lies within 1 ns of one of its phase
    starts (or the cycle's end), where rounding decides which phase a sample is in."""
    near = np.zeros(times.shape[0], dtype=bool)
    for side, foot in enumerate(trajectory.feet):
        local, _ = foot_clock(times, side, params.step_period, params.step_length)
        boundaries = np.append(foot.phase_starts, params.cycle_period)
        near |= (np.abs(local[:, None] - boundaries[None, :]) < 1e-9).any(axis=1)
    return near


@pytest.mark.parametrize("interpolation", list(INTERPOLATIONS))
@pytest.mark.parametrize("case", list(CASES))
def test_the_mirrored_second_step_is_the_trajectory_one_step_later(case, interpolation):
    """The second step plan_cycle mirrors from the first (legs swapped, x one step length ahead)
    against the continuous trajectory evaluated at the second step's own times: equal to
    rounding, and in the same phases but where a foot is on a phase boundary to within 1 ns
    (there the trajectory's own phase depends on how t - T_c rounds; the mirror gives the
    phase its other foot had at that instant of its step)."""
    params = CASES[case]
    trajectory = gait.GaitTrajectory(params, MODEL, INTERPOLATIONS[interpolation])
    times = trajectory.sample_times()
    half = times.shape[0] // 2
    cycle = gait.plan_cycle(params, MODEL, interpolation=INTERPOLATIONS[interpolation])
    later = trajectory.evaluate(times[half:])
    np.testing.assert_array_equal(cycle.time, times)
    for field in FIELDS:
        np.testing.assert_allclose(getattr(cycle, field)[half:], getattr(later, field), rtol=1e-12, atol=1e-12,
                                   err_msg=field)
    settled = ~near_a_phase_start(params, times[half:], trajectory)
    np.testing.assert_array_equal(cycle.phase[half:][settled], later.phase[settled])
    first = trajectory.evaluate(times[:half])
    for field in (*FIELDS, "phase"):  # the first step is planned, sample for sample
        np.testing.assert_array_equal(getattr(cycle, field)[:half], getattr(first, field), err_msg=field)


def test_a_robot_whose_legs_differ_is_planned_at_every_sample():
    """Legs of different masses: no mirror (gait.alike_legs), the trajectory at all sample times."""
    params = CASES["table3-1kmh"]
    assert gait.alike_legs(MODEL) and not gait.alike_legs(HEAVIER_LEFT_SHANK)
    trajectory = gait.GaitTrajectory(params, HEAVIER_LEFT_SHANK)
    expected = trajectory.evaluate(trajectory.sample_times())
    cycle = gait.plan_cycle(params, HEAVIER_LEFT_SHANK)
    for field in ("time", *FIELDS, "phase"):
        np.testing.assert_array_equal(getattr(cycle, field), getattr(expected, field), err_msg=field)
