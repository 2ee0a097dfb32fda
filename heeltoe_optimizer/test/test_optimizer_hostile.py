"""The optimiser node against hostile goals and faults, over real DDS (issue 16).

Every test ends by checking that the node is alive and still runs a good goal.
"""

import json
import pickle
import time
from pathlib import Path

import pytest
from action_msgs.msg import GoalStatus

from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.srv import EvaluateGaits
from heeltoe_patterns.pattern_store import PatternStore
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.ros.messages import parameters_to_message

MEMORY_LIMIT = 3 * 2**30
"""bytes of address space for the optimiser where a goal once grew it by 140 MB/s."""


def small_goal(seed: int = 1, **changes) -> OptimizeGait.Goal:
    goal = OptimizeGait.Goal(speed=1 / 3.6, objective="min_energy", population_size=4, max_generations=1,
                             crossover_probability=-1.0, mutation_probability=-1.0, seed=seed)
    for name, value in changes.items():
        setattr(goal, name, value)
    return goal


@pytest.fixture
def optimiser(start_node, tmp_path):
    """``optimiser(evaluation, **parameters)``: the optimiser (and, for the service loop, the
    planner and dynamics nodes); returns the optimiser's NodeProcess."""

    def start(evaluation: str = "in_process", memory_limit: int | None = None, **parameters):
        if evaluation == "service_loop":
            start_node("heeltoe_planner", "planner_node", services=["/plan_gaits"],
                       parameters={"publish_default_plan": False})
            start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])
        return start_node("heeltoe_optimizer", "optimizer_node", services=["/evaluate_gaits"],
                          parameters=optimiser_settings(evaluation, tmp_path, **parameters), memory_limit=memory_limit)
    return start


def optimiser_settings(evaluation: str, folder: Path, **parameters) -> dict[str, object]:
    """The optimiser's parameters: outputs in ``folder``, one worker, the test's action client awaited."""
    return {"evaluation": evaluation, "results_file": str(folder / "results.jsonl"),
            "checkpoint_dir": str(folder / "checkpoints"), "pattern_store": str(folder / "patterns.sqlite"),
            "in_process_workers": 1, "feedback_subscribers": 1, "feedback_subscriber_wait": 20.0, **parameters}


@pytest.fixture
def capped_optimiser(shared_node, tmp_path_factory):
    """One memory-capped in-process optimiser shared by the hostile-goal cases: each goal is
    refused before anything runs, and each case then runs a good goal of its own seed on it."""
    folder = tmp_path_factory.getbasetemp() / "capped_optimiser"
    folder.mkdir(exist_ok=True)
    return shared_node("heeltoe_optimizer", "optimizer_node", services=["/evaluate_gaits"],
                       parameters=optimiser_settings("in_process", folder), memory_limit=MEMORY_LIMIT)


def outcome(optimisation_goals, goal, timeout: float = 120.0):
    goals = optimisation_goals()
    return goals.result(goals.send(goal), timeout)


def assert_alive_and_working(node, optimisation_goals, seed: int = 99):
    done = outcome(optimisation_goals, small_goal(seed))
    assert done.status == GoalStatus.STATUS_SUCCEEDED and done.result.success, done.result.message
    assert node.running


HOSTILE_GOALS = [
    ({"population_size": 1_000_000_000}, "population_size is 1000000000, more than"),  # was a MemoryError, ''
    ({"max_generations": 4_000_000_000}, "max_generations is 4000000000, more than"),
    ({"population_size": 1000, "max_generations": 1000}, "population_size * max_generations is 1000000"),
    ({"speed": 50.0}, "outside the optimised range"),  # once SUCCEEDED without a trajectory
    ({"speed": 1e300}, "outside the optimised range"),  # once failed with "File name too long"
    ({"objective": "x" * 1_000_000}, "(1000000 characters)"),  # once echoed back whole
    ({"double_support_split": "y" * 1_000_000}, "(1000000 characters)"),
]


@pytest.mark.parametrize("change, reason", HOSTILE_GOALS, ids=[next(iter(c)) + str(len(str(next(iter(c.values())))))
                                                               for c, _ in HOSTILE_GOALS])
def test_hostile_goal_is_refused_at_once_with_the_reason(capped_optimiser, optimisation_goals, change, reason):
    node = capped_optimiser
    start = time.monotonic()
    refused = outcome(optimisation_goals, small_goal(**change), timeout=30)
    print(f"{change!s:.60}: refused in {time.monotonic() - start:.2f} s")
    assert refused.status == GoalStatus.STATUS_ABORTED and not refused.result.success
    assert reason in refused.result.message and len(refused.result.message) < 300, refused.result.message[:300]
    assert_alive_and_working(node, optimisation_goals, seed=100 + HOSTILE_GOALS.index((change, reason)))


def test_a_goal_no_gait_can_walk_is_not_a_success(optimiser, optimisation_goals, tmp_path):
    node = optimiser(max_goal_speed=60.0)  # let a 50 m/s goal through the range check
    unwalkable = outcome(optimisation_goals, small_goal(speed=50.0))
    assert unwalkable.status == GoalStatus.STATUS_ABORTED and not unwalkable.result.success
    assert "no plannable gait" in unwalkable.result.message and "speed" in unwalkable.result.message
    assert not (tmp_path / "patterns.sqlite").exists()
    assert_alive_and_working(node, optimisation_goals)


def test_more_concurrent_goals_than_threads_neither_deadlock_nor_block_evaluation(
        optimiser, optimisation_goals, call_service):
    """Eight goals at once on a six-thread executor, through the service loop (where each running
    goal blocks a thread): one runs, the others are refused with the reason, and evaluate_gaits
    answers while the goal runs."""
    node = optimiser("service_loop", service_timeout=20.0)
    goals = [optimisation_goals() for _ in range(8)]
    handles = [client.send(small_goal(seed, population_size=8, max_generations=6)) for seed, client in
               enumerate(goals)]
    evaluated = call_service(EvaluateGaits, "/evaluate_gaits",
                             EvaluateGaits.Request(parameters=[parameters_to_message(GaitParameters())]), timeout=60)
    assert evaluated.success and evaluated.metrics[0].feasible, evaluated.message
    results = [client.result(handle, 180) for client, handle in zip(goals, handles)]
    succeeded = [r for r in results if r.status == GoalStatus.STATUS_SUCCEEDED]
    busy = [r for r in results if r.status == GoalStatus.STATUS_ABORTED and "busy" in r.result.message]
    assert len(succeeded) >= 1 and len(succeeded) + len(busy) == 8, [r.result.message for r in results]
    assert "max_concurrent_goals is 1" in busy[0].result.message
    assert_alive_and_working(node, optimisation_goals)


def test_identical_concurrent_goals_share_no_checkpoint(optimiser, optimisation_goals, tmp_path):
    node = optimiser(max_concurrent_goals=2)
    goal = small_goal(7, population_size=8, max_generations=8)
    clients = [optimisation_goals() for _ in range(2)]
    handles = [client.send(goal) for client in clients]
    results = [client.result(handle, 120) for client, handle in zip(clients, handles)]
    statuses = sorted(r.status for r in results)
    assert statuses == sorted([GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED]), \
        [r.result.message for r in results]
    refused = next(r for r in results if r.status == GoalStatus.STATUS_ABORTED)
    assert "an identical goal is already running" in refused.result.message
    assert not list((tmp_path / "checkpoints").glob("*.tmp"))
    assert_alive_and_working(node, optimisation_goals)


class _PlantedCode:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


@pytest.mark.parametrize("plant", ["modified_gene", "pickle"])
def test_a_planted_checkpoint_runs_no_code_and_fails_the_goal(optimiser, optimisation_goals, tmp_path, plant):
    node = optimiser()
    goal = small_goal(5, max_generations=2)
    first = outcome(optimisation_goals, goal)
    assert first.status == GoalStatus.STATUS_SUCCEEDED, first.result.message
    (checkpoint,) = (tmp_path / "checkpoints").glob("*.json")
    marker = tmp_path / "code_ran"
    if plant == "pickle":
        checkpoint.write_bytes(pickle.dumps({"format": "heeltoe-ga-checkpoint", "x": _PlantedCode(marker)}))
        checkpoint.with_name(checkpoint.name + ".prev").unlink()
        reason = "not a JSON checkpoint"
    else:
        document = json.loads(checkpoint.read_text())
        document["checkpoint"]["hall_of_fame"][0][1] = -1e9  # a "better" fitness, checksum left as it was
        checkpoint.write_text(json.dumps(document))
        reason = "checksum mismatch"
    again = outcome(optimisation_goals, goal)
    assert again.status == GoalStatus.STATUS_ABORTED and not again.result.success
    assert reason in again.result.message and not marker.exists()
    assert_alive_and_working(node, optimisation_goals)


def test_unwritable_outputs_keep_the_optimum_in_the_result(optimiser, optimisation_goals, tmp_path):
    """/dev/full fails every write with ENOSPC, as a full disk does; a store path under a regular
    file fails with ENOTDIR (root ignores permission bits, so a chmod would not fail it)."""
    (tmp_path / "a_file").write_text("")
    node = optimiser(results_file="/dev/full", pattern_store=str(tmp_path / "a_file" / "patterns.sqlite"))
    done = outcome(optimisation_goals, small_goal(3))
    assert done.status == GoalStatus.STATUS_ABORTED and not done.result.success
    message = done.result.message
    assert "optimum NOT stored" in message and "results file /dev/full NOT written" in message, message
    assert "kept in this result" in message
    assert len(done.result.best.joint_trajectory.points) > 0 and done.result.best.metrics.feasible
    assert node.running


def test_a_checkpoint_folder_that_cannot_be_made_fails_each_kind_of_goal_with_the_reason(
        optimiser, optimisation_goals, tmp_path):
    """A checkpoint folder under a regular file (ENOTDIR) fails a GA goal and a front goal before any
    evaluation, each with the folder named; the node keeps serving."""
    (tmp_path / "a_file").write_text("")
    node = optimiser(checkpoint_dir=str(tmp_path / "a_file" / "checkpoints"))
    for objective in ("min_energy", "pareto"):
        done = outcome(optimisation_goals, small_goal(4, objective=objective))
        assert done.status == GoalStatus.STATUS_ABORTED and not done.result.success
        assert f"checkpoint folder {tmp_path / 'a_file' / 'checkpoints'} cannot be made" in done.result.message, (
            done.result.message)
        assert done.result.generations == 0 and not done.result.best.joint_trajectory.points
    assert node.running
    assert not (tmp_path / "patterns.sqlite").exists() and not (tmp_path / "results.jsonl").exists()


def test_an_unwritable_results_file_alone_fails_the_goal_and_the_store_keeps_the_optimum(
        optimiser, optimisation_goals, tmp_path):
    node = optimiser(results_file="/dev/full")
    done = outcome(optimisation_goals, small_goal(3))
    assert done.status == GoalStatus.STATUS_ABORTED and not done.result.success
    assert "NOT written" in done.result.message and "NOT stored" not in done.result.message
    with PatternStore(tmp_path / "patterns.sqlite", load_robot_model().fingerprint) as store:
        stored = store.get("min_energy", 1 / 3.6)
    assert stored.metrics.energy_per_metre == done.result.best.metrics.energy_per_metre
    assert node.running


def test_one_absurd_gait_fails_alone_in_an_evaluate_gaits_batch(optimiser, call_service):
    """A hip 1 mm above the ground once failed a whole batch of 51 through the service loop."""
    node = optimiser("service_loop", service_timeout=30.0)
    absurd = GaitParameters(hip_height_min=0.001, hip_height_max=0.001)
    gaits = [GaitParameters()] * 25 + [absurd] + [GaitParameters()] * 25
    response = call_service(EvaluateGaits, "/evaluate_gaits",
                            EvaluateGaits.Request(parameters=[parameters_to_message(g) for g in gaits]), timeout=120)
    assert response.success, response.message
    assert not response.metrics[25].feasible and response.metrics[25].infeasibility_reasons
    assert all(m.feasible for i, m in enumerate(response.metrics) if i != 25)
    assert node.running
