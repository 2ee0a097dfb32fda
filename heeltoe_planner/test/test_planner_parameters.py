"""GaitParameters: Table 3 defaults, derived times, vectors, variants and validation."""

import dataclasses
import math

import numpy as np
import pytest

from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import (
    OPTIMISATION_PARAMETERS,
    GaitParameterError,
    GaitParameters,
    GaitVariant,
    validate,
    variant,
)
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_testing.gait_vectors import from_vector, to_vector

MODEL = load_robot_model()


def test_defaults_follow_table3_with_the_model_leg_length():
    params = GaitParameters()
    leg = MODEL.right
    leg_length = leg.ankle_height + leg.shank_length + leg.thigh_length
    assert params.speed == pytest.approx(1000.0 / 3600.0)
    assert params.step_length == pytest.approx(0.4)
    assert params.q_ff == pytest.approx(math.pi / 18) and params.q_fb == pytest.approx(math.pi / 18)
    assert params.q_fm == 0.0
    assert params.x_ed == pytest.approx(0.15 * 0.4) and params.x_sd == pytest.approx(0.1 * 0.4)
    assert params.hip_height_min == pytest.approx(0.87 * leg_length)
    assert params.hip_height_max == pytest.approx(0.9 * leg_length)
    assert params.swing_height == pytest.approx(0.1)
    assert params.swing_mid_x == pytest.approx(0.2)
    assert params.sample_rate == 200.0
    assert GaitParameters.table3(MODEL) == params


def test_derived_times():
    params = GaitParameters(speed=0.5, step_length=0.3)
    step = 0.3 / 0.5
    assert params.step_period == pytest.approx(step)
    assert params.cycle_period == pytest.approx(2 * step)
    assert params.double_support_time == pytest.approx(0.4 * step)
    assert params.single_support_time == pytest.approx(0.6 * step)
    assert params.swing_mid_time == pytest.approx(0.4 * 0.6 * step)
    assert params.heel_roll_time == pytest.approx(0.3 * 0.4 * step)
    assert params.toe_roll_start_time == pytest.approx(0.7 * 0.4 * step)
    assert params.sample_count == 2 * round(step * 200)  # even: both steps get the same samples


def test_vector_round_trip_in_table5_order():
    assert OPTIMISATION_PARAMETERS == (
        "step_length", "x_ed", "x_sd", "hip_height_min", "hip_height_max", "q_fb", "q_ff", "q_fm",
    )
    params = GaitParameters()
    vector = to_vector(params)
    assert vector.shape == (8,)
    assert vector[5] == params.q_fb and vector[6] == params.q_ff
    changed = vector + np.arange(8) * 1e-3
    rebuilt = from_vector(changed, params)
    np.testing.assert_array_equal(to_vector(rebuilt), changed)
    assert rebuilt.speed == params.speed
    with pytest.raises(ValueError):
        from_vector(np.zeros(7))


@pytest.mark.parametrize(
    "which, q_fb_zero, q_ff_zero",
    [("full", False, False), ("no-heel-off", True, False), ("no-toe-off", False, True), ("neither", True, True)],
)
def test_variants_follow_section_2_1(which, q_fb_zero, q_ff_zero):
    base = GaitParameters()
    params = variant(base, which)
    assert (params.q_fb == 0.0) == q_fb_zero
    assert (params.toe_roll_start_ratio == 1.0) == q_fb_zero  # rolling interval [T_dm2, T_d] vanishes
    assert (params.q_ff == 0.0) == q_ff_zero
    assert (params.heel_roll_ratio == 0.0) == q_ff_zero
    assert variant(base, GaitVariant(which)) == params
    validate(params, MODEL)


def test_default_parameters_are_valid():
    validate(GaitParameters(), MODEL)


LEG_LENGTH = MODEL.right.length


@pytest.mark.parametrize(
    "changes, field",
    [
        (dict(speed=0.0), "speed"),
        (dict(speed=-0.2), "speed"),
        (dict(speed=math.nan), "speed"),
        (dict(speed=math.inf), "speed"),
        (dict(step_length=0.0), "step_length"),
        (dict(sample_rate=0.0), "sample_rate"),
        (dict(sample_rate=-200.0), "sample_rate"),
        (dict(sample_rate=1.0), "sample_rate"),
        (dict(x_sd=math.nan), "x_sd"),
        (dict(q_fm=math.inf), "q_fm"),
        (dict(q_fm=2.0), "q_fm"),
        (dict(q_ff=-0.1), "q_ff"),
        (dict(q_fb=-0.1), "q_fb"),
        (dict(q_fb=1.6), "q_fb"),
        (dict(hip_height_min=0.72, hip_height_max=0.71), "hip_height_min"),
        (dict(hip_height_min=-0.1), "hip_height_min"),
        (dict(hip_height_max=LEG_LENGTH + 0.01), "hip_height_max"),
        (dict(double_support_ratio=0.0), "double_support_ratio"),
        (dict(double_support_ratio=1.0), "double_support_ratio"),
        (dict(swing_mid_ratio=1.2), "swing_mid_ratio"),
        (dict(heel_roll_ratio=1.0), "heel_roll_ratio"),
        (dict(heel_roll_ratio=0.0), "heel_roll_ratio"),  # q_ff > 0 needs a heel roll
        (dict(toe_roll_start_ratio=0.0), "toe_roll_start_ratio"),  # the printed "T_dm2 = 0"
        (dict(toe_roll_start_ratio=1.0), "toe_roll_start_ratio"),  # q_fb > 0 needs a toe roll
        (dict(q_fb=0.0), "toe_roll_start_ratio"),
        (dict(q_ff=0.0), "heel_roll_ratio"),
        (dict(swing_height=0.0), "swing_height"),
        (dict(swing_mid_x_ratio=2.5), "swing_mid_x_ratio"),
        (dict(swing_mid_x_ratio=0.0), "swing_mid_x_ratio"),
        (dict(x_ed=0.25, x_sd=0.2), "x_ed"),
        (dict(step_length=1.2, x_ed=0.18, x_sd=0.12), "step_length"),
    ],
)
def test_each_bad_input_names_its_field(changes, field):
    params = dataclasses.replace(GaitParameters(), **changes)
    with pytest.raises(GaitParameterError) as raised:
        validate(params, MODEL)
    assert raised.value.field == field
    assert isinstance(raised.value, ValueError)
    with pytest.raises(GaitParameterError) as planned:
        plan_cycle(params, MODEL)
    assert planned.value.field == field


@pytest.mark.parametrize("heel_roll_ratio, toe_roll_start_ratio", [(0.6, 0.4), (0.8, 0.7), (0.5, 0.5)])
def test_heel_roll_may_outlast_the_rear_toe_roll_start(heel_roll_ratio, toe_roll_start_ratio):
    """Each foot rolls on its own clock, so T_dm1 > T_dm2 (Table 4's toe + heel support) is valid."""
    validate(dataclasses.replace(GaitParameters(), heel_roll_ratio=heel_roll_ratio, toe_roll_start_ratio=toe_roll_start_ratio), MODEL)
