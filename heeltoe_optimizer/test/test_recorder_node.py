"""The recorder node over real DDS: a planned run recorded, read back twice, and drawn."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from heeltoe_dynamics.dynamics_node import SAMPLE_QOS
from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.srv import PlanGait
from heeltoe_optimizer import bag_analysis
from heeltoe_optimizer.bag_reader import read_recording, recording_typestore
from heeltoe_optimizer.bag_recorder import finished_segments, unfinished_segments
from heeltoe_optimizer.pattern_server_node import CONTROLLER_QOS
from heeltoe_optimizer.recorder_node import ACTION_FEEDBACK_QOS
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.messages import parameters_to_message
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model

DYNAMICS_TOPICS = {"/joint_states": JointState, "/right_foot_wrench": WrenchStamped,
                   "/left_foot_wrench": WrenchStamped, "/zmp": PointStamped, "/zmp_kinematic": PointStamped}
FEEDBACK_TOPIC = "/optimize_gait/_action/feedback"
CONTROLLER_TOPIC = "/joint_trajectory_controller/joint_trajectory"



def wait_for_recorder(spin_until, ros_node, topics: list[str], timeout: float = 10.0) -> None:
    assert spin_until(lambda: all(ros_node.count_subscribers(t) for t in topics), timeout), \
        "the recorder's subscriptions did not appear"


def recorder_status(call_service) -> dict[str, dict[str, int]]:
    """The recorder's own counts: {"recorded": {topic: n}, "publishers": {topic: n}}; a
    Trigger has no handshake request, but this one has no side effect: it may be resent."""
    return json.loads(call_service(Trigger, "/recorder_status", Trigger.Request(), retries=2).message)


def wait_until_recorder_hears(call_service, topics, timeout: float = 10.0) -> None:
    """Wait until the recorder has discovered a publisher on each of ``topics``: the test
    seeing the recorder says nothing of the recorder seeing the test's (or a node's) publishers."""
    deadline = time.monotonic() + timeout
    while not all(recorder_status(call_service)["publishers"][t] for t in topics) and time.monotonic() < deadline:
        time.sleep(0.05)
    heard = recorder_status(call_service)["publishers"]
    assert all(heard[t] for t in topics), heard


def mcap_messages(recording: Path, topics: list[str] | None = None) -> list[tuple[str, int, object]]:
    """(topic, log time ns, decoded message) of every segment, decoded by mcap + mcap_ros2."""
    decoded = []
    for segment in finished_segments(recording):
        (mcap_file,) = segment.glob("*.mcap")
        with open(mcap_file, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, value in reader.iter_decoded_messages(topics=topics, log_time_order=True):
                decoded.append((channel.topic, message.log_time, value))
    return decoded


def mcap_raw(recording: Path, topic: str) -> list[bytes]:
    """The stored bytes of ``topic`` as mcap reads them, undecoded."""
    raw = []
    for segment in finished_segments(recording):
        (mcap_file,) = segment.glob("*.mcap")
        with open(mcap_file, "rb") as stream:
            raw += [bytes(message.data) for _, _, message in make_reader(stream).iter_messages(topics=[topic])]
    return raw


def test_planned_run_is_recorded_read_back_and_drawn(start_node, ros_node, call_service, spin_until, tmp_path):
    recording = tmp_path / "recording"
    received = {topic: [] for topic in DYNAMICS_TOPICS}
    subscriptions = [ros_node.create_subscription(kind, topic, received[topic].append, SAMPLE_QOS)
                     for topic, kind in DYNAMICS_TOPICS.items()]
    # Small segments, so the run spans several and the readers must join them.
    recorder = start_node("heeltoe_optimizer", "recorder_node", services=["/recorder_status"],
                          parameters={"output_dir": str(recording), "segment_megabytes": 0.1, "status_seconds": 0.2})
    wait_for_recorder(spin_until, ros_node, ["/planned_gait", *DYNAMICS_TOPICS])
    start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])
    start_node("heeltoe_planner", "planner_node", services=["/plan_gait"], parameters={"publish_default_plan": False})
    wait_until_recorder_hears(call_service, ["/planned_gait", *DYNAMICS_TOPICS])
    params = GaitParameters(speed=1.2 / 3.6, sample_rate=100.0)
    response = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(params)))
    assert response.success, response.message
    count = params.sample_count
    assert spin_until(lambda: all(len(v) >= count for v in received.values()), 30), \
        {t: len(v) for t, v in received.items()}
    for subscription in subscriptions:
        ros_node.destroy_subscription(subscription)
    # A message lost on loopback is resent after a DDS heartbeat period (seconds): wait until
    # the recorder reports the whole burst.
    wanted = ["/planned_gait 1,", *(f"{topic} {count}," for topic in DYNAMICS_TOPICS)]
    deadline = time.monotonic() + 20
    while not all(text in recorder.log() for text in wanted) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert recorder.stop() == 0, recorder.log()
    assert "closed" in recorder.log()

    segments = finished_segments(recording)
    assert len(segments) >= 2 and not unfinished_segments(recording)
    typestore = recording_typestore(recording)
    by_rosbags = [(m.topic, m.timestamp_ns, typestore.deserialize_cdr(m.data, m.msgtype))
                  for m in read_recording(recording)]
    by_mcap = mcap_messages(recording)
    topics = [topic for topic, _, _ in by_rosbags]
    assert topics.count("/planned_gait") == 1
    for topic in DYNAMICS_TOPICS:
        assert topics.count(topic) == count, topic
    assert sorted((t, s) for t, s, _ in by_mcap) == sorted((t, s) for t, s, _ in by_rosbags)
    mcap_by_key = {(t, s): value for t, s, value in by_mcap}
    cycle = plan_cycle(params, load_robot_model())
    states = [(s, value) for t, s, value in by_rosbags if t == "/joint_states"]
    for stamp, state in states:
        other = mcap_by_key[("/joint_states", stamp)]
        assert list(state.name) == list(other.name) == list(JOINT_NAMES)
        np.testing.assert_array_equal(state.effort, other.effort)
        np.testing.assert_array_equal(state.position, other.position)
    np.testing.assert_array_equal(np.array([state.position for _, state in states]), cycle.q[:, :6])
    live_efforts = np.array([state.effort for state in received["/joint_states"][:count]])
    np.testing.assert_array_equal(np.array([state.effort for _, state in states]), live_efforts)
    plan = next(value for t, _, value in by_rosbags if t == "/planned_gait")
    mcap_plan = next(value for t, _, value in by_mcap if t == "/planned_gait")
    assert len(plan.joint_trajectory.points) == len(mcap_plan.joint_trajectory.points) == count
    assert plan.parameters.speed == mcap_plan.parameters.speed == params.speed

    figures = tmp_path / "figures"
    assert bag_analysis.main([str(recording), "--output-dir", str(figures)]) == 0
    written = sorted(path.name for path in figures.iterdir())
    expected = {"joint_x.png", "joint_z.png", "joint_angles.png", "walk.gif", "fig7_torques_1.2kmh_recorded.png",
                "fig8_reactions_1.2kmh_recorded.png", "fig9_zmp_1.2kmh_recorded.png"}
    assert set(written) == expected
    assert all((figures / name).stat().st_size > 10_000 for name in expected)


def test_bag_analysis_refuses_missing_and_empty_recordings(tmp_path, capsys):
    assert bag_analysis.main([str(tmp_path / "nothing")]) == 1
    assert "no such recording folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert bag_analysis.main([str(tmp_path / "empty")]) == 1
    error = capsys.readouterr().err
    assert "no finished bag segments" in error and len(error.strip().splitlines()) == 1


@pytest.mark.parametrize("storage, stop_signal", [("mcap", signal.SIGTERM), ("sqlite3", signal.SIGINT)])
def test_feedback_trajectory_and_empty_effort_survive_either_storage_and_signal(
        start_node, ros_node, call_service, spin_until, tmp_path, storage, stop_signal):
    recording = tmp_path / "recording"
    recorder = start_node("heeltoe_optimizer", "recorder_node", services=["/recorder_status"],
                          parameters={"output_dir": str(recording), "storage": storage, "status_seconds": 0.2})
    wait_for_recorder(spin_until, ros_node, ["/joint_states", FEEDBACK_TOPIC, CONTROLLER_TOPIC])

    assert recorder_status(call_service)["publishers"][FEEDBACK_TOPIC] == 0
    publishers = {
        "/joint_states": ros_node.create_publisher(JointState, "/joint_states", SAMPLE_QOS),
        FEEDBACK_TOPIC: ros_node.create_publisher(OptimizeGait.Impl.FeedbackMessage, FEEDBACK_TOPIC,
                                                  ACTION_FEEDBACK_QOS),
        CONTROLLER_TOPIC: ros_node.create_publisher(JointTrajectory, CONTROLLER_TOPIC, CONTROLLER_QOS),
    }
    assert spin_until(lambda: all(p.get_subscription_count() for p in publishers.values()), 10)
    wait_until_recorder_hears(call_service, publishers)  # the recorder's own discovery, which the main job waits on
    assert [recorder_status(call_service)["publishers"][topic] for topic in publishers] == [1, 1, 1]
    sent = 5
    for index in range(sent):
        # effort=[] last: the case rclpy's own serializer pads and rosbags would refuse.
        publishers["/joint_states"].publish(JointState(name=["right_hip_pitch"], position=[0.1 * index]))
        feedback = OptimizeGait.Impl.FeedbackMessage()
        feedback.goal_id.uuid = np.arange(16, dtype=np.uint8) + index
        feedback.feedback.generation = index
        feedback.feedback.best_fitness = 1.5 * index
        feedback.feedback.best_parameters.speed = 0.3
        publishers[FEEDBACK_TOPIC].publish(feedback)
        publishers[CONTROLLER_TOPIC].publish(JointTrajectory(joint_names=list(JOINT_NAMES), points=[
            JointTrajectoryPoint(positions=[float(index)] * 6)]))
    deadline = time.monotonic() + 20
    while not all(f"{topic} {sent}" in recorder.log() for topic in publishers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert {topic: recorder_status(call_service)["recorded"][topic] for topic in publishers} == {topic: sent for topic in publishers}
    for publisher in publishers.values():
        ros_node.destroy_publisher(publisher)
    recorder.process.send_signal(stop_signal)
    assert recorder.process.wait(15) == 0, recorder.log()

    typestore = recording_typestore(recording)
    messages = [(m.topic, typestore.deserialize_cdr(m.data, m.msgtype)) for m in read_recording(recording)]
    states = [value for topic, value in messages if topic == "/joint_states"]
    feedbacks = [value for topic, value in messages if topic == FEEDBACK_TOPIC]
    trajectories = [value for topic, value in messages if topic == CONTROLLER_TOPIC]
    assert len(states) == len(feedbacks) == len(trajectories) == sent
    assert [s.position[0] for s in states] == pytest.approx([0.1 * i for i in range(sent)])
    assert all(len(s.effort) == 0 for s in states)
    assert [f.feedback.generation for f in feedbacks] == list(range(sent))
    assert list(feedbacks[2].goal_id.uuid) == list(range(2, 18))
    assert feedbacks[3].feedback.best_parameters.speed == 0.3
    assert [t.points[0].positions[0] for t in trajectories] == list(range(sent))
    if storage == "mcap":
        # mcap_ros2 cannot decode action types (its name check refuses "_", foxglove/mcap#337):
        # compare the feedback's stored bytes, decode the rest.
        stored = [m.data for m in read_recording(recording, [FEEDBACK_TOPIC])]
        assert mcap_raw(recording, FEEDBACK_TOPIC) == stored and len(stored) == sent
        decoded = mcap_messages(recording, ["/joint_states", CONTROLLER_TOPIC])
        assert [value.position[0] for topic, _, value in decoded if topic == "/joint_states"] == \
            pytest.approx([0.1 * i for i in range(sent)])
        assert len([1 for topic, _, _ in decoded if topic == CONTROLLER_TOPIC]) == sent
