"""Complete walks in dynamics and in MuJoCo: rest at both ends, ZMP in the support, and a
physics check that passes the Table 3 gait and fails the negative controls.

Independent truths: the statics of a robot at rest (the ZMP is the CoM's x, computed here
from the URDF's link CoMs by the chain of link pitches; the ground carries m g), the
MuJoCo model's own mass and inertia tables against the URDF text, and the stored
margin of the paper-setting optimum in docs/reproduction/sweep.json.
"""

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_dynamics.parameters import GRAVITY
from heeltoe_dynamics.physics_replay import PhysicsCheckLimits, mjcf_from_model
from heeltoe_optimizer.objectives import support_margin
from heeltoe_optimizer.realisability import DEFAULT_ZMP_MARGIN
from heeltoe_optimizer.walk_check import DEFAULT_SPLIT, check_planned_walk
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model, parse_robot_model
from heeltoe_planner.walk import WalkSegment, plan_walk

MODEL = load_robot_model()
TABLE3 = GaitParameters.table3(MODEL)
SWEEP = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "sweep.json"


@pytest.fixture(scope="module")
def table3_walk():
    walk = plan_walk(TABLE3, MODEL)
    return walk, compute_dynamics(walk, split=DEFAULT_SPLIT)


@pytest.fixture(scope="module")
def table3_check(table3_walk):
    return check_planned_walk(*table3_walk)


def rotate(pitch, point):
    """REP 103 rotation about +y of a link-frame (x, z) point (docs/conventions.md)."""
    x, z = point
    return np.array([x * math.cos(pitch) + z * math.sin(pitch), -x * math.sin(pitch) + z * math.cos(pitch)])


def centre_of_mass_x(q):
    """World CoM x of the robot at q (Eq. 8 order), by the chain of absolute link pitches."""
    hip = np.array(q[6:8])
    trunk_pitch = q[8]
    weighted = MODEL.trunk.mass * (hip + rotate(trunk_pitch, MODEL.trunk.com))
    for side, leg in enumerate(MODEL.legs):
        hip_angle, knee_angle, ankle_angle = q[3 * side:3 * side + 3]
        joint = hip + rotate(trunk_pitch, leg.hip)
        pitch = trunk_pitch + hip_angle
        for link, child, turn in ((leg.thigh, leg.knee, knee_angle), (leg.shank, leg.ankle, ankle_angle), (leg.foot, None, 0.0)):
            weighted = weighted + link.mass * (joint + rotate(pitch, link.com))
            if child is not None:
                joint = joint + rotate(pitch, child)
                pitch = pitch + turn
    return weighted[0] / MODEL.total_mass


def test_at_rest_the_zmp_is_the_centre_of_mass_and_the_ground_carries_the_weight(table3_walk):
    walk, dynamics = table3_walk
    for sample in (0, -1):
        assert dynamics.zmp_kinematic[sample] == pytest.approx(centre_of_mass_x(walk.q[sample]), abs=1e-9)
        assert dynamics.wrench[sample, :, 1].sum() == pytest.approx(MODEL.total_mass * GRAVITY, rel=1e-9)
        assert np.abs(dynamics.wrench[sample, :, 0].sum()) < 1e-9


def test_zmp_stays_inside_the_support_with_the_margin_through_start_and_stop(table3_walk):
    walk, dynamics = table3_walk
    margin = support_margin(dynamics.zmp_kinematic, dynamics.support_interval)
    for segment in (WalkSegment.START, WalkSegment.STOP):
        part = walk.part(segment)
        assert margin[part].min() >= DEFAULT_ZMP_MARGIN, (segment, margin[part].min())
        assert dynamics.feasible[part].all()


def test_mujoco_model_is_generated_from_the_urdf():
    physics = mujoco.MjModel.from_xml_string(mjcf_from_model(MODEL))
    assert physics.nq == 9 and physics.nu == 6
    assert sum(physics.body_mass) == pytest.approx(MODEL.total_mass, abs=1e-12)
    trunk = mujoco.mj_name2id(physics, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    np.testing.assert_allclose(physics.body_ipos[trunk], [0.0, 0.0, 0.315])
    np.testing.assert_allclose(physics.body_inertia[trunk], [0.251] * 3)
    # Another URDF, another MuJoCo model: the numbers come from the URDF, not from this module.
    heavier = parse_robot_model(MODEL.urdf_text.replace('<mass value="20.15"/>', '<mass value="25.0"/>'))
    physics = mujoco.MjModel.from_xml_string(mjcf_from_model(heavier))
    assert physics.body_mass[trunk] == 25.0


def test_table3_walk_passes_the_physics_check(table3_check):
    verdict = table3_check.verdict
    assert table3_check.realisable, table3_check.problems
    assert verdict.passed, verdict.reason
    assert not verdict.fell
    limits = PhysicsCheckLimits()
    assert abs(verdict.drift) <= limits.max_drift
    assert verdict.max_trunk_pitch <= limits.max_trunk_pitch
    assert max(verdict.max_foot_tipping) <= limits.max_foot_tipping
    assert verdict.cop_zmp_rms <= limits.max_cop_zmp_rms
    assert verdict.simulated_time == pytest.approx(table3_check.walk.time[-1])


def test_measured_cop_follows_the_planned_zmp_in_the_first_weight_shift(table3_check):
    """While the replay still tracks the plan closely (the start begins in the planned
    state), the filtered CoP of MuJoCo's contact forces is the planned ZMP: a check of the
    force plate, two independent computations of one point.  Later on the replay's own
    tracking errors (~1 cm of drift) move it, which the verdict's RMS measures."""
    replay = table3_check.replay
    walk = table3_check.walk
    for segment in (WalkSegment.START,):
        part = walk.part(segment)
        inner = slice(part.start + 10, part.stop - 10)  # away from the filter's edges and the junctions
        np.testing.assert_allclose(replay.cop[inner], table3_check.dynamics.zmp_kinematic[inner], atol=0.01)
        np.testing.assert_allclose(replay.vertical_force[inner], MODEL.total_mass * GRAVITY, rtol=0.05)


def test_without_feedforward_the_same_gains_cannot_carry_the_walk(table3_walk):
    check = check_planned_walk(*table3_walk, feedforward=False)
    assert not check.verdict.passed
    assert check.verdict.fell, check.verdict.reason
    assert "fell at" in check.verdict.reason


def test_paper_setting_min_energy_optimum_fails_with_its_zmp_reason():
    runs = json.loads(SWEEP.read_text())["runs"]
    run = next(r for r in runs if r["objective"] == "min_energy" and r["speed_kmh"] == 1.0)
    assert run["metrics"]["stability_margin_mm"] < -100.0  # its ZMP leaves the support by > 10 cm
    walk = plan_walk(GaitParameters(**run["parameters"]), MODEL)
    check = check_planned_walk(walk, compute_dynamics(walk, split=DEFAULT_SPLIT))
    assert any(problem.startswith("zmp_margin") for problem in check.problems[WalkSegment.CYCLES])
    verdict = check.verdict
    assert not verdict.passed
    assert "tipped" in verdict.reason and max(verdict.max_foot_tipping) > PhysicsCheckLimits().max_foot_tipping
    assert verdict.cop_zmp_rms > PhysicsCheckLimits().max_cop_zmp_rms


def test_the_verdict_start_and_stop_round_trip_through_the_store_bit_exact(table3_check, tmp_path):
    import dataclasses

    from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
    from heeltoe_optimizer.genetic import GAConfig
    from heeltoe_optimizer.optimum_pattern import walking_pattern
    from heeltoe_patterns.pattern_store import PatternStore

    settings = EvaluationSettings(split=DEFAULT_SPLIT)
    pattern = walking_pattern(TABLE3, evaluate_gait(TABLE3, MODEL, settings), MODEL, settings, GAConfig(), seed=0)
    arrays = table3_check.segment_arrays()
    assert arrays["start.time"][0] == 0.0 and arrays["stop.time"][-1] == table3_check.walk.time[-1]
    pattern = dataclasses.replace(pattern, arrays={**pattern.arrays, **arrays},
                                  metrics=dataclasses.replace(pattern.metrics, physics=table3_check.stored_verdict()))
    with PatternStore(tmp_path / "store.sqlite", MODEL.fingerprint) as store:
        stored = store.get_by_id(store.put(pattern))
        assert store.integrity_problems() == []
    for name, array in arrays.items():
        assert stored.arrays[name].dtype == array.dtype and stored.arrays[name].tobytes() == array.tobytes(), name
    assert stored.metrics.physics_passed and stored.metrics.physics == table3_check.stored_verdict()
    # A pattern stored before the physics check existed reads back unverified.
    legacy = dataclasses.replace(pattern.metrics, physics=None)
    assert "physics" not in legacy.to_dict() and not legacy.physics_passed


def test_main_job_keeps_each_stored_optimums_verdict_start_and_stop(tmp_path):
    """The main job's verification step on a store holding a passing (Table 3, 1 km/h) and a
    failing (the paper-setting 1 km/h min-energy optimum) pattern."""
    from heeltoe_bringup.main_job import RunSettings, verify_stored_patterns
    from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
    from heeltoe_optimizer.genetic import GAConfig
    from heeltoe_optimizer.optimum_pattern import walking_pattern
    from heeltoe_patterns.pattern_store import PatternStore

    runs = json.loads(SWEEP.read_text())["runs"]
    paper = GaitParameters(**next(r for r in runs if r["objective"] == "min_energy" and r["speed_kmh"] == 1.0)[
        "parameters"])
    settings = RunSettings(output=tmp_path, speeds=(TABLE3.speed,))
    with PatternStore(settings.store_path, MODEL.fingerprint) as store:
        for objective, params in (("max_stability", TABLE3), ("min_energy", paper)):
            evaluation = EvaluationSettings(objective=objective, split=DEFAULT_SPLIT)
            store.put(walking_pattern(params, evaluate_gait(params, MODEL, evaluation), MODEL, evaluation,
                                      GAConfig(), seed=0))
    verify_stored_patterns(settings)
    with PatternStore(settings.store_path, MODEL.fingerprint) as store:
        good, bad = store.get("max_stability", TABLE3.speed), store.get("min_energy", paper.speed)
    assert good.metrics.physics_passed and good.metrics.physics["reason"] == ""
    assert not bad.metrics.physics_passed and "tipped" in bad.metrics.physics["reason"]
    assert bad.metrics.physics["problems"]["cycles"][0].startswith("zmp_margin")
    for pattern in (good, bad):
        assert {"start.q", "stop.q", "start.tau", "stop.phase"} <= set(pattern.arrays)
        assert np.all(pattern.arrays["start.qd"][0] == 0.0) and np.all(pattern.arrays["stop.qd"][-1] == 0.0)
