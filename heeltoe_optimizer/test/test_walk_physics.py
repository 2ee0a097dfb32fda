"""Complete walks in dynamics and in MuJoCo: rest at both ends, ZMP in the support, and a
physics check that passes the Table 3 gait and fails the negative controls.

Independent truths: the statics of a robot at rest (the ZMP is the CoM's x, computed here
from the URDF's link CoMs by the chain of link pitches; the ground carries m g), the
MuJoCo model's own mass and inertia tables against the URDF text, and the stored
margin of the paper-setting optimum in docs/reproduction/sweep.json.
"""

import dataclasses
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_dynamics.parameters import GRAVITY
from heeltoe_dynamics.physics_replay import PhysicsCheckLimits, mjcf_from_model
from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
from heeltoe_optimizer.objectives import support_margin
from heeltoe_optimizer.realisability import DEFAULT_ZMP_MARGIN
from heeltoe_optimizer.walk_check import (
    BETWEEN_SAMPLES_RATE,
    DEFAULT_SPLIT,
    check_planned_walk,
    check_walk,
    same_walk_at,
    segment_report,
)
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model, parse_robot_model
from heeltoe_planner.walk import WalkSegment, plan_walk
from heeltoe_testing.realisability_cases import DIPS_BETWEEN_SAMPLES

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


def test_the_same_walk_at_a_finer_rate_holds_every_sample_of_the_walk(table3_walk, table3_check):
    """The finer grid holds every sample of the walk, so the smallest margin between samples can
    only be the same or smaller (a minimum over a superset)."""
    walk, _ = table3_walk
    fine = same_walk_at(walk, BETWEEN_SAMPLES_RATE)
    every = round(BETWEEN_SAMPLES_RATE / walk.params.sample_rate)
    assert fine.junctions == walk.junctions and fine.time[-1] == pytest.approx(walk.time[-1], abs=1e-12)
    assert fine.q.shape[0] == every * (walk.q.shape[0] - 1) + 1
    for coarse, finer in ((walk.q, fine.q), (walk.qd, fine.qd), (walk.qdd, fine.qdd)):
        np.testing.assert_allclose(finer[::every], coarse, rtol=0.0, atol=1e-12)
    assert (fine.phase[::every] == walk.phase).all()
    figures = table3_check.segment_metrics()
    for segment in WalkSegment:
        at_samples = figures[segment.name.lower()]
        assert at_samples["between_samples_margin_mm"] == table3_check.between_samples.margin_mm[segment]
        assert at_samples["between_samples_margin_mm"] <= at_samples["stability_margin_mm"] + 1e-9


def test_a_walk_whose_zmp_dips_below_the_margin_between_samples_is_not_realisable():
    """Independent truth: the same cycle scored by the evaluation at 5 kHz, a second sampling
    of the planned motion, has less than the required margin; at 200 Hz it has more."""
    settings = EvaluationSettings()
    at_samples = evaluate_gait(DIPS_BETWEEN_SAMPLES, MODEL, settings)
    dense = evaluate_gait(dataclasses.replace(DIPS_BETWEEN_SAMPLES, sample_rate=5000.0), MODEL, settings)
    required_mm = 1000.0 * DEFAULT_ZMP_MARGIN
    assert at_samples.realisable and at_samples.stability_margin_mm > required_mm + 1.0
    assert dense.stability_margin_mm < required_mm
    walk = plan_walk(DIPS_BETWEEN_SAMPLES, MODEL)
    dynamics = compute_dynamics(walk, split=DEFAULT_SPLIT)
    assert all(segment_report(walk, dynamics, segment).realisable for segment in WalkSegment)
    check = check_walk(DIPS_BETWEEN_SAMPLES, MODEL)
    assert not check.realisable and not check.passed
    assert check.problems[WalkSegment.START] == [] and check.problems[WalkSegment.STOP] == []
    (problem,) = check.problems[WalkSegment.CYCLES]
    assert problem.startswith(f"zmp_margin between samples ({BETWEEN_SAMPLES_RATE:.0f} Hz): ZMP margin 9.")
    stored = check.stored_verdict()
    assert "cycles not realisable (zmp_margin between samples" in stored["reason"]
    # MuJoCo carries this walk; what the store serves by is realisable and carried, not the replay's verdict alone.
    assert check.verdict.passed and stored["replay_passed"] is True and stored["passed"] is False
    between_mm = check.segment_metrics()["cycles"]["between_samples_margin_mm"]
    assert between_mm < required_mm and between_mm == pytest.approx(dense.stability_margin_mm, abs=0.5)


def test_an_optimum_failing_its_physics_check_gives_way_to_the_first_realisable_runner_up_that_passes():
    """The optimiser's choice when its optimum's walk fails (optimizer_node.store_result): the
    hall of fame after the optimum, unrealisable members left out, first passing walk kept."""
    from heeltoe_optimizer.genetic import GAConfig, GAResult, StopReason
    from heeltoe_optimizer.optimum_pattern import runner_up_patterns, walking_pattern
    from heeltoe_optimizer.search_space import STABLE_REFERENCE_GENOME, TABLE3_GENOME, decode, encode
    from heeltoe_optimizer.walk_check import first_passing, verified_pattern
    from heeltoe_testing.realisability_cases import ANKLE_BEYOND_LIMIT

    settings, speed = EvaluationSettings(), DIPS_BETWEEN_SAMPLES.speed
    hall = (encode(DIPS_BETWEEN_SAMPLES, MODEL), ANKLE_BEYOND_LIMIT, TABLE3_GENOME, STABLE_REFERENCE_GENOME)
    result = GAResult(best_individual=hall[0], best_fitness=1.0, hall_of_fame=tuple((g, 1.0 + k) for k, g in
                                                                                   enumerate(hall)),
                      history=(), generations=1, evaluations=4, stop_reason=StopReason.MAX_GENERATIONS)
    optimum = decode(hall[0], speed, MODEL, settings.base)
    optimum_pattern = walking_pattern(optimum, evaluate_gait(optimum, MODEL, settings), MODEL, settings, GAConfig(), 0)
    assert optimum_pattern.metrics.realisable and not verified_pattern(optimum_pattern, MODEL, 3).metrics.physics_passed
    assert not evaluate_gait(decode(ANKLE_BEYOND_LIMIT, speed, MODEL), MODEL, settings).realisable
    candidates = list(runner_up_patterns(result, speed, MODEL, settings, GAConfig(), 0))
    assert [pattern.parameters for pattern in candidates] == [
        dataclasses.asdict(decode(genome, speed, MODEL, settings.base)) for genome in hall[2:]]  # the ankle's left out
    chosen = first_passing(runner_up_patterns(result, speed, MODEL, settings, GAConfig(), 0), MODEL, 3)
    assert chosen is not None
    rank, pattern = chosen
    assert rank == 0 and pattern.parameters == candidates[0].parameters and pattern.metrics.physics_passed
    assert first_passing([optimum_pattern], MODEL, 3) is None


@pytest.mark.slow  # a MuJoCo replay of the paper-setting optimum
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


@pytest.mark.slow  # MuJoCo replays of several walks
def test_main_job_keeps_each_stored_optimums_verdict_start_and_stop(tmp_path):
    """The main job's verification step on a store holding a passing (Table 3, 1 km/h) and a
    failing (the paper-setting 1 km/h min-energy optimum) pattern."""
    from heeltoe_bringup.pattern_checks import verify_stored_patterns
    from heeltoe_bringup.run_report import physics_table
    from heeltoe_bringup.run_settings import RunSettings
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
    rows = verify_stored_patterns(settings)
    with PatternStore(settings.store_path, MODEL.fingerprint) as store:
        good, bad = store.get("max_stability", TABLE3.speed), store.get("min_energy", paper.speed)
    # One summary row per stored pattern, with the verdict's figures and the segments' own metrics.
    by_objective = {row["objective"]: row for row in rows}
    assert len(rows) == 2 and by_objective["max_stability"]["passed"] and not by_objective["min_energy"]["passed"]
    for row, pattern in ((by_objective["max_stability"], good), (by_objective["min_energy"], bad)):
        assert row["drift"] == pattern.metrics.physics["drift"] and row["segments"] == pattern.metrics.segments
    table = physics_table(rows)
    assert sum(line.startswith("| max_stability at 1.00 km/h") and "| passed |" in line for line in table) == 1
    cycles = good.metrics.segments["cycles"]
    margins = f"| {cycles['stability_margin_mm']:.1f} / {cycles['between_samples_margin_mm']:.1f} |"
    assert sum(line.startswith("| max_stability at 1.00 km/h") and margins in line for line in table) == 1
    assert sum(line.startswith("| min_energy at 1.00 km/h") and "FAILED: cycles not realisable (zmp_margin" in line
               for line in table) == 1
    assert good.metrics.physics_passed and good.metrics.physics["reason"] == ""
    assert not bad.metrics.physics_passed and "tipped" in bad.metrics.physics["reason"]
    assert bad.metrics.physics["problems"]["cycles"][0].startswith("zmp_margin")
    for pattern in (good, bad):
        assert {"start.q", "stop.q", "start.tau", "stop.phase"} <= set(pattern.arrays)
        assert np.all(pattern.arrays["start.qd"][0] == 0.0) and np.all(pattern.arrays["stop.qd"][-1] == 0.0)


def test_one_more_cycle_adds_one_cycles_work_and_two_steps_to_the_cycles_segment_only():
    """Segment metrics against the periodic cycle's own energy (Eq. 17 on plan_cycle, through
    evaluate_gait): the start and stop of a walk do not depend on how many cycles lie between
    them, and one more cycle adds exactly one cycle's work and 2 D_c of travel."""
    from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
    from heeltoe_optimizer.walk_check import segment_metrics
    from heeltoe_planner.walk import WalkParameters

    figures = []
    for cycles in (1, 2):
        walk = plan_walk(TABLE3, MODEL, WalkParameters(cycles=cycles))
        figures.append(segment_metrics(walk, compute_dynamics(walk, split=DEFAULT_SPLIT)))
    one, two = figures
    for segment in ("start", "stop"):
        for name in ("duration_s", "travel_m", "energy_J", "stability_margin_mm"):
            assert two[segment][name] == pytest.approx(one[segment][name], rel=1e-9, abs=1e-9), (segment, name)
    cycle = evaluate_gait(TABLE3, MODEL, EvaluationSettings(split=DEFAULT_SPLIT))
    distance = 2.0 * TABLE3.step_length
    assert two["cycles"]["travel_m"] - one["cycles"]["travel_m"] == pytest.approx(distance, abs=1e-9)
    # The walk samples the cycle on a grid shifted by a fraction of a sample: the rectangle
    # rule's results differ by O(dt) at the support changes (0.17 % for Table 3), under 0.5 %.
    added_work = two["cycles"]["energy_J"] - one["cycles"]["energy_J"]
    assert added_work == pytest.approx(cycle.energy_per_metre * distance, rel=0.005)
    assert one["cycles"]["energy_per_metre"] is not None and one["start"]["duration_s"] > 0.0


def test_start_and_stop_metrics_hold_the_margin_and_the_walks_own_torques(table3_walk):
    from heeltoe_optimizer.walk_check import segment_metrics

    walk, dynamics = table3_walk
    figures = segment_metrics(walk, dynamics)
    dt = 1.0 / TABLE3.sample_rate
    assert sum(f["duration_s"] for f in figures.values()) == pytest.approx(walk.time[-1] + dt, abs=1e-9)
    for segment in (WalkSegment.START, WalkSegment.STOP):
        part, name = walk.part(segment), segment.name.lower()
        assert figures[name]["stability_margin_mm"] >= 1000.0 * DEFAULT_ZMP_MARGIN
        assert figures[name]["stability_margin_mm"] == pytest.approx(
            1000.0 * support_margin(dynamics.zmp_kinematic[part], dynamics.support_interval[part]).min())
        assert list(figures[name]["peak_torque"]) == list(MODEL_JOINTS)
        assert max(figures[name]["peak_torque"].values()) == pytest.approx(np.abs(dynamics.tau[part]).max())
        # The hip moves forward in a weight shift, by less than a step.
        assert 0.0 < figures[name]["travel_m"] < TABLE3.step_length


MODEL_JOINTS = ("right_hip_pitch", "right_knee_pitch", "right_ankle_pitch",
                "left_hip_pitch", "left_knee_pitch", "left_ankle_pitch")


def test_verified_pattern_keeps_verdict_segments_start_and_stop_through_the_store(table3_check, tmp_path,
                                                                                   capsys):
    import dataclasses

    from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
    from heeltoe_optimizer.genetic import GAConfig
    from heeltoe_optimizer.optimum_pattern import walking_pattern
    from heeltoe_optimizer.walk_check import verified_pattern
    from heeltoe_patterns.pattern_store import PatternStore

    settings = EvaluationSettings(split=DEFAULT_SPLIT)
    pattern = walking_pattern(TABLE3, evaluate_gait(TABLE3, MODEL, settings), MODEL, settings, GAConfig(), seed=0)
    verified = verified_pattern(pattern, MODEL, cycles=3)  # table3_check's walk: WalkParameters() has 3 cycles
    assert verified.metrics.physics == table3_check.stored_verdict()
    for name, array in table3_check.segment_arrays().items():
        assert verified.arrays[name].tobytes() == array.tobytes(), name
    # A walk that cannot be planned (no instant with both feet flat: T_dm2 < T_dm1) is stored as failed.
    broken = dataclasses.replace(verified, parameters={**pattern.parameters, "toe_roll_start_ratio": 0.2})
    refused = verified_pattern(broken, MODEL, cycles=3)
    assert not refused.metrics.physics_passed and refused.metrics.segments is None
    assert set(refused.arrays) == set(pattern.arrays)  # the earlier check's start and stop are gone
    assert refused.metrics.physics_reason.startswith("no complete walk: ") and "toe_roll_start_ratio" in \
        refused.metrics.physics_reason
    with PatternStore(tmp_path / "store.sqlite", MODEL.fingerprint) as store:
        stored = store.get_by_id(store.put(verified))
        (summary,) = store.list()
    assert stored.metrics.segments == verified.metrics.segments and stored.metrics.physics_passed
    assert summary.physics_checked and summary.physics_passed and summary.physics_reason == ""
    assert summary.segments["start"]["energy_J"] == verified.metrics.segments["start"]["energy_J"]
    # pattern_io list shows the verdict and the start's and stop's own figures.
    from heeltoe_patterns.pattern_io import main

    with PatternStore(tmp_path / "store.sqlite", MODEL.fingerprint) as store:
        store.put(refused)  # same key: replaces the verified one
    assert main(["list", "--store", str(tmp_path / "store.sqlite")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[-1] == "physics" and lines[1].split()[-1] == "FAILED"
    assert lines[2].strip().startswith("physics: no complete walk:")
    with PatternStore(tmp_path / "store.sqlite", MODEL.fingerprint) as store:
        store.put(verified)
    assert main(["list", "--store", str(tmp_path / "store.sqlite")]) == 0
    lines = capsys.readouterr().out.splitlines()
    start = verified.metrics.segments["start"]
    assert lines[1].split()[-1] == "passed"
    assert lines[2].strip() == (f"start: {start['duration_s']:.2f} s, travel {1000 * start['travel_m']:.0f} mm, "
                                f"energy {start['energy_J']:.1f} J ({start['energy_per_metre']:.1f} J/m), ZMP margin "
                                f"{start['stability_margin_mm']:.1f} mm, peak torque "
                                f"{max(start['peak_torque'].values()):.1f} N m ("
                                f"{max(start['peak_torque'], key=start['peak_torque'].get)})")
    assert lines[3].strip().startswith("stop: ")


def test_a_start_too_short_for_its_hip_travel_is_refused_naming_the_start():
    """A weight shift of 0.2 s instead of the default 2 d / v (0.63 s for Table 3) needs a hip
    acceleration no support can carry: the start's own check refuses it (the cycles and the
    stop stay realisable), and the stored verdict names the start first."""
    from heeltoe_optimizer.walk_check import check_walk
    from heeltoe_planner.walk import WalkParameters

    check = check_walk(TABLE3, MODEL, WalkParameters(start_duration=0.2))
    assert check.problems[WalkSegment.CYCLES] == [] and check.problems[WalkSegment.STOP] == []
    assert check.problems[WalkSegment.START][0].startswith("zmp_margin")
    verdict = check.stored_verdict()
    assert not verdict["passed"] and verdict["reason"].startswith("start not realisable (zmp_margin")


REALISABLE_SWEEP = SWEEP.parent / "realisable" / "sweep.json"


@pytest.mark.parametrize("objective, speed_kmh", [("max_stability", 0.75), ("min_energy", 1.0)])
def test_realisable_optima_pass_at_the_default_gains(objective, speed_kmh):
    """The lower side of ReplayGains' window: realisable optima of the realisable sweep whose
    tracking errors grew over the cycles to a failed check at kp 400 (CoP-ZMP RMS 139 and 69 mm)."""
    run = next(r for r in json.loads(REALISABLE_SWEEP.read_text())["runs"]
               if r["objective"] == objective and r["speed_kmh"] == speed_kmh)
    walk = plan_walk(GaitParameters(**run["parameters"]), MODEL)
    check = check_planned_walk(walk, compute_dynamics(walk, split=DEFAULT_SPLIT))
    assert check.realisable, check.problems
    assert check.verdict.passed, check.verdict.reason
