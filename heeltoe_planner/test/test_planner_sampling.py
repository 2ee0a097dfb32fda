"""The planner's vectorised sampling: the same samples as the planner of commit e4da256 (before
the per-sample maths moved into ``sample_kernels``), the kernels' polynomial evaluation
against numpy's own polynomial derivatives, and a batch planned in one pass (``plan_cycles``)
against planning each of its gaits alone."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from heeltoe_planner import gait
from heeltoe_planner.errors import GaitParameterError, GaitPlanningError, InverseKinematicsError
from heeltoe_planner.foot_trajectory import FootInterpolation, PitchInterpolation, SwingInterpolation
from heeltoe_planner.gait import plan_cycle, plan_cycles
from heeltoe_planner.gait_parameters import GaitParameters, variant
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.sample_kernels import polynomial_derivatives

MODEL = load_robot_model()
REFERENCE = Path(__file__).parent / "data" / "plan_cycle_e4da256.npz"
"""plan_cycle(params, MODEL, interpolation=...) of the cases below, every GaitCycle array, written
by the planner of commit e4da256 (its heeltoe_planner from ``git archive e4da256`` on PYTHONPATH)."""
LOW_HIPS = dict(hip_height_min=0.85 * MODEL.right.length, hip_height_max=0.88 * MODEL.right.length)
CASES = {
    "table3-1kmh": dataclasses.replace(GaitParameters.table3(MODEL, speed=1.0 / 3.6), sample_rate=200.0),
    "fast": GaitParameters(speed=2.0 / 3.6, sample_rate=50.0),
    "toe-and-heel": GaitParameters(heel_roll_ratio=0.6, toe_roll_start_ratio=0.4, sample_rate=50.0),
    "no-heel-off": dataclasses.replace(variant(GaitParameters(**LOW_HIPS), "no-heel-off"), sample_rate=50.0),
}
INTERPOLATIONS = {
    "default": FootInterpolation(),
    "quintic": FootInterpolation(PitchInterpolation.REST_QUINTIC, SwingInterpolation.APEX_QUINTIC),
    "shape-preserving": FootInterpolation(PitchInterpolation.SHAPE_PRESERVING),
}
REFERENCE_RUNS = [(name, "default") for name in CASES] + [("table3-1kmh", "quintic"), ("table3-1kmh", "shape-preserving")]
FIELDS = ("time", "q", "qd", "qdd", "ankle", "ankle_d", "ankle_dd", "knee")


def assert_same_cycle(cycle, reference: dict[str, np.ndarray]) -> None:
    """Equal to rounding: values up to ~100 (qdd, rad/s^2) may differ in their last bits, since
    the curves are evaluated by Horner's scheme rather than a product with the powers of the
    local time; the phases exactly."""
    for field in FIELDS:
        np.testing.assert_allclose(getattr(cycle, field), reference[field], rtol=1e-13, atol=1e-12, err_msg=field)
    np.testing.assert_array_equal(cycle.phase, reference["phase"])
    assert cycle.phase.dtype == np.int8


@pytest.mark.parametrize("name, kind", REFERENCE_RUNS)
def test_plan_cycle_is_the_planner_of_e4da256(name, kind):
    stored = np.load(REFERENCE)
    reference = {field: stored[f"{name}/{kind}/{field}"] for field in (*FIELDS, "phase")}
    assert_same_cycle(plan_cycle(CASES[name], MODEL, interpolation=INTERPOLATIONS[kind]), reference)


def test_polynomial_derivatives_match_numpy_on_arrays_and_on_numbers():
    rng = np.random.default_rng(7)
    coefficients = rng.normal(size=(6, 4))
    local = np.linspace(-0.5, 1.5, 11)
    value, first, second = polynomial_derivatives(*coefficients[:, :, None], local)
    for column in range(4):
        polynomial = np.polynomial.Polynomial(coefficients[:, column])
        expected = [polynomial(local), polynomial.deriv(1)(local), polynomial.deriv(2)(local)]
        np.testing.assert_allclose([value[column], first[column], second[column]], expected, rtol=1e-13, atol=1e-13)
        one = polynomial_derivatives(*coefficients[:, column].tolist(), float(local[3]))
        np.testing.assert_allclose(one, [row[3] for row in expected], rtol=1e-13, atol=1e-13)


BATCH = [
    CASES["table3-1kmh"],  # 576 samples
    GaitParameters(speed=-1.0),  # refused by validate
    CASES["fast"],
    variant(GaitParameters(), "no-heel-off"),  # inverse kinematics: a flat rear foot cannot reach Table 3's hips
    GaitParameters(sample_rate=333.0),  # 959 samples: longer than a block of 700
    CASES["toe-and-heel"],
    CASES["no-heel-off"],
    dataclasses.replace(CASES["table3-1kmh"], speed=0.5 / 3.6),
]


@pytest.mark.parametrize("block", [gait.PLANNING_BLOCK_SAMPLES, 700], ids=["one-block", "blocks-of-700"])
@pytest.mark.parametrize("kind", ["default", "quintic"])
def test_a_batch_planned_at_once_is_each_gait_planned_alone_bit_for_bit(monkeypatch, block, kind):
    """Every array equal to the last bit and of the same dtype, every refusal the same error with the
    same text, kind and amount (the failing sample counted within its own gait), whether the
    batch is one numpy pass or several blocks, one gait longer than a block."""
    monkeypatch.setattr(gait, "PLANNING_BLOCK_SAMPLES", block)
    interpolation = INTERPOLATIONS[kind]
    outcomes = plan_cycles(BATCH, MODEL, interpolation=interpolation)
    assert len(outcomes) == len(BATCH)
    refused = []
    for params, outcome in zip(BATCH, outcomes):
        try:
            expected = plan_cycle(params, MODEL, interpolation=interpolation)
        except GaitPlanningError as error:
            assert type(outcome) is type(error) and str(outcome) == str(error)
            assert (outcome.kind, outcome.amount) == (error.kind, error.amount)
            refused.append(type(error))
            continue
        assert outcome.params is params and outcome.model is MODEL
        for field in (*FIELDS, "phase"):
            planned, alone = getattr(outcome, field), getattr(expected, field)
            assert planned.dtype == alone.dtype and planned.shape == alone.shape, field
            assert planned.tobytes() == alone.tobytes(), field
    assert refused == [GaitParameterError, InverseKinematicsError]


def test_a_batch_honours_the_knee_bound_gait_by_gait():
    bound = 0.3  # rad: straighter than some of the batch's knees get
    outcomes = plan_cycles(BATCH, MODEL, min_knee_angle=bound)
    alone = []
    for params in BATCH:
        try:
            alone.append(plan_cycle(params, MODEL, min_knee_angle=bound).q.tobytes())
        except GaitPlanningError as error:
            alone.append(str(error))
    assert [outcome.q.tobytes() if not isinstance(outcome, GaitPlanningError) else str(outcome)
            for outcome in outcomes] == alone
    assert any("knee_straight" in str(outcome) for outcome in outcomes)
