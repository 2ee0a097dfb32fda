"""The foot interpolations between the paper's knots: the default is the original planner,
the alternatives keep their stated properties (C2 and knots for all: test_planner_gait)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from heeltoe_planner.foot_trajectory import FootInterpolation, FootTrajectory, PitchInterpolation, SwingInterpolation
from heeltoe_planner.gait import GaitTrajectory
from heeltoe_planner.gait_parameters import GaitParameters, variant
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.splines import quintic_hermite, shape_preserving_rates

MODEL = load_robot_model()
REFERENCE = Path(__file__).parent / "data" / "default_plan_b3e7272.npz"
"""GaitTrajectory(params, model).evaluate(97 uniform times over one cycle) for the cases below,
written by the planner of commit b3e7272, before interpolation was an option (its sources from
``git archive b3e7272 heeltoe_planner`` on PYTHONPATH)."""
LOW_HIPS = dict(hip_height_min=0.85 * MODEL.right.length, hip_height_max=0.88 * MODEL.right.length)
REFERENCE_CASES = {
    "table3": GaitParameters(),
    "fast": GaitParameters(speed=2.0 / 3.6),
    "mid-stride-xam": GaitParameters(swing_mid_x_ratio=1.0, q_fm=0.05),
    "toe-and-heel": GaitParameters(heel_roll_ratio=0.6, toe_roll_start_ratio=0.4),
    "no-heel-off": variant(GaitParameters(**LOW_HIPS), "no-heel-off"),
}


@pytest.mark.parametrize("name", list(REFERENCE_CASES))
def test_the_default_interpolation_is_the_original_planner(name):
    params = REFERENCE_CASES[name]
    reference = np.load(REFERENCE)
    cycle = GaitTrajectory(params, MODEL).evaluate(np.linspace(0.0, params.cycle_period, 97, endpoint=False))
    for field in ("q", "qd", "qdd", "ankle", "ankle_d", "ankle_dd"):
        # Equal to rounding: the curves are now evaluated by Horner's scheme instead of a matrix
        # product with the powers of the local time, which moves the last bits of values up to
        # ~100 rad/s^2 (qdd) by up to ~1e-12 absolute, ~1e-14 relative; hence rtol 1e-13 too.
        np.testing.assert_allclose(getattr(cycle, field), reference[f"{name}/{field}"], rtol=1e-13, atol=1e-12,
                                   err_msg=field)


def test_quintic_hermite_takes_the_given_state_at_every_knot():
    knots = [0.0, 0.3, 1.0, 1.2]
    rng = np.random.default_rng(3)
    values, rates, accelerations = (rng.normal(size=(4, 2)) for _ in range(3))
    curve = quintic_hermite(knots, values, rates, accelerations)
    for index, knot in enumerate(knots):
        for side in (-1e-12, 1e-12) if 0 < index < 3 else (0.0,):
            state = curve.derivatives_at(knot + side)
            # 1e-7: the 1e-12 s offset times third derivatives of order 1e4 on these short random pieces.
            np.testing.assert_allclose(state, [values[index], rates[index], accelerations[index]], rtol=0, atol=1e-7)


def test_shape_preserving_rates_are_pchips_inside_and_zero_at_the_ends():
    knots = [0.0, 0.25, 0.7, 1.0, 1.6, 2.0]
    values = [0.0, 0.3, 0.1, -0.2, -0.25, 0.0]  # an extremum, two monotone runs, a minimum
    rates = shape_preserving_rates(knots, values)
    np.testing.assert_allclose(rates[1:-1], PchipInterpolator(knots, values).derivative()(knots[1:-1]), atol=1e-14)
    assert rates[0] == rates[-1] == 0.0 and rates[1] == 0.0 and rates[4] == 0.0


PITCH_CASES = [GaitParameters(), GaitParameters(q_fm=0.3), GaitParameters(q_fm=-0.1, q_ff=0.3),
               GaitParameters(heel_roll_ratio=0.6, toe_roll_start_ratio=0.4)]


@pytest.mark.parametrize("params", PITCH_CASES)
@pytest.mark.parametrize("kind", [PitchInterpolation.REST_QUINTIC, PitchInterpolation.SHAPE_PRESERVING])
def test_quintic_pitches_stay_within_their_knot_values(params, kind):
    foot = FootTrajectory(params, MODEL.right, FootInterpolation(pitch=kind))
    pitch = foot.pitch(np.linspace(0.0, params.cycle_period, 4001))[0, 0]
    knots = [0.0, params.q_fb, params.q_fm, -params.q_ff]
    assert pitch.max() <= max(knots) + 1e-12 and pitch.min() >= min(knots) - 1e-12


def test_the_clamped_pitch_overshoots_the_knots_the_quintics_keep():
    """Why the alternatives are worth ablating: Table 3's clamped pitch goes past +-10 deg."""
    params = GaitParameters()
    pitch = FootTrajectory(params, MODEL.right).pitch(np.linspace(0.0, params.cycle_period, 4001))[0, 0]
    assert math.degrees(pitch.max()) > 12.0 and math.degrees(pitch.min()) < -15.0


@pytest.mark.parametrize("params", [GaitParameters(), GaitParameters(speed=2.0 / 3.6, swing_mid_x_ratio=1.0)])
def test_the_apex_swing_is_level_and_at_mean_speed_at_the_mid_knot(params):
    foot = FootTrajectory(params, MODEL.right, FootInterpolation(swing=SwingInterpolation.APEX_QUINTIC))
    lift_off, mid, strike = foot.swing.breaks
    state = foot.swing.derivatives_at(mid)
    start, end = foot.swing.derivatives_at(lift_off)[0], foot.swing.derivatives_at(strike)[0]
    np.testing.assert_allclose(state[0], (params.swing_mid_x, MODEL.right.ankle_height + params.swing_height),
                               atol=1e-12)
    np.testing.assert_allclose(state[1], ((end[0] - start[0]) / (strike - lift_off), 0.0), atol=1e-12)
    np.testing.assert_allclose(state[2], 0.0, atol=1e-9)
