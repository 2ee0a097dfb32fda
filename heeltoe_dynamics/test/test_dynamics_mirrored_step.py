"""compute_dynamics with ``mirror_steps``: the first step solved, the second mirrored from it,
against every sample solved; samples that are not two mirrored steps all solved."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from heeltoe_dynamics.contacts import SPLITS
from heeltoe_dynamics.dynamics import compute_dynamics, compute_dynamics_from_arrays, mirrored_step_shift
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model

MODEL = load_robot_model()
CASES = {
    "table3-1kmh": dataclasses.replace(GaitParameters.table3(MODEL, speed=1.0 / 3.6), sample_rate=200.0),
    "fast-50Hz": GaitParameters(speed=2.0 / 3.6, sample_rate=50.0),
    "toe-and-heel": GaitParameters(heel_roll_ratio=0.6, toe_roll_start_ratio=0.4),
}
FRICTIONS = (0.6, 0.1)
"""The default friction coefficient, and one so low that some samples slip (side-named reasons)."""


@pytest.mark.parametrize("friction", FRICTIONS)
@pytest.mark.parametrize("split", SPLITS)
@pytest.mark.parametrize("case", list(CASES))
def test_the_mirrored_second_step_is_every_sample_solved(case, split, friction):
    """Torques and wrenches to 1e-9 (N, N m; the solves' rounding), ZMPs, supports and heights
    to 1e-12 m, the same verdicts, and reasons that name the side that is in trouble then."""
    params = CASES[case]
    cycle = plan_cycle(params, MODEL)
    solved = compute_dynamics(cycle, split=split, friction_coefficient=friction)
    mirrored = compute_dynamics(cycle, split=split, friction_coefficient=friction, mirror_steps=True)
    half = cycle.q.shape[0] // 2
    assert mirrored_step_shift(MODEL, cycle.q, cycle.qd, cycle.qdd, cycle.phase) == pytest.approx(
        params.step_length, abs=1e-15)
    np.testing.assert_array_equal(mirrored.tau[half:], mirrored.tau[:half, [3, 4, 5, 0, 1, 2]])  # mirrored, not solved
    for field, tolerance in (("tau", 1e-9), ("wrench", 1e-9), ("zmp_kinematic", 1e-12), ("zmp_reaction", 1e-12),
                             ("support_interval", 1e-12), ("foot_point_height", 1e-12)):
        np.testing.assert_allclose(getattr(mirrored, field), getattr(solved, field), rtol=0, atol=tolerance,
                                   err_msg=field)
    np.testing.assert_array_equal(mirrored.feasible, solved.feasible)
    np.testing.assert_array_equal(mirrored.reason, solved.reason)
    np.testing.assert_array_equal(mirrored.phase, cycle.phase)
    if friction < 0.6:
        named = [[side in text for text in mirrored.reason[part]] for side in ("right", "left")
                 for part in (slice(None, half), slice(half, None))]
        assert all(any(flags) for flags in named), "each side slips in each step"


def test_samples_that_are_not_a_mirrored_step_are_all_solved():
    """A second half with one acceleration 1e-3 off or one sample's phases changed, an odd count,
    a robot whose legs differ: no step shift, and mirror_steps gives every sample solved, to the bit."""
    params = CASES["table3-1kmh"]
    cycle = plan_cycle(params, MODEL)
    half = cycle.q.shape[0] // 2
    moved = cycle.qdd.copy()
    moved[half + 7, 2] += 1e-3
    swapped = cycle.phase.copy()
    swapped[half + 3] = swapped[half + 3, ::-1] if swapped[half + 3, 0] != swapped[half + 3, 1] else (0, 0)
    arrays = dict(time=cycle.time, q=cycle.q, qd=cycle.qd, qdd=cycle.qdd, phase=cycle.phase)
    other_legs = dataclasses.replace(MODEL, legs=(MODEL.right, dataclasses.replace(
        MODEL.left, foot=dataclasses.replace(MODEL.left.foot, mass=MODEL.left.foot.mass + 0.1))))
    for model, changes in ((MODEL, dict(qdd=moved)), (MODEL, dict(phase=swapped)),
                           (MODEL, {name: array[:-1] for name, array in arrays.items()}), (other_legs, {})):
        given = {**arrays, **changes}
        assert mirrored_step_shift(model, given["q"], given["qd"], given["qdd"], given["phase"]) is None
        solved = compute_dynamics_from_arrays(**given, model=model)
        mirrored = compute_dynamics_from_arrays(**given, model=model, mirror_steps=True)
        for field in ("tau", "wrench", "zmp_kinematic", "zmp_reaction", "support_interval", "feasible", "reason"):
            np.testing.assert_array_equal(getattr(mirrored, field), getattr(solved, field), err_msg=field)
