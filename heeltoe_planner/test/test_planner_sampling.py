"""The planner's vectorised sampling: the same samples as the planner of commit e4da256 (before
the per-sample maths moved into ``sample_kernels``), and the kernels' polynomial evaluation
against numpy's own polynomial derivatives."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from heeltoe_planner.foot_trajectory import FootInterpolation, PitchInterpolation, SwingInterpolation
from heeltoe_planner.gait import plan_cycle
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
