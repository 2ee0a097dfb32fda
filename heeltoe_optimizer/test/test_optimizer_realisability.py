"""The realisability checks against independent truths: gaits built to break one check each,
the paper setting's 1 km/h optimum, Table 3's gait, a second URDF parser, a direct margin
computation, the CoM's vertical acceleration and scipy's linprog."""

from __future__ import annotations

import dataclasses
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait, evaluate_genome
from heeltoe_optimizer.penalties import ViolationKind
from heeltoe_optimizer.realisability import (
    INFEASIBLE_OFFSET,
    REALISABLE_FITNESS_BOUND,
    UNPLANNED_OFFSET,
    RealisabilityLimits,
    check_motion,
    constrained_fitness,
    total_violation,
)
from heeltoe_optimizer.search_space import TABLE3_GENOME, decode
from heeltoe_patterns.pattern_store import InvalidPatternError, PatternNotFoundError, PatternStore
from heeltoe_planner.gait import minimum_foot_height, plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.kinematics import forward_kinematics
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import JOINT_NAMES, default_urdf_path, load_robot_model

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from heeltoe_testing.realisability_cases import (
    ANKLE_BEYOND_LIMIT,
    CASES,
    DEG,
    EXPECTED_TEXT,
    KMH,
    PAPER_MIN_ENERGY_1KMH,
    PULLING,
    case_pattern,
)

MODEL = load_robot_model()
FRICTION = 0.6


def _planned(genome, speed):
    params = decode(genome, speed, MODEL)
    cycle = plan_cycle(params, MODEL)
    return params, cycle, compute_dynamics(cycle, split="constrained", friction_coefficient=FRICTION)


def _kinds(metrics):
    return [v.kind for v in metrics.violations]


@pytest.fixture(scope="module")
def table3():
    return _planned(TABLE3_GENOME, KMH)


@pytest.fixture(scope="module")
def paper_optimum():
    return _planned(PAPER_MIN_ENERGY_1KMH, KMH)


def test_urdf_limits_match_a_second_parser():
    root = ET.parse(default_urdf_path()).getroot()
    by_name = {joint.get("name"): joint.find("limit") for joint in root.iter("joint")}
    for name, limits in zip(JOINT_NAMES, MODEL.joint_limits):
        element = by_name[name]
        assert limits.name == name
        assert (limits.lower, limits.upper, limits.velocity, limits.effort) == tuple(
            float(element.get(key)) for key in ("lower", "upper", "velocity", "effort"))


def test_table3_gait_at_1kmh_passes_every_check(table3):
    params, cycle, _dynamics = table3
    metrics = evaluate_gait(params, MODEL, EvaluationSettings())
    assert metrics.realisable and metrics.feasible and metrics.violations == ()
    report = metrics.realisability
    assert {c.kind for c in report.checks} == set(ViolationKind) - {ViolationKind.INVERSE_KINEMATICS,
                                                                      ViolationKind.INVALID_PARAMETERS}
    # Joint-limit headroom against the URDF's numbers read by xml.etree.
    root = ET.parse(default_urdf_path()).getroot()
    limit = {j.get("name"): j.find("limit") for j in root.iter("joint")}
    slack = min(min(cycle.q[:, k].min() - float(limit[n].get("lower")), float(limit[n].get("upper")) - cycle.q[:, k].max())
                for k, n in enumerate(JOINT_NAMES))
    assert report.check(ViolationKind.JOINT_POSITION).headroom == pytest.approx(slack, abs=1e-12)
    assert report.check(ViolationKind.JOINT_POSITION).headroom > 0.0


def test_zmp_margin_equals_a_direct_computation_from_foot_points_and_reaction_zmp(table3, paper_optimum):
    """Second method: support ends from the planner's foot points and phases, margin in a loop,
    on the ZMP of the ground reactions (Eq. 16), equal to Eq. 15's where forces are physical."""
    for params, cycle, dynamics in (table3, paper_optimum):
        right, left = forward_kinematics(cycle.q, MODEL)
        margins = []
        for n in range(cycle.time.size):
            ends = []
            for points, phase in zip((right, left), cycle.phase[n]):
                if phase == FootPhase.FLAT:
                    ends += [points.heel[n, 0], points.toe[n, 0]]
                elif phase == FootPhase.HEEL:
                    ends.append(points.heel[n, 0])
                elif phase == FootPhase.TOE:
                    ends.append(points.toe[n, 0])
            zmp = dynamics.zmp_reaction[n] if dynamics.feasible[n] else dynamics.zmp_kinematic[n]
            margins.append(min(zmp - min(ends), max(ends) - zmp))
        report = evaluate_gait(params, MODEL, EvaluationSettings()).realisability
        check = report.check(ViolationKind.ZMP_MARGIN)
        assert check.headroom + 0.010 == pytest.approx(min(margins), abs=1e-6)  # m; reaction vs kinematic ZMP
        first = next((t for t, m in zip(cycle.time, margins) if m < 0.010), None)
        assert (first is None) == check.passed
        if first is not None:
            assert check.first_time == pytest.approx(first, abs=0.02)


def test_paper_setting_optimum_at_1kmh_is_refused_for_its_zmp(paper_optimum):
    settings = EvaluationSettings(split="pseudoinverse", constraints="paper")
    assert evaluate_genome(PAPER_MIN_ENERGY_1KMH, KMH, settings).realisable is False  # GA-internal: contacts unchecked
    metrics = evaluate_gait(paper_optimum[0], MODEL, settings)  # an optimum's report: every check
    assert metrics.feasible  # the paper's three penalties do not see it
    assert not metrics.realisable
    zmp = metrics.realisability.check(ViolationKind.ZMP_MARGIN)
    assert not zmp.passed and metrics.stability_margin_mm == pytest.approx(-146.3, abs=0.5)
    assert -zmp.violation().amount == pytest.approx(metrics.stability_margin_mm / 1000.0 - 0.010, abs=1e-9)
    assert zmp.first_time == pytest.approx(1.134, abs=0.003)  # s into the cycle, right after the first step
    assert "zmp_margin" in metrics.realisability.violations[0].reason
    contact = metrics.realisability.check(ViolationKind.CONTACT_FORCES)
    assert not contact.passed and "CoP ahead of toe" in contact.detail  # the ZMP ahead of the stance toe
    # Under the realisable setting the same gait ranks behind every realisable one.
    assert evaluate_genome(PAPER_MIN_ENERGY_1KMH, KMH, EvaluationSettings()).fitness("min_energy") > \
        REALISABLE_FITNESS_BOUND


def test_ankle_beyond_its_limit_is_refused_naming_the_ankle():
    params, cycle, _ = _planned(ANKLE_BEYOND_LIMIT, KMH)
    metrics = evaluate_gait(params, MODEL, EvaluationSettings())
    assert _kinds(metrics) == [ViolationKind.JOINT_POSITION]
    violation = metrics.violations[0]
    ankles = cycle.q[:, [2, 5]]
    assert violation.amount == pytest.approx(-1.134 - ankles.min(), abs=1e-12)  # rad past the URDF's -65 deg
    assert "ankle_pitch" in violation.detail
    assert violation.first_time == pytest.approx(cycle.time[np.flatnonzero((ankles < -1.134).any(axis=1))[0]])


def _total_vertical_force(cycle) -> np.ndarray:
    """Sum over links of m (z'' + g) (N), from the planner's joint positions, the URDF's link
    centres of mass and periodic finite differences: an independent total ground reaction."""
    right, left = forward_kinematics(cycle.q, MODEL)
    trunk_pitch = cycle.q[:, 8]
    heights = MODEL.trunk.mass * (cycle.q[:, 7] + MODEL.trunk.com[1] * np.cos(trunk_pitch))
    for points, leg in zip((right, left), MODEL.legs):
        heights = heights + leg.thigh.mass * 0.5 * (points.hip[:, 1] + points.knee[:, 1])
        heights = heights + leg.shank.mass * 0.5 * (points.knee[:, 1] + points.ankle[:, 1])
        along = (points.toe - points.heel) / np.linalg.norm(points.toe - points.heel, axis=1)[:, None]
        down = (points.sole - points.ankle) / np.linalg.norm(points.sole - points.ankle, axis=1)[:, None]
        foot = points.ankle + leg.foot.com[0] * along - leg.foot.com[1] * down
        heights = heights + leg.foot.mass * foot[:, 1]
    dt = cycle.time[1] - cycle.time[0]
    acceleration = (np.roll(heights, -1) - 2 * heights + np.roll(heights, 1)) / dt**2
    return acceleration + MODEL.total_mass * 9.81


def test_gait_needing_pulling_forces_is_refused():
    params, cycle, _ = _planned(PULLING, 1.5 * KMH)
    pulling = _total_vertical_force(cycle) < -50.0  # N: clearly below zero, whatever the rounding
    assert pulling.any()
    metrics = evaluate_gait(params, MODEL, EvaluationSettings())
    contact = metrics.realisability.check(ViolationKind.CONTACT_FORCES)
    assert not contact.passed and "Fz < 0" in contact.detail
    # Every sample that needs a pull is among those flagged, and the first flagged is no later.
    assert contact.first_time <= cycle.time[np.flatnonzero(pulling)[0]] + 1e-12
    assert -contact.headroom >= np.count_nonzero(pulling) / cycle.time.size


def _physical_distribution_exists(cycle, dynamics, n: int) -> bool:
    """linprog feasibility: point forces at the contacting heel and toe edges (a flat sole uses
    both, so its CoP lies between them), each with Fz >= 0 and |Fx| <= mu Fz, that produce the
    total force and moment the motion needs (taken from the reaction wrenches' sums, which every
    split shares: they are the base rows of Eq. 13)."""
    right, left = forward_kinematics(cycle.q[n:n + 1], MODEL)
    points = []
    for side_points, phase in zip((right, left), cycle.phase[n]):
        if phase in (FootPhase.FLAT, FootPhase.HEEL):
            points.append(side_points.heel[0])
        if phase in (FootPhase.FLAT, FootPhase.TOE):
            points.append(side_points.toe[0])
    wrench = dynamics.wrench[n]
    sole = [side.sole[0] for side in (right, left)]
    force = wrench[:, :2].sum(axis=0)
    moment = sum(s[0] * w[1] - s[1] * w[0] - w[2] for s, w in zip(sole, wrench))  # about the origin, -My sense
    a_eq = np.array([[1, 0] * len(points), [0, 1] * len(points),
                     [value for p in points for value in (-p[1], p[0])]], dtype=float)
    b_eq = np.array([force[0], force[1], moment])
    a_ub = []
    for k in range(len(points)):
        for sign in (1.0, -1.0):
            row = np.zeros(2 * len(points))
            row[2 * k], row[2 * k + 1] = sign, -FRICTION
            a_ub.append(row)
    result = linprog(np.zeros(2 * len(points)), A_ub=np.array(a_ub), b_ub=np.zeros(len(a_ub)), A_eq=a_eq,
                     b_eq=b_eq, bounds=[(None, None), (0.0, None)] * len(points), method="highs")
    return result.status == 0


@pytest.mark.slow  # a linprog per checked sample as the reference
def test_contact_feasibility_agrees_with_linprog(paper_optimum, table3):
    for _, cycle, dynamics in (table3, paper_optimum):
        samples = range(0, cycle.time.size, 3)
        lp = np.array([_physical_distribution_exists(cycle, dynamics, n) for n in samples])
        ours = dynamics.feasible[list(samples)]
        assert np.count_nonzero(lp != ours) <= 1  # a sample exactly on a boundary may tip either way
        assert lp.any()
    assert not lp.all()  # the paper optimum's checked samples include infeasible ones (the last loop: Table 3)


def test_checks_on_a_segment_of_arbitrary_length_and_time(table3):
    """The API takes any sampled segment (e.g. a walk's start): here samples 100-199 of Table 3's
    cycle with their own times; the first failure time is the segment's own time."""
    _params, cycle, dynamics = table3
    part = slice(100, 200)
    time = cycle.time[part] + 7.0
    tight = RealisabilityLimits(power_limit=20.0)
    report = check_motion(MODEL, time, cycle.q[part], cycle.qd[part], dynamics.tau[part],
                          dynamics.zmp_kinematic[part], dynamics.support_interval[part], dynamics.feasible[part],
                          dynamics.reason[part], tight)
    power = report.check(ViolationKind.POWER_LIMIT)
    joint_power = np.abs(dynamics.tau[part] * cycle.qd[part, :6])
    assert -power.headroom == pytest.approx(joint_power.max() - 20.0)
    assert power.first_time == time[np.flatnonzero((joint_power > 20.0).any(axis=1))[0]]
    assert check_motion(MODEL, time, cycle.q[part], cycle.qd[part], dynamics.tau[part],
                        dynamics.zmp_kinematic[part], dynamics.support_interval[part], None).realisable is False


def test_knee_ground_and_power_checks_measure_what_they_name(table3):
    params, cycle, _ = table3
    knee = evaluate_gait(params, MODEL, EvaluationSettings(limits=RealisabilityLimits(knee_min_angle=DEG(40))))
    assert _kinds(knee) == [ViolationKind.KNEE_SINGULARITY]
    assert knee.violations[0].amount == pytest.approx(DEG(40) - cycle.q[:, [1, 4]].min())
    dug_params = decode((0.4, 0.15, 0.1, 0.87, 0.9, DEG(10), DEG(10), DEG(15)), KMH, MODEL,
                        GaitParameters(swing_height=0.01))
    dug = evaluate_gait(dug_params, MODEL, EvaluationSettings())
    ground = dug.realisability.check(ViolationKind.FOOT_BELOW_GROUND)
    # The amount is the depth less the 1e-6 m rounding tolerance the check allows.
    assert ground.violation().amount == pytest.approx(-minimum_foot_height(plan_cycle(dug_params, MODEL)) - 1e-6,
                                                      abs=1e-9)


def test_constrained_fitness_ranks_realisable_first_then_by_total_violation():
    params, _, _ = _planned(ANKLE_BEYOND_LIMIT, KMH)
    small = evaluate_gait(params, MODEL, EvaluationSettings()).violations
    big = evaluate_genome(PAPER_MIN_ENERGY_1KMH, KMH, EvaluationSettings()).violations
    assert constrained_fitness(5000.0, ()) == 5000.0 < constrained_fitness(0.0, small)
    assert INFEASIBLE_OFFSET < constrained_fitness(0.0, small) < constrained_fitness(0.0, big) < UNPLANNED_OFFSET
    assert constrained_fitness(0.0, big) == pytest.approx(INFEASIBLE_OFFSET + 1e4 * total_violation(big))
    # Normalised: 1 cm of ZMP, 0.1 rad of joint, 10 % of samples count alike.
    assert total_violation(small) == pytest.approx(small[0].amount / 0.1)


def test_library_and_store_refuse_each_built_gait_with_its_reason(tmp_path):
    """The store keeps each case with its checks; asked for realisable patterns only it refuses
    the three built to fail, and it refuses any claim of realisability a check contradicts."""
    path = tmp_path / "patterns.sqlite3"
    with PatternStore(path, MODEL.fingerprint) as store:
        for index, name in enumerate(CASES):
            pattern = dataclasses.replace(case_pattern(name, MODEL, "min_energy"), speed=0.1 * (index + 1))
            kind = CASES[name][2]
            assert pattern.metrics.realisable == (kind == "")
            if kind:
                assert kind in pattern.metrics.checks_failed
                failed = next(c for c in pattern.metrics.checks if c["kind"] == kind)
                assert EXPECTED_TEXT[name] in failed["detail"] and failed["first_time"] is not None
                forged = dataclasses.replace(pattern, metrics=dataclasses.replace(pattern.metrics, realisable=True))
                with pytest.raises(InvalidPatternError, match="only if it passed every realisability check"):
                    store.put(forged)
            store.put(pattern)
            if kind:
                with pytest.raises(PatternNotFoundError, match="no realisable min_energy pattern"):
                    store.get("min_energy", pattern.speed, realisable_only=True)
            else:
                assert store.get("min_energy", pattern.speed, realisable_only=True).metrics.realisable
        listed = {round(s.speed, 3): s for s in store.list()}
        for index, (_genome, _speed, kind) in enumerate(CASES.values()):
            summary = listed[round(0.1 * (index + 1), 3)]
            assert (kind in summary.checks_failed) if kind else summary.checks_failed == ()
            assert not set(summary.checks_passed) & set(summary.checks_failed)
        assert len(listed[0.1].checks_passed) == 8 and listed[0.1].realisable
        assert store.nearest("min_energy", 0.4, realisable_only=True).speed == 0.1  # skips the other three


def test_foot_heights_from_the_dynamics_equal_the_planners_forward_kinematics():
    """The foot-below-ground check reads the dynamics' foot point heights when it has them:
    they are the planner's forward kinematics of the same q (a second derivation) to rounding,
    so a gait whose feet dig in (swing height 1 cm, foot pitch 15 deg) fails the check with
    the same amount, first time and sample count either way, and so does a gait that passes."""
    dug_params = decode((0.4, 0.15, 0.1, 0.87, 0.9, DEG(10), DEG(10), DEG(15)), KMH, MODEL,
                        GaitParameters(swing_height=0.01))
    for params in (decode(TABLE3_GENOME, KMH, MODEL), dug_params):
        cycle = plan_cycle(params, MODEL)
        dynamics = compute_dynamics(cycle, split="constrained", friction_coefficient=FRICTION)
        right, left = forward_kinematics(cycle.q, MODEL)
        for side, points in enumerate((right, left)):
            for index, name in enumerate(("sole", "heel", "toe")):  # heeltoe_dynamics' CONTACT_POINTS order
                np.testing.assert_allclose(dynamics.foot_point_height[:, side, index], getattr(points, name)[:, 1],
                                           rtol=0, atol=1e-12)
        arguments = (MODEL, cycle.time, cycle.q, cycle.qd, dynamics.tau, dynamics.zmp_kinematic,
                     dynamics.support_interval, dynamics.feasible, dynamics.reason)
        by_kinematics = check_motion(*arguments).check(ViolationKind.FOOT_BELOW_GROUND)
        by_dynamics = check_motion(*arguments, foot_point_height=dynamics.foot_point_height).check(
            ViolationKind.FOOT_BELOW_GROUND)
        assert by_dynamics.passed == by_kinematics.passed
        assert by_dynamics.headroom == pytest.approx(by_kinematics.headroom, rel=0, abs=1e-12)
        assert by_dynamics.first_time == by_kinematics.first_time
        assert by_dynamics.detail.partition("first fails")[2] == by_kinematics.detail.partition("first fails")[2]
    assert not by_dynamics.passed  # the dug gait, last
