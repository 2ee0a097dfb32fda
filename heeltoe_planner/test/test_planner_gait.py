"""The planned gait against Section 2 (with the reading notes' corrections), derived here.

Every expected value below is written from the paper's equations and the rolling
geometry, using the model's lengths; nothing is copied from the planner's output.
"""

import math

import numpy as np
import pytest

from heeltoe_planner.foot_trajectory import (
    FootInterpolation,
    FootTrajectory,
    PitchInterpolation,
    SwingInterpolation,
)
from heeltoe_planner.gait import (
    GaitTrajectory,
    InverseKinematicsError,
    minimum_foot_height,
    plan_cycle,
)
from heeltoe_planner.gait_parameters import GaitParameters, variant
from heeltoe_planner.hip_trajectory import HipTrajectory
from heeltoe_planner.kinematics import forward_kinematics, point_velocities
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.sample_kernels import foot_clock

MODEL = load_robot_model()
LEG = MODEL.right
L_AF, L_AB, L_AN = LEG.toe_length, LEG.heel_length, LEG.ankle_height
TOLERANCE = 1e-9

# With Table 3's hips (0.87-0.90 of the leg), a gait without heel-off or toe-off is out of
# reach by ~0.3 mm (see test_table3_hips_cannot_walk_without_heel_off); lower hips can.
LOW_HIPS = dict(hip_height_min=0.85 * LEG.length, hip_height_max=0.88 * LEG.length)
CASES = {
    "table3": GaitParameters(),
    "fast": GaitParameters(speed=2.0 / 3.6),
    "mid-stride-xam": GaitParameters(swing_mid_x_ratio=1.0, q_fm=0.05),
    "toe-and-heel": GaitParameters(heel_roll_ratio=0.6, toe_roll_start_ratio=0.4),
    **{name: variant(GaitParameters(**LOW_HIPS), name) for name in ("full", "no-heel-off", "no-toe-off", "neither")},
}


@pytest.fixture(params=list(CASES), scope="module")
def params(request):
    return CASES[request.param]


INTERPOLATIONS = {
    "default": FootInterpolation(),
    "rest-pitch": FootInterpolation(pitch=PitchInterpolation.REST_QUINTIC),
    "shape-preserving-pitch": FootInterpolation(pitch=PitchInterpolation.SHAPE_PRESERVING),
    "apex-swing": FootInterpolation(swing=SwingInterpolation.APEX_QUINTIC),
    "shape-preserving-pitch-apex-swing": FootInterpolation(PitchInterpolation.SHAPE_PRESERVING,
                                                           SwingInterpolation.APEX_QUINTIC),
}
"""Every test of ``trajectory`` (knots, rolling contact, derivatives, C2 continuity) runs under each."""


@pytest.fixture(params=list(INTERPOLATIONS), scope="module")
def interpolation(request):
    return INTERPOLATIONS[request.param]


@pytest.fixture(scope="module")
def trajectory(params, interpolation):
    return GaitTrajectory(params, MODEL, interpolation)


@pytest.fixture(scope="module")
def cycle(params):
    return plan_cycle(params, MODEL)


def right_foot_knots(p: GaitParameters) -> dict[float, tuple[float, float, float]]:
    """Eq. 1-3 with the notes' corrections: time -> expected right ankle (x, z, q_f)."""
    lift, strike = p.q_fb, -p.q_ff
    return {
        p.double_support_time: (
            L_AF * (1 - math.cos(lift)) + L_AN * math.sin(lift),
            L_AF * math.sin(lift) + L_AN * math.cos(lift),
            lift,
        ),
        p.double_support_time + p.swing_mid_time: (p.swing_mid_x, L_AN + p.swing_height, p.q_fm),
        p.step_period: (
            2 * p.step_length + L_AB * (math.cos(strike) - 1) + L_AN * math.sin(strike),
            -L_AB * math.sin(strike) + L_AN * math.cos(strike),
            strike,
        ),
    }


def all_knots(p: GaitParameters) -> list[float]:
    """Every instant where a curve changes piece, over one cycle [0, 2*T_c)."""
    step, double = p.step_period, p.double_support_time
    foot = [0.0, p.toe_roll_start_time, double, double + p.swing_mid_time, step, step + p.heel_roll_time]
    hip_z = [0.5 * double, double + 0.5 * p.single_support_time]
    times = foot + [(t + step) % (2 * step) for t in foot] + [double, step + double] + hip_z + [t + step for t in hip_z]
    return sorted(set(times))


def test_foot_knots(trajectory, params):
    samples = trajectory.evaluate(np.array(list(right_foot_knots(params))))
    np.testing.assert_allclose(samples.ankle[:, 0, :], list(right_foot_knots(params).values()), atol=TOLERANCE, rtol=0)


def test_flat_phases_stand_at_their_footholds(trajectory, params):
    step = params.step_period
    first = np.linspace(0.0, params.toe_roll_start_time, 7)
    last = np.linspace(step + params.heel_roll_time, 2 * step, 7, endpoint=False)
    ankle = trajectory.evaluate(np.concatenate((first, last))).ankle[:, 0, :]
    expected = [(0.0, L_AN, 0.0)] * 7 + [(2 * params.step_length, L_AN, 0.0)] * 7
    np.testing.assert_allclose(ankle, expected, atol=TOLERANCE, rtol=0)


def test_rolling_ankle_follows_the_fixed_edge(trajectory, params):
    step, double = params.step_period, params.double_support_time
    on_toe = np.linspace(params.toe_roll_start_time, double, 11)
    on_heel = np.linspace(step, step + params.heel_roll_time, 11)
    toe = trajectory.evaluate(on_toe).ankle[:, 0, :]
    q = toe[:, 2]
    np.testing.assert_allclose(toe[:, 0], L_AF - L_AF * np.cos(q) + L_AN * np.sin(q), atol=TOLERANCE, rtol=0)
    np.testing.assert_allclose(toe[:, 1], L_AF * np.sin(q) + L_AN * np.cos(q), atol=TOLERANCE, rtol=0)
    heel = trajectory.evaluate(on_heel).ankle[:, 0, :]
    q = heel[:, 2]
    heel_x = 2 * params.step_length - L_AB
    np.testing.assert_allclose(heel[:, 0], heel_x + L_AB * np.cos(q) + L_AN * np.sin(q), atol=TOLERANCE, rtol=0)
    np.testing.assert_allclose(heel[:, 1], -L_AB * np.sin(q) + L_AN * np.cos(q), atol=TOLERANCE, rtol=0)
    if params.q_fb > 0:
        assert np.all(np.diff(toe[:, 2]) > 0)  # heel rising: positive pitch
    if params.q_ff > 0:
        assert np.all(heel[:-1, 2] < 0)  # toe up after heel strike


def test_left_foot_is_right_shifted_by_a_step(trajectory, params):
    step, length = params.step_period, params.step_length
    times = np.linspace(0.0, 2 * step, 50, endpoint=False)
    left = trajectory.evaluate(times)
    earlier = trajectory.evaluate(times - step)
    expected = earlier.ankle[:, 0, :] + [length, 0.0, 0.0]
    np.testing.assert_allclose(left.ankle[:, 1, :], expected, atol=TOLERANCE, rtol=0)
    np.testing.assert_allclose(left.ankle_d[:, 1, :], earlier.ankle_d[:, 0, :], atol=TOLERANCE, rtol=0)
    np.testing.assert_array_equal(left.phase[:, 1], earlier.phase[:, 0])


def test_hip_knots_and_upright_trunk(trajectory, params):
    step, double, length = params.step_period, params.double_support_time, params.step_length
    x_times = [0.0, double, step, step + double, 2 * step]
    x_values = [params.x_ed, length - params.x_sd, length + params.x_ed, 2 * length - params.x_sd, 2 * length + params.x_ed]
    np.testing.assert_allclose(trajectory.evaluate(np.array(x_times)).q[:, 6], x_values, atol=TOLERANCE, rtol=0)
    half_single = 0.5 * params.single_support_time
    z_times = [0.5 * double, double + half_single, step + 0.5 * double, step + double + half_single]
    low, high = params.hip_height_min, params.hip_height_max
    np.testing.assert_allclose(trajectory.evaluate(np.array(z_times)).q[:, 7], [low, high, low, high], atol=TOLERANCE, rtol=0)
    samples = trajectory.evaluate(np.linspace(0, 2 * step, 40))
    assert np.all(samples.q[:, 8] == 0) and np.all(samples.qd[:, 8] == 0) and np.all(samples.qdd[:, 8] == 0)


def test_phases(trajectory, params):
    step, double = params.step_period, params.double_support_time
    expected = [
        (0.5 * params.toe_roll_start_time, FootPhase.FLAT),
        (min(0.5 * (params.toe_roll_start_time + double), double - 1e-6), FootPhase.TOE if params.q_fb > 0 else FootPhase.FLAT),
        (0.5 * (double + step), FootPhase.SWING),
        (step + 0.5 * params.heel_roll_time, FootPhase.HEEL if params.q_ff > 0 else FootPhase.FLAT),
        (0.5 * (step + params.heel_roll_time + 2 * step), FootPhase.FLAT),
    ]
    times, phases = zip(*expected)
    np.testing.assert_array_equal(trajectory.evaluate(np.array(times)).phase[:, 0], phases)


def test_cycle_layout(cycle, params):
    count = 2 * round(params.step_period * params.sample_rate)  # even: both steps get the same samples
    assert cycle.time.shape == (count,)
    np.testing.assert_allclose(cycle.time, np.arange(count) * 2 * params.step_period / count, rtol=0, atol=1e-15)
    for name, shape in (("q", (count, 9)), ("qd", (count, 9)), ("qdd", (count, 9)), ("ankle", (count, 2, 3)),
                        ("ankle_d", (count, 2, 3)), ("ankle_dd", (count, 2, 3)), ("knee", (count, 2, 2))):
        array = getattr(cycle, name)
        assert array.shape == shape and array.dtype == np.float64 and np.all(np.isfinite(array))
    assert cycle.phase.shape == (count, 2) and cycle.phase.dtype == np.int8
    assert cycle.params is params and cycle.model is MODEL


def test_forward_kinematics_reproduces_hip_knee_ankle(cycle):
    for side, points in enumerate(forward_kinematics(cycle.q, MODEL)):
        leg = MODEL.legs[side]
        np.testing.assert_allclose(points.hip, cycle.q[:, 6:8] + leg.hip, atol=TOLERANCE, rtol=0)
        np.testing.assert_allclose(points.knee, cycle.knee[:, side], atol=TOLERANCE, rtol=0)
        np.testing.assert_allclose(points.ankle, cycle.ankle[:, side, :2], atol=TOLERANCE, rtol=0)
        foot_pitch = cycle.q[:, 8] + cycle.q[:, 3 * side : 3 * side + 3].sum(axis=1)
        np.testing.assert_allclose(foot_pitch, cycle.ankle[:, side, 2], atol=TOLERANCE, rtol=0)
        assert np.all(cycle.q[:, 3 * side + 1] > 0)  # knee ahead of the hip-ankle line
        hip_to_knee = points.knee - points.hip
        hip_to_ankle = points.ankle - points.hip
        cross = hip_to_ankle[:, 0] * hip_to_knee[:, 1] - hip_to_ankle[:, 1] * hip_to_knee[:, 0]
        assert np.all(cross > 0)  # knee on the forward side of the downward hip-ankle line


def test_contact_points_stand_still_and_nothing_sinks(cycle):
    positions = forward_kinematics(cycle.q, MODEL)
    velocities = point_velocities(cycle.q, cycle.qd, MODEL)
    contact = {FootPhase.FLAT: ("sole", "toe", "heel"), FootPhase.TOE: ("toe",), FootPhase.HEEL: ("heel",)}
    for side in (0, 1):
        phase = cycle.phase[:, side]
        for name in ("sole", "toe", "heel"):
            assert getattr(positions[side], name)[:, 1].min() > -TOLERANCE
        for which, names in contact.items():
            mask = phase == which
            for name in names:
                speed = np.hypot(*getattr(velocities[side], name)[mask].T)
                assert speed.size == 0 or speed.max() < TOLERANCE
                np.testing.assert_allclose(getattr(positions[side], name)[mask, 1], 0.0, atol=TOLERANCE)
        assert np.any(phase == FootPhase.SWING) and np.any(phase == FootPhase.FLAT)
    assert minimum_foot_height(cycle, FootPhase.SWING) > 0.0
    assert minimum_foot_height(cycle) > -TOLERANCE


def test_minimum_foot_height_reports_a_dipping_swing():
    params = GaitParameters(q_fm=math.radians(30), swing_height=0.01)
    cycle = plan_cycle(params, MODEL)
    positions = forward_kinematics(cycle.q, MODEL)
    swing_heights = [
        getattr(positions[side], name)[cycle.phase[:, side] == FootPhase.SWING, 1]
        for side in (0, 1)
        for name in ("sole", "toe", "heel")
    ]
    expected = min(heights.min() for heights in swing_heights)
    assert expected < -0.01  # the toe, lowered 30 degrees, passes below the ground
    assert minimum_foot_height(cycle, FootPhase.SWING) == pytest.approx(expected, abs=1e-12)
    assert minimum_foot_height(cycle) == pytest.approx(expected, abs=1e-12)


def away_from_knots(params: GaitParameters, count: int, margin: float) -> np.ndarray:
    rng = np.random.default_rng(7)
    times = rng.uniform(0.0, 2 * params.step_period, 4 * count)
    knots = np.array(all_knots(params) + [2 * params.step_period])
    clear = np.min(np.abs(times[:, None] - knots[None, :]), axis=1) > margin
    return times[clear][:count]


def finite_difference_errors(trajectory, times, step):
    """Max |analytic - central difference| of first and second derivatives, over all coordinates."""
    centre = trajectory.evaluate(times)
    ahead = trajectory.evaluate(times + step)
    behind = trajectory.evaluate(times - step)
    errors = []
    for value, first, second in (("q", "qd", "qdd"), ("ankle", "ankle_d", "ankle_dd")):
        plus, minus, mid = getattr(ahead, value), getattr(behind, value), getattr(centre, value)
        errors.append(np.abs((plus - minus) / (2 * step) - getattr(centre, first)).max())
        errors.append(np.abs((plus - 2 * mid + minus) / step**2 - getattr(centre, second)).max())
    return np.array(errors)


def test_analytic_derivatives_match_finite_differences_at_second_order(trajectory, params):
    # 2.5e-4 T_c (5e-4 before the quintic interpolations, whose larger fourth derivatives at
    # 2 km/h put the central difference's truncation error just past the 5e-3 bound).
    step = 2.5e-4 * params.step_period
    times = away_from_knots(params, 60, 3 * step)
    coarse = finite_difference_errors(trajectory, times, step)
    fine = finite_difference_errors(trajectory, times, step / 2)
    assert np.all(fine < 5e-3)
    ratios = coarse / fine
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios


CONTINUITY_STEP = 1e-8


def limits(trajectory, time):
    """Left and right limits (linear extrapolation, O(step^2)) of every planned array at ``time``."""
    offsets = np.array([-2.0, -1.0, 1.0, 2.0]) * CONTINUITY_STEP
    samples = trajectory.evaluate(time + offsets)
    names = ("q", "qd", "qdd", "ankle", "ankle_d", "ankle_dd", "knee")
    left = {name: 2 * getattr(samples, name)[1] - getattr(samples, name)[0] for name in names}
    right = {name: 2 * getattr(samples, name)[2] - getattr(samples, name)[3] for name in names}
    return left, right


def test_c2_continuity_at_every_knot_and_across_the_wrap(trajectory, params):
    for knot in all_knots(params) + [2 * params.step_period]:
        left, right = limits(trajectory, knot)
        for name in left:
            np.testing.assert_allclose(left[name], right[name], atol=1e-6, rtol=0, err_msg=f"{name} at t = {knot}")


def test_periodic_samples_wrap_onto_the_next_cycle(trajectory, params):
    times = np.array([0.1, 0.9])
    now, later = trajectory.evaluate(times), trajectory.evaluate(times + 2 * params.step_period)
    shift = np.zeros(9)
    shift[6] = 2 * params.step_length
    np.testing.assert_allclose(later.q, now.q + shift, atol=TOLERANCE, rtol=0)
    np.testing.assert_allclose(later.qd, now.qd, atol=TOLERANCE, rtol=0)
    np.testing.assert_allclose(later.qdd, now.qdd, atol=TOLERANCE, rtol=0)


def test_table3_hips_cannot_walk_without_heel_off():
    """Without heel-off the rear foot stays flat at x = 0 while the hip reaches D_c - x_sd at T_d."""
    params = variant(GaitParameters(), "no-heel-off")
    count = params.sample_count
    times = np.arange(count) * (2 * params.step_period / count)
    hip = HipTrajectory(params).evaluate(times)[0] + np.array(MODEL.right.hip)[:, None]
    ankle = FootTrajectory(params, MODEL.right).evaluate(*foot_clock(times, 0, params.step_period, params.step_length)).state[0, :2]
    excess = np.hypot(*(ankle - hip)) - (LEG.thigh_length + LEG.shank_length)
    first = int(np.flatnonzero(excess > 0)[0])
    with pytest.raises(InverseKinematicsError) as raised:
        plan_cycle(params, MODEL)
    error = raised.value
    assert (error.side, error.kind, error.sample) == ("right", "overreach", first)
    assert error.time == pytest.approx(times[first], abs=1e-15)
    assert error.amount == pytest.approx(excess[first], abs=1e-15)
    assert params.double_support_time <= error.time < params.step_period


def test_knee_bound_is_reported_with_its_shortfall():
    params = GaitParameters()
    knee = plan_cycle(params, MODEL).q[:, [1, 4]]
    bound = float(np.median(knee))
    with pytest.raises(InverseKinematicsError) as raised:
        plan_cycle(params, MODEL, min_knee_angle=bound)
    error = raised.value
    straight = knee < bound
    first = int(np.flatnonzero(straight.any(axis=1))[0])
    side = 0 if straight[first, 0] else 1
    assert (error.kind, error.sample, error.side) == ("knee_straight", first, ("right", "left")[side])
    assert error.amount == pytest.approx(bound - knee[first, side], abs=1e-12)
    assert "rad" in str(error)


def test_sample_order_does_not_change_the_plan(trajectory, params):
    """The per-piece evaluation of sorted runs equals the stably sorted path on shuffled times."""
    times = trajectory.sample_times()
    order = np.random.default_rng(11).permutation(times.shape[0])
    planned, shuffled = trajectory.evaluate(times), trajectory.evaluate(times[order])
    for name in ("q", "qd", "qdd", "ankle", "ankle_d", "ankle_dd", "knee", "phase"):
        np.testing.assert_allclose(getattr(shuffled, name), getattr(planned, name)[order], atol=1e-12, rtol=0, err_msg=name)


def test_rolls_overlap_in_toe_and_heel_double_support():
    """With T_dm2 < T_dm1 the rear foot is on its toe while the front is still on its heel
    (Table 4), in both steps; with the default order (T_dm1 < T_dm2) never."""
    overlapping = plan_cycle(CASES["toe-and-heel"], MODEL).phase.tolist()
    for rear, front in ((0, 1), (1, 0)):
        assert any(p[rear] == FootPhase.TOE and p[front] == FootPhase.HEEL for p in overlapping)
    default = plan_cycle(CASES["table3"], MODEL).phase.tolist()
    assert not any({p[0], p[1]} == {FootPhase.TOE, FootPhase.HEEL} for p in default)


@pytest.mark.parametrize("field, value", [("double_support_ratio", 5e-324), ("swing_mid_ratio", 1 - 1e-9),
                                          ("heel_roll_ratio", 1e-300), ("toe_roll_start_ratio", 1e-300)])
def test_a_ratio_cutting_a_phase_below_a_millisecond_names_that_ratio(field, value):
    import dataclasses

    from heeltoe_planner.errors import GaitParameterError
    from heeltoe_planner.gait_parameters import MIN_PHASE_DURATION, validate

    params = dataclasses.replace(GaitParameters(), **{field: value})
    with pytest.raises(GaitParameterError) as refused:
        validate(params, load_robot_model())
    assert refused.value.field == field and str(MIN_PHASE_DURATION) in str(refused.value)


def test_the_sample_budget_is_checked_without_planning():
    from heeltoe_planner.errors import GaitParameterError
    from heeltoe_planner.gait_parameters import check_sample_budget, planned_samples

    table3 = GaitParameters()
    assert planned_samples(table3) == pytest.approx(table3.sample_count, abs=0.5)  # 2*D_c/V*rate, as planned
    check_sample_budget(table3, table3.sample_count)  # exactly at the bound: accepted
    for change, field in (({"sample_rate": 1e9}, "sample_rate"), ({"speed": 1e-6}, "speed")):
        with pytest.raises(GaitParameterError) as refused:
            check_sample_budget(GaitParameters(**change), 20_000)
        assert refused.value.field == field
    check_sample_budget(GaitParameters(speed=0.0), 20_000)  # left to validate, which names the field
