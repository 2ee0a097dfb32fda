"""A complete walk against its definition (heeltoe_planner.walk docstring), derived here.

The standing poses follow from the stance (footholds 0 and D_c, feet flat, hip at a
fraction of the stance), the junctions are checked for C2 continuity twice (analytic
limits from both sides, and finite differences across them), and the cycles are
compared with the periodic gait evaluated by the cycle planner.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from heeltoe_planner.errors import GaitParameterError
from heeltoe_planner.gait import GaitTrajectory
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.walk import STANDING_KNEE_BEND, WalkParameters, WalkSegment, WalkTrajectory, plan_walk

MODEL = load_robot_model()
TABLE3 = GaitParameters.table3(MODEL)
CASES = {
    "table3": (TABLE3, WalkParameters()),
    "table3-0.5kmh-1-cycle": (GaitParameters.table3(MODEL, speed=0.5 / 3.6), WalkParameters(cycles=1)),
    "given-durations": (TABLE3, WalkParameters(cycles=2, start_duration=0.9, stop_duration=0.7,
                                               standing_hip_height=0.69)),
}


@pytest.fixture(params=list(CASES), scope="module")
def case(request):
    params, walk = CASES[request.param]
    return params, walk, WalkTrajectory(params, MODEL, walk), plan_walk(params, MODEL, walk)


def test_first_and_last_samples_are_exactly_at_rest(case):
    _, _, _, walk = case
    for sample in (0, -1):
        assert np.all(walk.qd[sample] == 0.0), walk.qd[sample]
        assert np.all(walk.qdd[sample] == 0.0), walk.qdd[sample]
        assert np.all(walk.ankle_d[sample] == 0.0) and np.all(walk.ankle_dd[sample] == 0.0)
    assert walk.time[0] == 0.0
    assert np.allclose(np.diff(walk.time), 1.0 / walk.params.sample_rate, rtol=0, atol=1e-12)


def test_standing_poses_follow_from_the_stance(case):
    params, walk_parameters, _, walk = case
    height = params.hip_height_min if walk_parameters.standing_hip_height is None else walk_parameters.standing_hip_height
    step = params.step_length
    stride = 2.0 * step * walk_parameters.cycles
    ankle_height = MODEL.right.ankle_height
    # Start: right foot flat at x = 0, left at D_c; hip a quarter of the way from rear to front.
    expected = {0: (0.0, step, walk_parameters.start_hip_ratio * step),
                -1: (stride, stride + step, stride + walk_parameters.stop_hip_ratio * step)}
    for sample, (right, left, hip_x) in expected.items():
        np.testing.assert_allclose(walk.ankle[sample, :, 0], [right, left], atol=1e-12)
        np.testing.assert_allclose(walk.ankle[sample, :, 1], ankle_height, atol=1e-12)
        np.testing.assert_allclose(walk.ankle[sample, :, 2], 0.0, atol=1e-12)
        np.testing.assert_allclose(walk.q[sample, 6:], [hip_x, height, 0.0], atol=1e-12)


def test_feet_stand_flat_and_still_during_start_and_stop(case):
    _, _, _, walk = case
    for segment in (WalkSegment.START, WalkSegment.STOP):
        part = walk.part(segment)
        assert np.all(walk.phase[part] == FootPhase.FLAT)
        assert np.ptp(walk.ankle[part], axis=0).max() == 0.0
        assert np.all(walk.ankle_d[part] == 0.0)


def test_cycles_are_the_periodic_gait_shifted_in_time(case):
    params, walk_parameters, _trajectory, walk = case
    part = walk.part(WalkSegment.CYCLES)
    cycle_times = walk.time[part] - walk.junctions[0] + params.toe_roll_start_time
    expected = GaitTrajectory(params, MODEL).evaluate(cycle_times)
    for name in ("q", "qd", "qdd", "ankle", "phase"):
        np.testing.assert_allclose(getattr(walk, name)[part], getattr(expected, name), atol=1e-12, err_msg=name)
    # 2N steps: each foot swings once per cycle, and N times in all.
    for side in (0, 1):
        lifts = np.count_nonzero(np.diff((walk.phase[:, side] == FootPhase.SWING).astype(int)) == 1)
        assert lifts == walk_parameters.cycles
    assert walk.junctions[1] - walk.junctions[0] == pytest.approx(
        walk_parameters.cycles * params.cycle_period + params.heel_roll_time - params.toe_roll_start_time, abs=1e-12)


@pytest.mark.parametrize("which", [0, 1])
def test_junctions_are_c2(case, which):
    _, _, trajectory, _ = case
    junction = (trajectory.start_end, trajectory.stop_start)[which]
    epsilon = 1e-9
    before = trajectory.evaluate(np.array([junction - epsilon]))
    after = trajectory.evaluate(np.array([junction + epsilon]))
    assert before.segment[0] != after.segment[0]
    # Analytic limits from both sides agree to what 2e-9 s of motion can change.
    for name, tolerance in (("q", 1e-8), ("qd", 1e-7), ("qdd", 1e-6)):
        np.testing.assert_allclose(getattr(before, name)[0], getattr(after, name)[0], atol=tolerance, err_msg=name)
    # Finite differences straddling the junction agree with the analytic rates: a jump in
    # acceleration a would leave the second difference off by a / 2; a jump j in jerk (C2
    # allows one) leaves it off by j h / 3, ~1e-3 here.
    h = 1e-5
    samples = trajectory.evaluate(np.array([junction - h, junction, junction + h]))
    velocity = (samples.q[2] - samples.q[0]) / (2 * h)
    acceleration = (samples.q[2] - 2 * samples.q[1] + samples.q[0]) / h**2
    np.testing.assert_allclose(velocity, samples.qd[1], atol=1e-5)
    np.testing.assert_allclose(acceleration, samples.qdd[1], atol=2e-3)


def test_finite_differences_match_the_rates_everywhere(case):
    _, _, trajectory, walk = case
    h = 1e-6
    plus, minus = trajectory.evaluate(walk.time[1:-1] + h), trajectory.evaluate(walk.time[1:-1] - h)
    np.testing.assert_allclose((plus.q - minus.q) / (2 * h), walk.qd[1:-1], atol=1e-5)
    np.testing.assert_allclose((plus.qd - minus.qd) / (2 * h), walk.qdd[1:-1], atol=1e-3)


def test_default_weight_shift_moves_the_hip_forward_once():
    walk = plan_walk(TABLE3, MODEL)
    for segment in (WalkSegment.START, WalkSegment.STOP):
        part = walk.part(segment)
        assert np.all(walk.qd[part, 6] >= 0.0), segment
    # Default duration 2 d / v: the mean hip speed is half the speed it joins the cycle with.
    junction = WalkTrajectory(TABLE3, MODEL).evaluate(np.array([walk.junctions[0]]))
    travel = junction.q[0, 6] - walk.q[0, 6]
    assert walk.junctions[0] == pytest.approx(2.0 * travel / junction.qd[0, 6], rel=1e-9)


@pytest.mark.parametrize(
    "params, walk, field",
    [
        (dataclasses.replace(TABLE3, heel_roll_ratio=0.6, toe_roll_start_ratio=0.4), WalkParameters(), "toe_roll_start_ratio"),
        (TABLE3, WalkParameters(cycles=0), "cycles"),
        (TABLE3, WalkParameters(start_duration=-1.0), "start_duration"),
        (TABLE3, WalkParameters(stop_hip_ratio=1.5), "stop_hip_ratio"),
        (TABLE3, WalkParameters(start_hip_ratio=0.9), "start_hip_ratio"),
        (TABLE3, WalkParameters(standing_hip_height=float("nan")), "standing_hip_height"),
    ],
)
def test_bad_walk_parameters_name_their_field(params, walk, field):
    with pytest.raises(GaitParameterError) as error:
        WalkTrajectory(params, MODEL, walk)
    assert error.value.field == field


def test_default_standing_height_keeps_the_knees_off_the_singularity():
    """A long stance cannot be stood at hip_height_min; the hip is lowered until the
    straighter standing knee is bent exactly STANDING_KNEE_BEND (5 deg).  The gait: the
    paper-setting 1.5 km/h min-energy optimum of docs/reproduction (a 0.48 m step)."""
    sweep = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "sweep.json"
    run = next(r for r in json.loads(sweep.read_text())["runs"] if r["objective"] == "min_energy"
               and r["speed_kmh"] == 1.5)
    params = GaitParameters(**run["parameters"])
    walk = plan_walk(params, MODEL, WalkParameters(cycles=1))
    knees = walk.q[[0, -1]][:, [1, 4]]
    assert walk.q[0, 7] < params.hip_height_min
    assert knees.min() == pytest.approx(STANDING_KNEE_BEND, abs=1e-9)
    assert np.all(knees >= STANDING_KNEE_BEND - 1e-9)
