"""The main job end to end over real DDS, and the suite's behaviour when things go wrong."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from action_msgs.msg import GoalStatus
from mcap.reader import make_reader
from rclpy.executors import MultiThreadedExecutor
from rosbags.highlevel import AnyReader

from heeltoe_bringup.run_settings import RunSettings
from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.srv import GetPattern
from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
from heeltoe_optimizer.genetic import GAConfig
from heeltoe_optimizer.objectives import support_margin
from heeltoe_optimizer.optimisation import RunOptions, optimise_gait
from heeltoe_optimizer.optimum_pattern import walking_pattern
from heeltoe_optimizer.realisability import DEFAULT_ZMP_MARGIN
from heeltoe_patterns.pattern_store import FRONT_OBJECTIVE, PatternStore
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.ros.messages import parameters_from_message
from heeltoe_recording.bag_metadata import listed_files, read_metadata
from heeltoe_recording.bag_recorder import unfinished_files
from heeltoe_ros.qos import request_queue_qos


def main_job(output: Path, *arguments: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "heeltoe_bringup.main_job", "--output", str(output),
                             *arguments], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env=dict(os.environ))


def suite_processes(marker: str) -> list[str]:
    """Command lines of live processes naming ``marker`` (the run's own parameters file)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if marker in command:
            found.append(command)
    return found


def read_bag(bag_dir: Path) -> dict[str, int]:
    """Message count per topic of the one bag, read whole with rosbags; checked against the mcap
    reader file by file, against ``metadata.yaml`` (every file of the folder listed) and each
    channel's type hash against the metadata's."""
    counts: dict[str, int] = {}
    with AnyReader([bag_dir]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    info = read_metadata(bag_dir)
    files = listed_files(bag_dir)
    assert info["ros_distro"] == "jazzy" and [p.name for p in files] == [f"bag_{i}.mcap" for i in range(len(files))]
    assert sorted(p.name for p in bag_dir.iterdir()) == sorted(["metadata.yaml", *(p.name for p in files)])
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in info["topics_with_message_count"]}
    by_mcap: dict[str, int] = {}
    for path in files:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            for channel in reader.get_summary().channels.values():
                assert channel.metadata["topic_type_hash"] == hashes[channel.topic] != "", channel.topic
            for _, channel, _ in reader.iter_messages():
                by_mcap[channel.topic] = by_mcap.get(channel.topic, 0) + 1
    assert by_mcap == counts
    return counts


def check_the_whole_loop(output_dir: Path, output: str, speeds_kmh: tuple[float, ...],
                         generations: int) -> dict[str, int]:
    """What a finished run (speeds including 1 km/h, ``generations`` per single-objective goal,
    fronts on) must have left: both objectives optimised, stored, checked, served, recorded and
    reported, and no process of the suite still running.  Returns the bag's message counts."""
    assert "accepted by the joint_trajectory_controller rules" in output
    with PatternStore(output_dir / "patterns.sqlite3", load_robot_model().fingerprint) as store:
        assert store.integrity_problems() == []
        assert {s.objective for s in store.list()} - {"pareto"} == {"min_energy", "max_stability"}
        stored = store.get("min_energy", 1.0 / 3.6)
    # The stored optimum is what the library computes for its parameters.
    params = GaitParameters(**stored.parameters)
    assert stored.metrics.energy_per_metre == evaluate_gait(params, load_robot_model(),
                                                            EvaluationSettings()).energy_per_metre
    # Its complete walk (start, 3 cycles, stop), checked by the optimiser before it was stored:
    # every joint and the base exactly at rest at both ends, the ZMP inside the support with the
    # realisability margin at every sample of start and stop, and MuJoCo walks it to the end standing.
    arrays = stored.arrays
    for first_or_last in (arrays["start.qd"][0], arrays["start.qdd"][0], arrays["stop.qd"][-1], arrays["stop.qdd"][-1]):
        assert np.all(first_or_last == 0.0)  # 6 joints, hip x, hip z, trunk pitch
    for segment in ("start", "stop"):
        margin = support_margin(arrays[f"{segment}.zmp_kinematic"], arrays[f"{segment}.support_interval"])
        assert margin.min() >= DEFAULT_ZMP_MARGIN, (segment, margin.min())
    physics = stored.metrics.physics
    assert physics["passed"] and not physics["fell"], physics["reason"]
    assert physics["simulated_time"] == pytest.approx(arrays["stop.time"][-1])
    assert "physics check, min_energy at 1.00 km/h: passed" in output and "from standing to standing" in output
    summary = (output_dir / "report" / "summary.md").read_text()
    row = next(line for line in summary.splitlines() if line.startswith("| min_energy at 1.00 km/h"))
    assert f"| passed | {1000 * physics['drift']:+.1f} | {1000 * physics['cop_zmp_rms']:.1f} |" in row
    counts = read_bag(output_dir / "bag")
    assert counts["/joint_states"] >= params.sample_count
    # One feedback per generation, 0 to the last, of every goal: the single-objective ones run to
    # their cap (their patience is longer), a front may stop early.
    reported = json.loads((output_dir / "report" / "summary.json").read_text())
    assert [run["generations"] for run in reported["runs"]] == [generations] * 2 * len(speeds_kmh)
    assert len(reported["fronts"]) == len(speeds_kmh)
    assert counts["/optimize_gait/_action/feedback"] == sum(goal["generations"] + 1
                                                            for goal in reported["runs"] + reported["fronts"])
    assert summary.count("| min_energy |") == len(speeds_kmh)  # one table row per speed
    assert suite_processes(str(output_dir / "parameters.yaml")) == []
    return counts


@pytest.mark.e2e
@pytest.mark.ros
@pytest.mark.slow
def test_the_whole_loop_composed_in_one_process_optimises_stores_serves_and_records(tmp_path):
    # The same run as separate processes is the default run's (below).
    job = main_job(tmp_path, "--speeds-kmh", "1.0", "--population", "6", "--generations", "2",
                   "--front-population", "8", "--front-generations", "1", "--single-process")
    output, _ = job.communicate(timeout=600)
    assert job.returncode == 0, output
    counts = check_the_whole_loop(tmp_path, output, (1.0,), generations=2)
    assert counts["/optimize_gait/_action/feedback"] == 2 * 3 + 2  # generations 0..2 per objective, 0..1 of the front


def non_dominated(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The (energy, margin) points no other point dominates (less or equal energy, more or equal
    margin, one strictly), by a direct pairwise scan."""
    return [p for p in points if not any(q[0] <= p[0] and q[1] >= p[1] and q != p for q in points)]


@pytest.mark.e2e
@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(900)  # the job's own deadline below: pytest.ini's 300 s cut it on a loaded machine
def test_the_default_run_stores_a_front_per_speed_and_answers_a_front_request(tmp_path):
    job = main_job(tmp_path)  # the main job's defaults: 0.5, 1 and 1.5 km/h, fronts on
    output, _ = job.communicate(timeout=900)
    assert job.returncode == 0, output
    check_the_whole_loop(tmp_path, output, (0.5, 1.0, 1.5), generations=RunSettings.max_generations)
    model = load_robot_model()
    with PatternStore(tmp_path / "patterns.sqlite3", model.fingerprint) as store:
        fronts = store.fronts()
        assert sorted(round(3.6 * front.speed, 9) for front in fronts) == [0.5, 1.0, 1.5]
        for front in fronts:
            members = store.front_members(front.id)
            assert all(m.realisable and m.feasible for m in members), front
            points = [(m.energy_per_metre, m.stability_margin_mm) for m in members]
            assert len(non_dominated(points)) == len(points) >= 8, (front, points)
        # Every member was physics-checked before it was stored (the main job's physics_check: all).
        assert all(m.physics_checked for m in store.list(FRONT_OBJECTIVE))
        # The front request's answer is the least-energy realisable member with >= 20 mm at 1 km/h
        # among those whose complete walk passed the physics check.
        candidates = [m for m in store.list(FRONT_OBJECTIVE) if m.speed == 1.0 / 3.6 and m.realisable and m.feasible
                      and m.stability_margin_mm >= 20.0 and m.physics_passed]
        least = min(candidates, key=lambda m: m.energy_per_metre)
        chosen = store.get_by_id(least.id)
    answer = json.loads((tmp_path / "report" / "summary.json").read_text())["front_request"]
    assert answer["success"] and answer["front_id"] == least.front_id, answer
    assert answer["energy_per_metre"] == least.energy_per_metre
    assert answer["stability_margin_mm"] == pytest.approx(least.stability_margin_mm, rel=1e-12)
    # The stored member's metrics are what the library computes for its parameters.
    metrics = evaluate_gait(GaitParameters(**chosen.parameters), model, EvaluationSettings())
    assert (metrics.energy_per_metre, metrics.stability_margin_mm) == pytest.approx(
        (least.energy_per_metre, least.stability_margin_mm), rel=1e-9)
    summary = (tmp_path / "report" / "summary.md").read_text()
    assert "mm; passed the physics check." in summary and "![Pareto fronts](pareto_fronts.png)" in summary
    assert "allow_unverified" not in summary
    assert (tmp_path / "report" / "pareto_fronts.png").stat().st_size > 0
    assert sum(line.startswith(f"| {v} | ") for v in ("0.50", "1.00", "1.50") for line in summary.splitlines()) == 3


@pytest.mark.e2e
@pytest.mark.ros
@pytest.mark.slow
def test_ctrl_c_stops_everything_and_leaves_store_and_bag_sound(tmp_path):
    # 5 generations: the interrupt lands in generation 3 of the second speed, as it would in a longer run.
    job = main_job(tmp_path, "--speeds-kmh", "0.5", "1.0", "1.5", "--population", "10", "--generations", "5")
    lines = []
    for line in job.stdout:
        lines.append(line)
        if "generation   2/" in line and "1.00 km/h" in line:  # one speed stored, the next under way
            break
    os.killpg(job.pid, signal.SIGINT)  # what Ctrl-C in a terminal does to the foreground group
    rest, _ = job.communicate(timeout=120)
    assert job.returncode == 130, "".join(lines) + rest
    assert suite_processes(str(tmp_path / "parameters.yaml")) == []
    with PatternStore(tmp_path / "patterns.sqlite3", load_robot_model().fingerprint) as store:
        assert store.integrity_problems() == []
        assert len(store.list()) >= 2  # both objectives at 0.5 km/h were committed before the interrupt
    assert unfinished_files(tmp_path / "bag") == []
    assert read_bag(tmp_path / "bag")["/optimize_gait/_action/feedback"] > 0


@pytest.fixture
def optimiser_suite(start_node, tmp_path):
    start_node("heeltoe_planner", "planner_node", services=["/plan_gaits"], parameters={"publish_default_plan": False})
    dynamics = start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])
    start_node("heeltoe_optimizer", "optimizer_node", services=["/evaluate_gaits"],
               parameters={"checkpoint_dir": str(tmp_path / "checkpoints"), "service_timeout": 8.0,
                           "service_retries": 2, "results_file": str(tmp_path / "results.jsonl"),
                           "feedback_subscribers": 1})  # the test's action client: see optimisation_goals
    return dynamics


@pytest.mark.slow  # two optimisations and an in-process reference run
def test_killed_dynamics_node_fails_the_goal_cleanly_and_a_restart_resumes_it(optimiser_suite, start_node,
                                                                             optimisation_goals, spin_until):
    goal = OptimizeGait.Goal(speed=1.0 / 3.6, objective="min_energy", population_size=8, max_generations=6,
                             crossover_probability=-1.0, mutation_probability=-1.0, seed=5)
    goals = optimisation_goals()
    feedback = []

    def send():
        return goals.send(goal, lambda m: feedback.append(m.feedback.generation))

    first = send()
    spin_until(lambda: feedback, 60)
    optimiser_suite.process.kill()  # the dynamics node dies mid-optimisation
    failed = goals.result(first, 90)  # 3 attempts of 8 s at most per call; raises if the optimiser hung
    assert failed.status == GoalStatus.STATUS_ABORTED
    assert "compute_dynamics did not answer" in failed.result.message and "checkpoint" in failed.result.message
    reached = max(feedback)
    assert reached < goal.max_generations

    start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])
    feedback.clear()
    finished = goals.result(send(), 120)
    assert finished.status == GoalStatus.STATUS_SUCCEEDED, finished.result.message
    assert min(feedback) > 0  # it continued from the checkpoint, not from generation 0
    # The interrupted-and-resumed run ends where an uninterrupted in-process run ends.
    reference = optimise_gait(goal.speed, EvaluationSettings(), GAConfig(population_size=8, max_generations=6),
                              seed=5, options=RunOptions(processes=1, progress=False))
    assert parameters_from_message(finished.result.best.parameters) == reference.parameters


@pytest.fixture
def served_store(tmp_path):
    model = load_robot_model()
    path = tmp_path / "patterns.sqlite3"
    with PatternStore(path, model.fingerprint) as store:
        for speed in (0.8 / 3.6, 1.2 / 3.6):
            params = GaitParameters(speed=speed)
            settings = EvaluationSettings()
            store.put(walking_pattern(params, evaluate_gait(params, model, settings), model, settings,
                                      GAConfig(), seed=0))
    return path


BURST_REQUESTS = 300
"""3 s at 100 requests per second: more requests than the server answers meanwhile (for the
JointTrajectory answer this test asks for, bench/bench_server.py measured 15.8 requests/s
sequential, median 56 ms, most of it rclpy converting the trajectories; the packed answer
260 requests/s, median 3.0 ms: README, load 3.6) and more outstanding answers than a default
queue keeps (REQUEST_QUEUE_QOS: 200), and the first second of the burst, in which the server may
not yet have discovered the client (CI once lost 88 requests there), is in it as in a longer one."""
ANSWER_DEADLINE = 180.0
"""s after the burst for every answer (a cap for a failing run; a passing one waits only for
the last answer).  At the benchmark's 15.8 requests/s the burst is answered about 19 s after
it began; on 2 cores at load average 9 this test measured 43 s (7 requests/s), so this allows a
server four times slower still."""


@pytest.mark.slow  # a 3 s burst and its answers
def test_controller_at_100_requests_per_second_gets_every_answer(start_node, served_store):
    # No request is lost: with the overload policy (refusing requests that waited past
    # request_deadline, dropping those past request_abandon_after) switched off and a queue
    # that holds the whole burst, every request of a 100-per-second burst is answered, each
    # bad one with its reason.  How fast the server answers is a benchmark's matter
    # (bench/bench_server.py, bench/bench_server_overload.py), so the answers may take until
    # the deadline below, far longer than the burst.
    start_node("heeltoe_patterns", "pattern_server_node", services=["/get_pattern"],
               parameters={"store_path": str(served_store), "controller_output": "none", "request_deadline": 0.0,
                           "request_abandon_after": 0.0, "request_queue_depth": 1000})
    node = rclpy.create_node("controller_load")
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    # The client keeps as many responses as it has requests out, as a bursting client must.
    client = node.create_client(GetPattern, "/get_pattern", qos_profile=request_queue_qos(BURST_REQUESTS))
    assert client.wait_for_service(timeout_sec=10)
    # wait_for_service proves the client sees the server, not that the server's response writer
    # has matched this client's reader: rmw_fastrtps drops a response sent before that (CI lost
    # the burst's first 5-88 answers so).  One answered request proves the match, as a
    # controller's first request would; only then does the burst start.
    for _ in range(10):
        handshake = client.call_async(GetPattern.Request(speed=0.2, objective="none"))
        deadline = time.monotonic() + 2
        while not handshake.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        if handshake.done():
            break
        client.remove_pending_request(handshake)
    else:
        pytest.fail("the server answered no handshake request")
    requests = []
    start = time.monotonic()
    for k in range(BURST_REQUESTS):  # 100 per second; every tenth is bad
        bad = k % 10 == 9
        request = GetPattern.Request(speed=float("nan") if bad and k % 20 == 9 else 1.0 / 3.6,
                                     objective="fastest" if bad and k % 20 == 19 else "min_energy",
                                     allow_unverified=True)  # the test store's patterns are not physics-checked
        requests.append((bad, client.call_async(request)))
        time.sleep(max(0.0, start + (k + 1) / 100.0 - time.monotonic()))
    deadline = time.monotonic() + ANSWER_DEADLINE
    while not all(f.done() for _, f in requests) and time.monotonic() < deadline:
        time.sleep(0.05)
    print(f"{sum(f.done() for _, f in requests)} of {BURST_REQUESTS} answered {time.monotonic() - start:.1f} s "
          "after the burst began")
    executor.shutdown()
    spinner.join(10.0)
    node.destroy_node()
    answered = [f.result() for _, f in requests if f.done()]
    assert len(answered) == BURST_REQUESTS, f"{BURST_REQUESTS - len(answered)} requests went unanswered"
    for bad, future in requests:
        response = future.result()
        assert response.success is (not bad), response.message
        if not bad:
            assert not response.exact and len(response.pattern.joint_trajectory.points) > 0
        else:
            assert "objective" in response.message or "speed" in response.message
