"""The pattern server over real DDS: look-ups, every error class, and the controller trajectory."""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rosbags.typesys import Stores, get_typestore
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from heeltoe_msgs.srv import GetPattern, ListPatterns
from heeltoe_patterns.controller_trajectory import (
    ControllerTrajectoryError,
    JointWalk,
    SerialisedStream,
    controller_rejection,
    sender_problems,
    serialised_trajectory,
    stream_chunk,
    walk_trajectory,
)
from heeltoe_patterns.pattern_store import PatternMetrics, PatternStore, Provenance, WalkingPattern
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model
from heeltoe_planner.ros.messages import (
    COORDINATES,
    duration_from_seconds,
    motion_from_message,
    motion_from_sampled_message,
    seconds_from_duration,
    unpacked_pattern,
)
from heeltoe_planner.walk import WalkParameters, plan_walk
from heeltoe_ros.qos import CONTROLLER_QOS, request_queue_qos

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from heeltoe_testing.realisability_cases import CASES, EXPECTED_TEXT, case_pattern

MODEL = load_robot_model()
SERVICES = ["/get_pattern", "/list_patterns"]
CONTROLLER_TOPIC = "/joint_trajectory_controller/joint_trajectory"
SERVER_EXECUTABLE = (Path(__file__).resolve().parents[2] / "ros2_ws" / "install" / "heeltoe_patterns" / "lib"
                     / "heeltoe_patterns" / "pattern_server_node")
STORED = {"min_energy": (0.2, 0.3), "max_stability": (0.25,)}
"""Speeds (m/s) of the test store's patterns, per objective."""
PASSED_CHECKS = tuple({"kind": kind, "passed": True, "headroom": 0.01, "unit": unit, "first_time": None,
                       "detail": "synthetic"} for kind, unit in (("zmp_margin", "m"), ("contact_forces", "fraction"),
                                                                 ("joint_position", "rad")))
"""What a realisable pattern's metrics record (these synthetic patterns are served as realisable;
the realisability of real gaits is tested in test_optimizer_realisability and below)."""
VERIFIED = ("max_stability", 0.25)
"""The one test pattern stored with a passed physics verdict (the others were never checked)."""


def walking_pattern(objective: str, speed: float, fingerprint: str = MODEL.fingerprint) -> WalkingPattern:
    """A planned Table 3 cycle at ``speed`` stored as the optimiser would (tau left zero: not served)."""
    params = GaitParameters(speed=speed, sample_rate=100.0)
    cycle = plan_cycle(params, MODEL)
    peaks = dict.fromkeys(JOINT_NAMES, 1.0)
    return WalkingPattern(
        model_fingerprint=fingerprint, objective=objective, speed=speed,
        parameters={"step_length": params.step_length, "q_ff": params.q_ff, "sample_rate": params.sample_rate},
        metrics=PatternMetrics(energy_per_metre=100.0 + speed, stability_margin_mm=20.0, peak_torque=peaks,
                               peak_power=peaks, feasible=True, realisable=True, checks=PASSED_CHECKS),
        arrays={"time": cycle.time, "q": cycle.q, "qd": cycle.qd, "qdd": cycle.qdd,
                "tau": np.zeros((cycle.time.size, 6)), "phase": cycle.phase},
        joint_names=JOINT_NAMES,
        provenance=Provenance(package_version="test", seed=1, ga_settings={}, double_support_split="pseudoinverse"),
    )


@pytest.fixture(scope="module")
def store_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("store") / "patterns.sqlite3"
    with PatternStore(path, MODEL.fingerprint) as store:
        for objective, speeds in STORED.items():
            for speed in speeds:
                pattern = walking_pattern(objective, speed)
                if (objective, speed) == VERIFIED:
                    pattern = dataclasses.replace(pattern, metrics=dataclasses.replace(
                        pattern.metrics, physics={"passed": True, "reason": ""}))
                store.put(pattern)
    return path


@pytest.fixture
def server(shared_node, store_path):
    """A server the tests that only read share; a test that needs other settings starts its own."""
    return shared_node("heeltoe_patterns", "pattern_server_node", services=SERVICES,
                      parameters={"store_path": str(store_path)})


def get(call_service, speed: float, objective: str = "min_energy", allow_unverified: bool = True,
        packed: bool = False) -> GetPattern.Response:
    """The test store's patterns were never physics-checked; most tests ask for them anyway."""
    return call_service(GetPattern, "/get_pattern", GetPattern.Request(speed=speed, objective=objective,
                                                                       allow_unverified=allow_unverified,
                                                                       packed=packed))


def test_only_physics_checked_patterns_are_served_unless_asked_otherwise(server, call_service):
    refused = get(call_service, 0.3, allow_unverified=False)
    assert not refused.success
    assert "has not passed the physics check of its complete walk (was never checked)" in refused.message
    assert "allow_unverified" in refused.message
    assert get(call_service, 0.3, allow_unverified=True).success
    verified = get(call_service, VERIFIED[1], VERIFIED[0], allow_unverified=False)
    assert verified.success and verified.exact, verified.message


def test_exact_request_serves_the_stored_pattern(server, call_service, store_path):
    response = get(call_service, 0.3)
    assert response.success and response.exact, response.message
    with PatternStore(store_path, MODEL.fingerprint, create=False) as store:
        stored = store.get("min_energy", 0.3)
    motion = motion_from_message(response.pattern)
    np.testing.assert_array_equal(motion.q, stored.arrays["q"])
    np.testing.assert_array_equal(motion.qdd, stored.arrays["qdd"])
    np.testing.assert_array_equal(motion.phase, stored.arrays["phase"])
    assert response.pattern.objective == "min_energy"
    assert response.pattern.robot_model_fingerprint == MODEL.fingerprint
    assert response.pattern.parameters.speed == 0.3
    assert response.pattern.parameters.step_length == pytest.approx(GaitParameters().step_length)
    assert response.pattern.metrics.stability_margin == pytest.approx(0.020)


@pytest.mark.parametrize("speed, served", [(0.3, 0.3), (0.23, 0.2)])
def test_packed_and_trajectory_answers_hold_the_same_samples(server, call_service, store_path, speed, served):
    # Asked in both forms, one after the other (the server's answer cache must keep them apart),
    # the packed arrays are the stored ones bit for bit, and the trajectory form is exactly
    # what the packed one converts to: the same positions, rates, phases, times to the ns.
    trajectories, packed = get(call_service, speed), get(call_service, speed, packed=True)
    assert trajectories.success and packed.success, (trajectories.message, packed.message)
    assert (packed.exact, packed.message) == (trajectories.exact, trajectories.message)
    assert not packed.pattern.joint_trajectory.points and not packed.pattern.base_trajectory.points
    assert not len(packed.pattern.right_foot_phase) and not len(packed.pattern.left_foot_phase)
    assert not len(trajectories.samples.time) and not len(trajectories.samples.positions)
    with PatternStore(store_path, MODEL.fingerprint, create=False) as store:
        stored = store.get("min_energy", served)
    assert list(packed.samples.coordinate_names) == list(COORDINATES)
    assert packed.samples.robot_model_fingerprint == MODEL.fingerprint
    motion, from_trajectories = motion_from_sampled_message(packed.samples), motion_from_message(trajectories.pattern)
    for name in ("time", "q", "qd", "qdd", "phase"):
        assert getattr(motion, name).dtype == stored.arrays[name].dtype
        assert getattr(motion, name).tobytes() == stored.arrays[name].tobytes(), name
    for name in ("q", "qd", "qdd", "phase"):
        assert getattr(from_trajectories, name).tobytes() == getattr(motion, name).tobytes(), name
    assert [duration_from_seconds(t) for t in motion.time] == [
        point.time_from_start for point in trajectories.pattern.joint_trajectory.points]
    assert unpacked_pattern(packed.pattern, packed.samples) == trajectories.pattern


@pytest.mark.parametrize("speed, served", [(0.27, 0.3), (0.23, 0.2), (0.25, 0.2), (0.3 + 5e-7, 0.3)])
def test_between_speeds_serve_the_nearest_stored(server, call_service, speed, served):
    response = get(call_service, speed)
    assert response.success, response.message
    assert response.pattern.parameters.speed == served
    assert response.exact == (abs(speed - served) <= 1e-6)
    if not response.exact:
        assert f"at {served:g} m/s" in response.message


ERRORS = [
    (0.3, "fastest", "unknown objective 'fastest'"),
    (0.3, "", "unknown objective ''"),
    (math.nan, "min_energy", "finite"),
    (math.inf, "min_energy", "finite"),
    (0.9, "min_energy", "outside the stored min_energy range 0.2..0.3 m/s"),
    (0.1, "min_energy", "outside the stored min_energy range 0.2..0.3 m/s"),
    (-0.3, "max_stability", "outside the stored max_stability range 0.25..0.25 m/s"),
]


def test_every_bad_request_is_refused_and_the_node_keeps_serving(server, call_service):
    for speed, objective, reason in ERRORS:
        response = get(call_service, speed, objective)
        assert not response.success and reason in response.message, (speed, objective, response.message)
        assert get(call_service, 0.2).success
    assert server.process.poll() is None


def test_a_malformed_packed_request_is_refused_with_the_reason(server, call_service):
    for speed, objective, reason in ERRORS:
        response = get(call_service, speed, objective, packed=True)
        assert not response.success and reason in response.message, (speed, objective, response.message)
        assert not len(response.samples.time)
    for selection, reason in (("fastest", "unknown selection 'fastest'"), ("least_energy", "holds no Pareto fronts")):
        response = call_service(GetPattern, "/get_pattern", GetPattern.Request(speed=0.3, selection=selection,
                                                                               packed=True))
        assert not response.success and reason in response.message, response.message
    assert get(call_service, 0.2, packed=True).success and server.process.poll() is None


def test_list_patterns_all_one_objective_and_unknown(server, call_service):
    everything = call_service(ListPatterns, "/list_patterns", ListPatterns.Request(objective=""))
    assert everything.success
    assert [(p.objective, p.speed) for p in everything.patterns] == [
        ("max_stability", 0.25), ("min_energy", 0.2), ("min_energy", 0.3)]
    energy = call_service(ListPatterns, "/list_patterns", ListPatterns.Request(objective="min_energy"))
    assert [p.speed for p in energy.patterns] == [0.2, 0.3]
    assert energy.patterns[0].energy_per_metre == pytest.approx(100.2)
    bad = call_service(ListPatterns, "/list_patterns", ListPatterns.Request(objective="fast"))
    assert not bad.success and "unknown objective 'fast'" in bad.message


def test_empty_and_foreign_stores_answer_with_the_reason(start_node, call_service, tmp_path):
    empty = tmp_path / "empty.sqlite3"
    PatternStore(empty, MODEL.fingerprint).close()
    node = start_node("heeltoe_patterns", "pattern_server_node", services=SERVICES,
                      parameters={"store_path": str(empty)})
    response = get(call_service, 0.3)
    assert not response.success and "is empty" in response.message, response.message
    listing = call_service(ListPatterns, "/list_patterns", ListPatterns.Request())
    assert listing.success and not listing.patterns
    assert node.stop() == 0, node.log()

    foreign = tmp_path / "foreign.sqlite3"
    other = "0" * 64
    with PatternStore(foreign, other) as store:
        store.put(walking_pattern("min_energy", 0.3, fingerprint=other))
    node = start_node("heeltoe_patterns", "pattern_server_node", services=SERVICES,
                      parameters={"store_path": str(foreign)})
    for _ in range(2):
        response = get(call_service, 0.3)
        assert not response.success and "foreign pattern store" in response.message
        assert other in response.message and MODEL.fingerprint in response.message
        listing = call_service(ListPatterns, "/list_patterns", ListPatterns.Request())
        assert not listing.success and "foreign" in listing.message
    assert node.process.poll() is None


@pytest.mark.ros  # starts the server executable
@pytest.mark.parametrize("content", [None, b"not a store at all, just text\n", b""],
                         ids=["missing", "not-a-store", "zero-bytes"])
def test_missing_or_unreadable_store_exits_2_with_one_line(tmp_path, content):
    path = tmp_path / "patterns.sqlite3"
    if content is not None:
        path.write_bytes(content)
    result = subprocess.run(
        [str(SERVER_EXECUTABLE),
         "--ros-args", "-p", f"store_path:={path}"], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = [line for line in result.stdout.splitlines() if line.startswith("pattern_server_node:")]
    assert len(lines) == 1 and str(path) in lines[0], result.stdout


def test_served_trajectory_is_what_the_controller_accepts(server, ros_node, call_service, spin_until, store_path):
    received: list[JointTrajectory] = []
    subscription = ros_node.create_subscription(JointTrajectory, CONTROLLER_TOPIC, received.append, CONTROLLER_QOS)
    wire: list[bytes] = []  # what a recorder stores: the bytes as they arrived
    raw_subscription = ros_node.create_subscription(JointTrajectory, CONTROLLER_TOPIC, wire.append, CONTROLLER_QOS,
                                                    raw=True)
    # Each get publishes the trajectory once, volatile.  This reader matches the server's
    # writer at once (its participant already knows it); the writer learns of the reader
    # one discovery message later, so a first publish can miss it: ask again until it arrives.
    assert spin_until(lambda: subscription.get_publisher_count() > 0, 10)
    for _ in range(5):
        assert get(call_service, 0.2).success
        if spin_until(lambda: received and wire, 2):
            break
    assert received and wire, "no trajectory reached the controller topic"
    ros_node.destroy_subscription(subscription)
    ros_node.destroy_subscription(raw_subscription)
    trajectory = received[0]
    assert controller_rejection(trajectory) == "" and sender_problems(trajectory) == ""
    # Published as bytes serialised once: a strict reader (rosbags, as bag_analysis uses) reads them.
    recorded = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(wire[0], "trajectory_msgs/msg/JointTrajectory")
    assert len(recorded.points) == len(trajectory.points)
    # The complete walk of the stored parameters (speed from the key), served_cycles (2) cycles.
    walk = plan_walk(GaitParameters(speed=0.2, sample_rate=100.0), MODEL, WalkParameters(cycles=2))
    assert len(trajectory.points) == walk.time.size
    assert all(len(point.effort) == 0 for point in trajectory.points)
    times = np.array([seconds_from_duration(point.time_from_start) for point in trajectory.points])
    np.testing.assert_allclose(times, walk.time, atol=1e-9)
    np.testing.assert_array_equal(np.array([point.positions for point in trajectory.points]), walk.q[:, :6])
    # From rest to rest: the robot stands at both ends, no joint-space stop point is appended.
    for point in (trajectory.points[0], trajectory.points[-1]):
        assert not any(point.velocities) and not any(point.accelerations)
    assert times[-1] == pytest.approx(walk.time[-1]) and times[-1] - times[-2] == pytest.approx(0.01)


def test_stream_chunks_continue_on_one_time_grid(start_node, ros_node, call_service, spin_until, store_path):
    received: list[JointTrajectory] = []
    subscription = ros_node.create_subscription(JointTrajectory, CONTROLLER_TOPIC, received.append, CONTROLLER_QOS)
    rate = 20.0
    start_node("heeltoe_patterns", "pattern_server_node", services=SERVICES,
               parameters={"store_path": str(store_path), "controller_output": "stream", "stream_rate": rate})
    # The stream's first chunk must arrive (the grid check below starts at the cycle's start):
    # after this reader has matched, give the server's writer its discovery message to match too.
    assert spin_until(lambda: subscription.get_publisher_count() > 0, 10)
    time.sleep(0.3)
    assert get(call_service, 0.3).success
    assert spin_until(lambda: len(received) >= 12, 10), f"{len(received)} chunks"
    ros_node.destroy_subscription(subscription)
    walk = plan_walk(GaitParameters(speed=0.3, sample_rate=100.0), MODEL, WalkParameters(cycles=2))
    dt = walk.time[1]
    chunks = received[:12]
    periods: list[float] = []
    origin = chunks[0].header.stamp.sec + chunks[0].header.stamp.nanosec * 1e-9
    for index, chunk in enumerate(chunks):
        assert controller_rejection(chunk) == "" and sender_problems(chunk) == "", index
        stamp = chunk.header.stamp.sec + chunk.header.stamp.nanosec * 1e-9 - origin
        absolute = stamp + np.array([seconds_from_duration(p.time_from_start) for p in chunk.points])
        grid = np.round(absolute / dt).astype(int)
        np.testing.assert_allclose(absolute, grid * dt, atol=1e-6)  # all chunks on one sample grid
        assert np.all(np.diff(grid) == 1)
        np.testing.assert_array_equal(np.array([p.positions for p in chunk.points]), walk.q[grid, :6])
        # Chunk k starts k periods in.  A reader that falls 10 chunks behind (KEEP_LAST 10, as a
        # controller's) may miss one under load, harmlessly: every chunk runs to the walk's end.
        # So each received chunk starts on a period boundary, later than the chunk before.
        periods.append(absolute[0] * rate)
        assert periods[-1] == pytest.approx(round(periods[-1]), abs=dt * rate), index
        assert grid[-1] == walk.time.size - 1  # every chunk runs to the walk's end, standing
        assert not any(chunk.points[-1].velocities)
    assert round(periods[0]) == 0 and np.all(np.diff(np.round(periods)) >= 1), periods


def good_trajectory() -> JointTrajectory:
    walk = plan_walk(GaitParameters(sample_rate=50.0), MODEL, WalkParameters(cycles=1))
    return walk_trajectory(JointWalk.from_arrays(walk.time, walk.q, walk.qd, walk.qdd))


def _drop_a_joint(t):
    t.joint_names = t.joint_names[:5]


def _unknown_joint(t):
    t.joint_names[2] = "right_elbow"


def _no_names(t):
    t.joint_names = []


def _no_points(t):
    t.points = []


def _time_repeats(t):
    t.points[4].time_from_start = t.points[3].time_from_start


def _time_backwards(t):
    t.points[4].time_from_start = duration_from_seconds(0.0)


def _short_positions(t):
    t.points[1].positions = t.points[1].positions[:5]


def _short_velocities(t):
    t.points[1].velocities = t.points[1].velocities[:3]


def _long_accelerations(t):
    t.points[1].accelerations = [*t.points[1].accelerations, 0.0]


def _effort(t):
    t.points[1].effort = [0.0] * 6


def _moving_end(t):
    t.points[-1].velocities = [0.0, 0.0, 0.01, 0.0, 0.0, 0.0]


JTC_RULES = [
    (_drop_a_joint, "5 joints given, the controller has 6"),
    (_unknown_joint, "unknown joints ['right_elbow']"),
    (_no_names, "empty joint_names"),
    (_no_points, "empty points"),
    (_time_repeats, "not strictly increasing at point 4"),
    (_time_backwards, "not strictly increasing at point 4"),
    (_short_positions, "point 1: 5 positions"),
    (_short_velocities, "point 1: 3 velocities"),
    (_long_accelerations, "point 1: 7 accelerations"),
    (_effort, "no effort command interface"),
    (_moving_end, "non-zero velocity"),
]


def _odd_names(t):
    t.header.frame_id = "base"
    t.joint_names = ["a", "bc", "def", "ghij", "klmno", "pqrstu"]


def _partial_with_effort(t):
    t.joint_names = t.joint_names[:5]
    for point in t.points:
        point.positions, point.velocities, point.effort = point.positions[:5], [], [1.0] * 5
        point.accelerations = point.accelerations[:5]


@pytest.mark.parametrize("vary", [lambda t: None, _odd_names, _partial_with_effort, _no_points],
                         ids=["walk", "odd-names", "partial-with-effort", "no-points"])
def test_a_serialised_trajectory_is_exactly_its_encoding(vary):
    # The bytes the server publishes: what rclpy reads back as the same message, not one byte
    # more (one fewer cannot be read), and what rosbags, an independent CDR reader, reads too.
    trajectory = good_trajectory()
    vary(trajectory)
    wire = serialised_trajectory(trajectory)
    assert deserialize_message(wire, JointTrajectory) == trajectory
    with pytest.raises(Exception, match="deserialize"):
        deserialize_message(wire[:-1], JointTrajectory)
    read = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(wire, "trajectory_msgs/msg/JointTrajectory")
    assert (read.header.frame_id, list(read.joint_names)) == (trajectory.header.frame_id, trajectory.joint_names)
    for ours, theirs in zip(trajectory.points, read.points, strict=True):
        for field in ("positions", "velocities", "accelerations", "effort"):
            assert np.asarray(getattr(ours, field)).tobytes() == getattr(theirs, field).tobytes()
        assert (theirs.time_from_start.sec, theirs.time_from_start.nanosec) == (
            ours.time_from_start.sec, ours.time_from_start.nanosec)


@pytest.mark.parametrize("break_rule, reason", JTC_RULES, ids=[f.__name__[1:] for f, _ in JTC_RULES])
def test_checker_rejects_each_controller_rule(break_rule, reason):
    trajectory = good_trajectory()
    assert controller_rejection(trajectory) == ""
    break_rule(trajectory)
    assert reason in controller_rejection(trajectory)


def test_checker_allowances_and_what_only_the_sender_checks():
    trajectory = good_trajectory()
    _effort(trajectory)
    assert controller_rejection(trajectory, has_effort_command_interface=True) == ""
    partial = good_trajectory()
    partial.joint_names = partial.joint_names[:5]
    for point in partial.points:
        point.positions, point.velocities, point.accelerations = (
            point.positions[:5], point.velocities[:5], point.accelerations[:5])
    assert controller_rejection(partial, allow_partial_joints_goal=True) == ""
    # Like the JTC, the checker lets NaN through, even in the final velocity; the sender check does not.
    nan_end = good_trajectory()
    nan_end.points[-1].velocities = [math.nan] * 6
    assert controller_rejection(nan_end) == "" and "non-finite velocities" in sender_problems(nan_end)
    duplicate = good_trajectory()
    duplicate.joint_names[1] = duplicate.joint_names[0]
    assert "duplicate" in sender_problems(duplicate)
    empty_rates = good_trajectory()
    empty_rates.points = [JointTrajectoryPoint(positions=p.positions, time_from_start=p.time_from_start)
                          for p in empty_rates.points]
    assert controller_rejection(empty_rates) == ""


def test_stream_chunks_end_with_the_walk_and_refuse_a_bad_period():
    walk = plan_walk(GaitParameters(sample_rate=50.0), MODEL, WalkParameters(cycles=1))
    joints = JointWalk.from_arrays(walk.time, walk.q, walk.qd, walk.qdd)
    with pytest.raises(ControllerTrajectoryError, match="period must be > 0"):
        stream_chunk(joints, 0, 0.0, 0)
    period = 0.5
    chunks = []
    while (chunk := stream_chunk(joints, len(chunks), period, 0)) is not None:
        chunks.append(chunk)
    # One chunk per period that starts within the walk, each running to the final rest.
    assert len(chunks) == math.floor(walk.time[-1] / period + 1e-9) + 1
    for index, chunk in enumerate(chunks):
        first = math.ceil(index * period / walk.time[1] - 1e-9)
        assert len(chunk.points) == walk.time.size - first
        np.testing.assert_array_equal(chunk.points[-1].positions, walk.q[-1, :6])
        assert not any(chunk.points[-1].velocities)


def test_a_serialised_stream_sends_each_chunk_as_made_afresh_and_checks_it_once():
    walk = plan_walk(GaitParameters(sample_rate=50.0), MODEL, WalkParameters(cycles=1))
    joints = JointWalk.from_arrays(walk.time, walk.q, walk.qd, walk.qdd)
    period = 0.5
    checked: list[int] = []
    stream = SerialisedStream(joints, period, lambda trajectory: checked.append(len(trajectory.points)))
    count = math.floor(walk.time[-1] / period + 1e-9) + 1
    for start_ns in (1_765_000_000_123_456_789, 42_900_000_000):  # the second stream reuses the bytes
        for index in range(count):
            fresh = stream_chunk(joints, index, period, start_ns)
            assert fresh is not None
            serialised = stream.chunk(index, start_ns)
            assert serialised is not None and len(serialised) == len(serialised_trajectory(fresh))
            assert deserialize_message(serialised, JointTrajectory) == fresh, (start_ns, index)  # padding aside
        assert stream.chunk(count, start_ns) is None
    assert checked == [walk.time.size - math.ceil(k * period / walk.time[1] - 1e-9) for k in range(count)]

    def refuse(trajectory: JointTrajectory) -> None:
        raise ControllerTrajectoryError("refused")

    with pytest.raises(ControllerTrajectoryError, match="refused"):
        SerialisedStream(joints, period, refuse).chunk(0, 0)


def test_a_periodic_cycle_is_not_served_as_a_walk():
    cycle = plan_cycle(GaitParameters(sample_rate=50.0), MODEL)
    with pytest.raises(ControllerTrajectoryError, match="at rest at both ends"):
        JointWalk.from_arrays(cycle.time, cycle.q, cycle.qd, cycle.qdd)


@pytest.fixture(scope="module")
def cases_store(tmp_path_factory) -> Path:
    """Table 3's realisable gait (min_energy) and the three built to fail (max_stability)."""
    path = tmp_path_factory.mktemp("cases") / "patterns.sqlite3"
    with PatternStore(path, MODEL.fingerprint) as store:
        for name in CASES:
            store.put(case_pattern(name, MODEL, "min_energy" if name == "realisable" else "max_stability"))
    return path


def test_server_refuses_each_unrealisable_pattern_with_its_reason(start_node, cases_store, call_service):
    start_node("heeltoe_patterns", "pattern_server_node", services=SERVICES,
               parameters={"store_path": str(cases_store), "controller_output": "none"})
    for name in ("ankle", "pulling", "zmp"):
        speed, kind = CASES[name][1], CASES[name][2]
        refused = get(call_service, speed, "max_stability")
        assert not refused.success
        assert "no realisable max_stability pattern" in refused.message and kind in refused.message
        assert EXPECTED_TEXT[name] in refused.message and "allow_unrealisable" in refused.message
        asked = call_service(GetPattern, "/get_pattern", GetPattern.Request(speed=speed, objective="max_stability",
                                                                            allow_unrealisable=True,
                                                                            allow_unverified=True))
        assert asked.success and asked.exact and "unrealisable" in asked.message
        assert not asked.pattern.metrics.realisable
        assert any(reason.startswith(kind) for reason in asked.pattern.metrics.realisability_reasons)
    served = get(call_service, CASES["realisable"][1])
    assert served.success and served.exact and served.pattern.metrics.realisable
    assert served.pattern.metrics.double_support_split == "constrained"
    listed = call_service(ListPatterns, "/list_patterns", ListPatterns.Request())
    by_speed = {(s.objective, round(s.speed, 6)): s for s in listed.patterns}
    for name, (_, speed, kind) in CASES.items():
        summary = by_speed[("min_energy" if name == "realisable" else "max_stability", round(speed, 6))]
        assert summary.realisable == (kind == "")
        assert (kind in summary.checks_failed) if kind else list(summary.checks_failed) == []
        assert "knee_singularity" in summary.checks_passed


# Overload, orphaned requests and a read-only store (issue 16).

BURST = 400


def burst_client(ros_node, spin_until):
    """A get_pattern client whose responses are all kept, proven matched by one answered request."""
    client = ros_node.create_client(GetPattern, "/get_pattern", qos_profile=request_queue_qos(2 * BURST))
    assert client.wait_for_service(timeout_sec=10)
    for _ in range(10):
        future = client.call_async(GetPattern.Request(speed=0.2, objective="none"))
        if spin_until(future.done, 2):
            return client
        client.remove_pending_request(future)
    pytest.fail("the server answered no handshake request")


def test_requests_that_waited_past_their_deadline_are_refused_at_once(start_node, ros_node, spin_until, call_service,
                                                                      store_path):
    server = start_node("heeltoe_patterns", "pattern_server_node", services=SERVICES,
                        parameters={"store_path": str(store_path), "request_deadline": 0.3,
                                    "request_queue_depth": 2 * BURST, "controller_output": "once"})
    client = burst_client(ros_node, spin_until)
    futures = [client.call_async(GetPattern.Request(speed=0.2, objective="min_energy", allow_unverified=True))
               for _ in range(BURST)]
    assert spin_until(lambda: all(f.done() for f in futures), 60), "requests left unanswered"
    responses = [f.result() for f in futures]
    served = sum(r.success for r in responses)
    dropped = [r.message for r in responses if not r.success]
    print(f"{BURST} requests at once: {served} served, {len(dropped)} refused as stale")
    assert served > 0 and dropped, "a burst this size outlasts a 0.3 s deadline at any plausible service rate"
    assert all("dropped: the request waited" in message and "request_deadline 0.3 s" in message
               for message in dropped), dropped[:3]
    ros_node.destroy_client(client)
    assert call_service(GetPattern, "/get_pattern", GetPattern.Request(speed=0.2, objective="min_energy", allow_unverified=True)).success
    assert server.running


def test_orphaned_requests_do_not_keep_a_new_client_waiting(start_node, ros_node, spin_until, call_service,
                                                            store_path):
    """A client sends a burst and leaves; a new client is answered within seconds (it waited
    3.5-4.5 minutes before), and the server logs why it dropped the orphans."""
    server = start_node("heeltoe_patterns", "pattern_server_node", services=SERVICES,
                        parameters={"store_path": str(store_path), "request_queue_depth": 2 * BURST,
                                    "controller_output": "once"})
    client = burst_client(ros_node, spin_until)
    for _ in range(BURST):
        client.call_async(GetPattern.Request(speed=0.2, objective="min_energy", allow_unverified=True))
    spin_until(lambda: False, 0.2)  # let the requests leave
    ros_node.destroy_client(client)
    left = time.monotonic()
    answer = call_service(GetPattern, "/get_pattern", GetPattern.Request(speed=0.2, objective="min_energy", allow_unverified=True),
                          timeout=10)
    print(f"a new client was answered {time.monotonic() - left:.2f} s after the burst's client left")
    assert answer.success and server.running
    assert "dropped" in server.log()


def test_a_store_on_a_read_only_filesystem_is_served(tmp_path, ros_node, call_service, store_path):
    """The server runs in a mount namespace of its own in which the store's folder is a
    read-only bind mount: a real EROFS, which root's permission override cannot bypass."""
    if shutil.which("unshare") is None or subprocess.run(
            ["unshare", "-m", "true"], capture_output=True).returncode != 0:
        pytest.skip("no mount namespace here (unshare -m needs CAP_SYS_ADMIN); the read-only seam is tested "
                    "in test_store_roundtrip")
    folder = store_path.parent
    script = (f"mount --bind {folder} {folder} && mount -o remount,ro,bind {folder} && "
              f"exec {SERVER_EXECUTABLE} --ros-args -p store_path:={store_path} -p controller_output:=none")
    log = tmp_path.parent / f"{tmp_path.name}-server.log"
    with open(log, "w") as output:
        server = subprocess.Popen(["unshare", "-m", "sh", "-c", script], stdout=output, stderr=subprocess.STDOUT,
                                  start_new_session=True)
    try:
        answer = call_service(GetPattern, "/get_pattern", GetPattern.Request(speed=0.2, objective="min_energy", allow_unverified=True),
                              timeout=30)
        assert answer.success, answer.message + log.read_text()
        assert "served read-only" in log.read_text() and server.poll() is None
    finally:
        server.terminate()
        server.wait(10)
