"""The optimiser node over real DDS: the action with feedback and cancel, and the service loop."""

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from action_msgs.msg import GoalStatus

from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.srv import EvaluateGaits
from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
from heeltoe_optimizer.pareto import ReferencePoint, hypervolume_2d
from heeltoe_optimizer.ros.service_client import ServiceCallError
from heeltoe_patterns.pattern_store import PatternMetrics, PatternStore
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters, variant
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.ros.messages import parameters_from_message, parameters_to_message
from heeltoe_ros.qos import ACTION_FEEDBACK_QOS

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from heeltoe_testing.realisability_cases import CASES, EXPECTED_TEXT, case_parameters

PLANNER = ("heeltoe_planner", "planner_node", ["/plan_gaits"])
DYNAMICS = ("heeltoe_dynamics", "dynamics_node", ["/compute_dynamics"])


def start_suite(shared_node, start_optimiser, folder: Path, evaluation: str, **parameters):
    """Planner, dynamics and optimiser nodes, the optimiser started by ``start_optimiser``
    (start_node or shared_node) in the given evaluation mode with its outputs in ``folder``.
    Planner and dynamics are shared by the module's tests: the optimiser only asks them for
    plans and dynamics, which change nothing in them."""
    shared_node(*PLANNER[:2], services=PLANNER[2], parameters={"publish_default_plan": False})
    shared_node(*DYNAMICS[:2], services=DYNAMICS[2])
    # feedback_subscribers 1: a goal waits until the optimiser has discovered the test's
    # action client, whose feedback would otherwise be lost to endpoint matching.
    return start_optimiser("heeltoe_optimizer", "optimizer_node", services=["/evaluate_gaits"],
                           parameters={"evaluation": evaluation, "results_file": str(folder / "results.jsonl"),
                                       "checkpoint_dir": str(folder / "checkpoints"), "service_timeout": 20.0,
                                       "pattern_store": str(folder / "patterns.sqlite"),
                                       "in_process_workers": 1, "feedback_subscribers": 1,
                                       "feedback_subscriber_wait": 20.0, **parameters})


@pytest.fixture
def suite(shared_node, start_node, tmp_path):
    """``suite(evaluation, **parameters)``: an optimiser of the test's own, outputs in tmp_path."""
    return lambda evaluation="service_loop", **parameters: start_suite(shared_node, start_node, tmp_path,
                                                                       evaluation, **parameters)


@pytest.fixture
def shared_suite(shared_node, tmp_path_factory):
    """``shared_suite(evaluation)``: an optimiser shared by tests that only evaluate gaits or send
    goals refused before they run (so nothing is written to its outputs)."""
    folder = tmp_path_factory.getbasetemp() / "shared_optimiser_suite"
    folder.mkdir(exist_ok=True)
    return lambda evaluation="service_loop": start_suite(shared_node, shared_node, folder, evaluation)


def run_goal(optimisation_goals, spin_until, goal, cancel_after_feedback=False, timeout=120.0):
    """(result response, feedback messages) of one goal, cancelled after its first feedback if asked."""
    goals = optimisation_goals()
    feedback = []
    handle = goals.send(goal, lambda message: feedback.append(message.feedback))
    if cancel_after_feedback:
        assert spin_until(lambda: feedback, timeout), "no feedback to cancel after"
        handle.cancel_goal_async()
    return goals.result(handle, timeout), feedback


def test_service_loop_and_in_process_evaluation_agree(shared_suite, call_service):
    shared_suite("service_loop")
    model = load_robot_model()
    gaits = [GaitParameters(), GaitParameters(speed=1.5 / 3.6, q_fb=math.radians(14), q_ff=math.radians(6)),
             variant(GaitParameters(), "no-heel-off"),  # unreachable: an inverse-kinematics penalty
             GaitParameters(speed=-1.0)]  # invalid
    for split in ("pseudoinverse", "constrained"):
        response = call_service(EvaluateGaits, "/evaluate_gaits",
                                EvaluateGaits.Request(parameters=[parameters_to_message(g) for g in gaits],
                                                      double_support_split=split), timeout=60)
        assert response.success, response.message
        settings = EvaluationSettings(split=split)
        for gait, received in zip(gaits, response.metrics):
            expected = evaluate_gait(gait, model, settings)
            # The planner node plans with numpy, the in-process evaluation with the compiled planner
            # (heeltoe_dynamics.compiled_planning): the same maths, but numpy's vectorised arctan2 and
            # the C library's (numba's) differ by up to one ulp, so joint angles differ by <= 4.4e-16 rad
            # (test_compiled_planning).  Verdicts and reasons stay exact; figures agree to 1e-12.
            for name in ("energy_per_metre", "energy_per_metre_absolute", "net_work_per_metre"):
                np.testing.assert_allclose(getattr(received, name), getattr(expected, name), rtol=1e-12, atol=1e-12,
                                           err_msg=name)
            np.testing.assert_allclose(received.stability_margin * 1000.0, expected.stability_margin_mm,
                                       rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(received.peak_torque, expected.peak_torque, rtol=1e-12, atol=1e-12)
            assert received.feasible == expected.feasible
            assert list(received.infeasibility_reasons) == expected.reasons
    assert not response.metrics[2].feasible and "leg" in response.metrics[2].infeasibility_reasons[0]
    assert "speed" in response.metrics[3].infeasibility_reasons[0]


def test_evaluate_gaits_gives_each_unrealisable_gait_its_specific_reason(shared_suite, call_service):
    """Over DDS through the service loop (node defaults: constrained split, realisable
    constraints), against in-process evaluation of the same gaits."""
    shared_suite("service_loop")
    model = load_robot_model()
    names = list(CASES)
    gaits = [case_parameters(name, model) for name in names]
    response = call_service(EvaluateGaits, "/evaluate_gaits",
                            EvaluateGaits.Request(parameters=[parameters_to_message(g) for g in gaits]), timeout=60)
    assert response.success, response.message
    for name, gait, received in zip(names, gaits, response.metrics):
        kind = CASES[name][2]
        expected = evaluate_gait(gait, model, EvaluationSettings())
        assert received.realisable == expected.realisable == (kind == "")
        assert received.constraints == "realisable" and received.double_support_split == "constrained"
        assert list(received.infeasibility_reasons) == expected.reasons
        assert list(received.checks_passed) == [str(c.kind) for c in expected.realisability.checks if c.passed]
        if kind:
            reason = next(r for r in received.realisability_reasons if r.startswith(kind))
            assert EXPECTED_TEXT[name] in reason and "first fails at t=" in reason
            assert not received.feasible


@pytest.mark.parametrize("evaluation", ["service_loop", "in_process"])
def test_action_reports_every_generation_and_the_same_seed_repeats(suite, optimisation_goals, spin_until, evaluation,
                                                                    tmp_path):
    suite(evaluation)
    goal = OptimizeGait.Goal(speed=1 / 3.6, objective="min_energy", population_size=8, max_generations=3,
                             crossover_probability=-1.0, mutation_probability=-1.0, seed=11)
    result, feedback = run_goal(optimisation_goals, spin_until, goal)
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert [f.generation for f in feedback] == list(range(0, result.result.generations + 1))  # 0: initial population
    best = result.result.best
    assert best.metrics.feasible and best.objective == "min_energy"
    assert len(best.joint_trajectory.points) > 0
    assert feedback[-1].best_fitness == pytest.approx(best.metrics.energy_per_metre, rel=1e-12)
    assert all(f.evaluations_per_second > 0 for f in feedback)
    again, again_feedback = run_goal(optimisation_goals, spin_until, goal)  # resumes the finished checkpoint
    assert again.result.best.parameters == best.parameters
    # No generation runs again, yet the client hears of the final one, once.
    assert [f.generation for f in again_feedback] == [result.result.generations]
    assert again_feedback[0].best_fitness == feedback[-1].best_fitness
    assert again_feedback[0].best_parameters == feedback[-1].best_parameters
    with PatternStore(tmp_path / "patterns.sqlite", load_robot_model().fingerprint) as store:
        stored = store.get("min_energy", goal.speed)
    assert "stored as pattern" in result.result.message
    assert stored.metrics.energy_per_metre == best.metrics.energy_per_metre
    replanned = plan_cycle(parameters_from_message(best.parameters), load_robot_model())
    np.testing.assert_array_equal(stored.arrays["q"], replanned.q)
    assert stored.provenance.seed == 11 and stored.provenance.double_support_split == "constrained"
    # Seeded with the reference gaits, the first generation already holds a realisable gait.
    assert best.metrics.realisable and result.result.first_realisable_generation == 0
    assert stored.metrics.realisable and "zmp_margin" in stored.metrics.checks_passed
    # Checked in MuJoCo before it was stored (physics_check: all, the default): verdict, start and stop.
    assert "passed the physics check of its complete walk" in result.result.message
    assert stored.metrics.physics_passed and set(stored.metrics.segments) == {"start", "cycles", "stop"}
    assert np.all(stored.arrays["start.qd"][0] == 0.0) and np.all(stored.arrays["stop.qd"][-1] == 0.0)
    # Each run's results line holds the metrics record the store keeps (the physics check aside).
    lines = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert len(lines) == 2 and lines[0]["objective"] == "min_energy"
    assert all(PatternMetrics.from_dict(line) == dataclasses.replace(stored.metrics, physics=None, segments=None)
               for line in lines)


def test_a_goal_waits_for_the_feedback_subscribers_it_was_told_of(suite, ros_node, optimisation_goals,
                                                                   spin_until):
    """With feedback_subscribers = 2 the goal is held until a second subscriber (a stand-in
    for a recorder) exists, which then receives every generation from the first."""
    suite("in_process", feedback_subscribers=2, feedback_subscriber_wait=60.0)
    late: list = []
    goal = OptimizeGait.Goal(speed=1 / 3.6, objective="min_energy", population_size=6, max_generations=2,
                             crossover_probability=-1.0, mutation_probability=-1.0, seed=3)
    goals = optimisation_goals()
    handle = goals.send(goal)
    with pytest.raises(ServiceCallError, match="no result"):  # held: it has only one feedback subscriber
        goals.result(handle, 1.0)
    subscription = ros_node.create_subscription(OptimizeGait.Impl.FeedbackMessage,
                                                "/optimize_gait/_action/feedback", late.append, ACTION_FEEDBACK_QOS)
    result = goals.result(handle, 60.0)
    generations = result.result.generations
    spin_until(lambda: len(late) == generations + 1, 5)
    ros_node.destroy_subscription(subscription)
    assert [m.feedback.generation for m in late] == list(range(generations + 1))


def test_cancel_stops_after_a_generation(suite, optimisation_goals, spin_until):
    suite("in_process")
    goal = OptimizeGait.Goal(speed=1 / 3.6, objective="max_stability", population_size=8, max_generations=40,
                             crossover_probability=-1.0, mutation_probability=-1.0, seed=3)
    result, _feedback = run_goal(optimisation_goals, spin_until, goal, cancel_after_feedback=True)
    assert result.status == GoalStatus.STATUS_CANCELED
    assert "cancelled" in result.result.message
    assert 1 <= result.result.generations < 40


@pytest.mark.parametrize("change, reason", [
    ({"speed": 0.0}, "speed"), ({"objective": "fastest"}, "objective"), ({"population_size": 7}, "population_size"),
    ({"crossover_probability": 1.5}, "crossover_probability"), ({"double_support_split": "magic"}, "split")])
def test_bad_goals_are_refused_with_a_reason(shared_suite, optimisation_goals, spin_until, change, reason):
    node = shared_suite("in_process")
    goal = OptimizeGait.Goal(speed=0.3, objective="min_energy", population_size=8, max_generations=1,
                             crossover_probability=-1.0, mutation_probability=-1.0)
    for name, value in change.items():
        setattr(goal, name, value)
    result, _ = run_goal(optimisation_goals, spin_until, goal, timeout=20)
    assert result.status == GoalStatus.STATUS_ABORTED
    assert reason in result.result.message
    assert node.process.poll() is None


@pytest.mark.slow  # two optimisations through the goal client
def test_the_goal_client_optimises_each_speed_and_exits_0(suite, tmp_path):
    """heeltoe_optimise (what the launch file's speeds_kmh starts) against the running suite."""
    import subprocess

    from heeltoe_ros.node_processes import installed_executable

    suite("in_process")
    command = [str(installed_executable("heeltoe_bringup", "heeltoe_optimise")), "--speeds-kmh", "0.9 1.1",
               "--objectives", "min_energy", "--population", "4", "--generations", "1"]
    finished = subprocess.run(command, capture_output=True, text=True, timeout=240)
    assert finished.returncode == 0, finished.stdout + finished.stderr
    done = [line for line in finished.stdout.splitlines() if ": done after" in line]
    assert len(done) == 2 and "0.90 km/h" in done[0] and "1.10 km/h" in done[1], finished.stdout
    bad = subprocess.run([*command[:2], "-1"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "speeds must be positive" in bad.stderr


@pytest.mark.parametrize("evaluation", ["service_loop", "in_process"])
def test_pareto_goal_reports_hypervolume_and_front_size_per_generation(suite, optimisation_goals, spin_until,
                                                                       evaluation, tmp_path):
    physics_check = "all" if evaluation == "in_process" else "optima"  # both policies, each run once
    suite(evaluation, physics_check=physics_check)
    goal = OptimizeGait.Goal(speed=1 / 3.6, objective="pareto", population_size=4, max_generations=2,
                             crossover_probability=-1.0, mutation_probability=-1.0, seed=2)
    result, feedback = run_goal(optimisation_goals, spin_until, goal)
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    front = result.result.front
    assert [f.generation for f in feedback] == list(range(result.result.generations + 1))
    assert front and feedback[-1].front_size == len(front)
    points = [(p.metrics.energy_per_metre, 1000.0 * p.metrics.stability_margin) for p in front]
    assert all(p.metrics.feasible and p.metrics.realisable for p in front)  # the node's default: realisable
    assert [e for e, _ in points] == sorted(e for e, _ in points)
    reference = ReferencePoint(result.result.reference_energy, 1000.0 * result.result.reference_margin)
    assert feedback[-1].hypervolume == pytest.approx(hypervolume_2d(points, reference) / 1000.0, rel=1e-9)
    assert result.result.hypervolume == feedback[-1].hypervolume
    line = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[-1])
    assert line["objective"] == "pareto"
    assert [h / 1000.0 for h in line["hypervolume_per_generation"]] == pytest.approx([f.hypervolume for f in feedback])
    assert "stored as front" in result.result.message
    with PatternStore(tmp_path / "patterns.sqlite", load_robot_model().fingerprint) as store:
        (stored,) = store.fronts()
        members = store.front_members(stored.id)
    assert stored.member_count == len(front) and stored.seed == 2
    if physics_check == "all":
        assert all(m.physics_checked for m in members) and f"of {len(members)} passed the physics check" in \
            result.result.message
    else:
        assert not any(m.physics_checked for m in members) and "members not physics-checked" in result.result.message
    assert [m.energy_per_metre for m in members] == [e for e, _ in points]


def test_an_optimum_whose_walk_fails_is_stored_as_the_first_runner_up_whose_walk_passes(ros_node, tmp_path):
    """store_result of an optimum whose cycle is realisable at its samples but whose walk dips
    below the ZMP margin between them (realisability_cases.DIPS_BETWEEN_SAMPLES), its hall of
    fame holding an unrealisable gait and then Table 3's: Table 3's is stored, and said so; under
    the paper's constraints the optimum itself is stored, failed verdict and all."""
    from rclpy.parameter import Parameter

    from heeltoe_optimizer.genetic import GAConfig, GAResult, StopReason
    from heeltoe_optimizer.optimisation import GaitOptimum
    from heeltoe_optimizer.ros.optimizer_node import OptimizerNode
    from heeltoe_optimizer.search_space import TABLE3_GENOME, decode, encode
    from heeltoe_testing.realisability_cases import ANKLE_BEYOND_LIMIT, DIPS_BETWEEN_SAMPLES

    store = tmp_path / "patterns.sqlite"
    node = OptimizerNode("runner_up_optimizer", parameter_overrides=[Parameter("pattern_store", value=str(store))])
    try:
        settings, speed = EvaluationSettings(), DIPS_BETWEEN_SAMPLES.speed
        hall = (encode(DIPS_BETWEEN_SAMPLES, node.model), ANKLE_BEYOND_LIMIT, TABLE3_GENOME)
        result = GAResult(best_individual=hall[0], best_fitness=1.0, hall_of_fame=tuple((g, 1.0) for g in hall),
                          history=(), generations=1, evaluations=3, stop_reason=StopReason.MAX_GENERATIONS)
        best = decode(hall[0], speed, node.model, settings.base)
        optimum = GaitOptimum(result, best, evaluate_gait(best, node.model, settings), 0)
        goal = OptimizeGait.Goal(speed=speed, objective="min_energy", seed=0)
        stored, message = node.store_result(goal, optimum, settings, GAConfig())
        paper = EvaluationSettings(objective="max_stability", constraints="paper")
        paper_goal = OptimizeGait.Goal(speed=speed, objective="max_stability", seed=0)
        paper_stored, paper_message = node.store_result(
            paper_goal, GaitOptimum(result, best, evaluate_gait(best, node.model, paper), None), paper, GAConfig())
    finally:
        node.destroy_node()
    assert paper_stored and "runner-up" not in paper_message and "FAILED the physics check" in paper_message
    assert stored, message
    assert "the GA's optimum failed the physics check" in message and "zmp_margin between samples" in message
    assert "runner-up 1 of the hall of fame" in message and message.endswith("which passed the physics check of "
                                                                             "its complete walk)")
    with PatternStore(store, load_robot_model().fingerprint, create=False) as patterns:
        kept = patterns.get("min_energy", speed)
    assert kept.parameters == dataclasses.asdict(decode(TABLE3_GENOME, speed, load_robot_model(), settings.base))
    assert kept.metrics.physics_passed and kept.metrics.realisable
    with PatternStore(store, load_robot_model().fingerprint, create=False) as patterns:
        as_it_is = patterns.get("max_stability", speed)
    assert as_it_is.parameters == dataclasses.asdict(best) and not as_it_is.metrics.physics_passed
