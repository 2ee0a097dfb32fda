"""The genome, planning failures as violations and the paper's graded penalty (the checks
themselves: test_optimizer_realisability)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from heeltoe_optimizer.genetic import Bounds
from heeltoe_optimizer.penalties import (
    PENALTY_OFFSET,
    PLANNING_OFFSET,
    Violation,
    ViolationKind,
    penalty,
    planning_violation,
    reported_planning_violation,
)
from heeltoe_optimizer.search_space import TABLE5_BOUNDS, decode, encode, repair_hip_order
from heeltoe_planner.errors import GaitParameterError, InverseKinematicsError
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model

MODEL = load_robot_model()
SPEED = 1.0 / 3.6  # 1 km/h, m/s
DEG = math.radians
TABLE3_GENOME = [0.4, 0.15, 0.1, 0.87, 0.9, DEG(10), DEG(10), 0.0]


def _cycle(genome, **base_changes):
    base = dataclasses.replace(GaitParameters(), **base_changes)
    return plan_cycle(decode(genome, SPEED, MODEL, base), MODEL)


def test_decode_reproduces_table3():
    params = decode(TABLE3_GENOME, SPEED, MODEL)
    expected = GaitParameters.table3(MODEL, SPEED, 0.4)
    for name in ("step_length", "x_ed", "x_sd", "hip_height_min", "hip_height_max", "q_fb", "q_ff"):
        assert getattr(params, name) == pytest.approx(getattr(expected, name), rel=1e-12)


def test_encode_gives_the_genome_decode_turns_back_into_the_gait():
    genome = [0.37, 0.12, 0.21, 0.88, 0.93, DEG(12), DEG(7), DEG(-4)]
    params = decode(genome, SPEED, MODEL)
    assert encode(params, MODEL) == pytest.approx(genome, rel=1e-12)
    assert dataclasses.astuple(decode(encode(params, MODEL), SPEED, MODEL)) == pytest.approx(
        dataclasses.astuple(params), rel=1e-12)


def test_decode_drops_the_roll_of_a_zero_angle():
    params = decode([0.3, 0.15, 0.1, 0.85, 0.88, 0.0, 0.0, 0.0], SPEED, MODEL)
    assert params.toe_roll_start_ratio == 1.0 and params.heel_roll_ratio == 0.0
    plan_cycle(params, MODEL)  # plannable: the rolling intervals are gone


def test_bounds_match_the_table5_parameters_and_repair_orders_hips():
    assert isinstance(TABLE5_BOUNDS, Bounds) and TABLE5_BOUNDS.size == 8
    genome = [0.3, 0.1, 0.1, 0.95, 0.85, 0.1, 0.1, 0.0]
    repair_hip_order(genome)
    assert genome[3:5] == [0.85, 0.95]


def test_hips_above_reach_are_an_inverse_kinematics_failure():
    with pytest.raises(InverseKinematicsError) as caught:
        _cycle([0.25, 0.0, 0.1, 0.97, 0.97, DEG(10), DEG(10), 0.0])
    violation = planning_violation(caught.value)
    assert violation.kind is ViolationKind.INVERSE_KINEMATICS
    assert violation.unit == "m" and violation.amount == pytest.approx(caught.value.amount)
    assert violation.cost > PLANNING_OFFSET
    error = caught.value
    assert reported_planning_violation(error.kind, error.amount, str(error)) == violation
    assert reported_planning_violation("knee_straight", 0.01, "knee").unit == "rad"
    assert reported_planning_violation("invalid_parameters", 0.0, "x").kind is ViolationKind.INVALID_PARAMETERS


def test_unreachable_step_is_an_invalid_parameter():
    with pytest.raises(GaitParameterError) as caught:
        _cycle([0.6, 0.15, 0.1, 0.98, 0.98, DEG(10), DEG(10), 0.0])
    violation = planning_violation(caught.value)
    assert violation.kind is ViolationKind.INVALID_PARAMETERS
    assert "step_length" in violation.reason


def test_penalty_is_graded_and_planning_failures_cost_most():
    small = Violation(ViolationKind.POWER_LIMIT, 10.0, "W", "410 W")
    large = Violation(ViolationKind.POWER_LIMIT, 200.0, "W", "600 W")
    assert penalty([]) == 0.0
    assert PENALTY_OFFSET < penalty([small]) < penalty([large]) < PLANNING_OFFSET
    assert penalty([small]) == PENALTY_OFFSET + 1e3 * 10.0  # 100 W cost 1e5
    assert penalty([small, large]) == pytest.approx(penalty([small]) + penalty([large]))
    failure = planning_violation(GaitParameterError("x_ed", "too large"))
    assert penalty([failure]) > penalty([small, large])
