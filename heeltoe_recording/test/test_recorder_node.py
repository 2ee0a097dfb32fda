"""The recorder node over real DDS: a planned run recorded as one bag, read back twice, and drawn;
type hashes checked against the publishers' own; a file size limit stops recording, not the node."""

from __future__ import annotations

import json
import resource
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.srv import PlanGait
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model
from heeltoe_planner.ros.messages import parameters_to_message
from heeltoe_recording import bag_analysis
from heeltoe_recording.bag_metadata import listed_files, read_metadata
from heeltoe_recording.bag_reader import read_recording, recording_typestore
from heeltoe_recording.bag_recorder import unfinished_files
from heeltoe_ros.qos import ACTION_FEEDBACK_QOS, CONTROLLER_QOS, SAMPLE_QOS

DYNAMICS_TOPICS = {"/joint_states": JointState, "/right_foot_wrench": WrenchStamped,
                   "/left_foot_wrench": WrenchStamped, "/zmp": PointStamped, "/zmp_kinematic": PointStamped}
FEEDBACK_TOPIC = "/optimize_gait/_action/feedback"
FEEDBACK_TYPE = "heeltoe_msgs/action/OptimizeGait_FeedbackMessage"
CONTROLLER_TOPIC = "/joint_trajectory_controller/joint_trajectory"
EVERY_SAMPLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
"""The test's own check subscriptions keep every sample, as the recorder's do: with SAMPLE_QOS's
100-sample history a test process starved of CPU (other tests running beside it) lost the oldest
samples of a 200 Hz burst before it took them, and the count below failed."""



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
    """(topic, log time ns, decoded message) of every file of the bag, decoded by mcap + mcap_ros2."""
    decoded = []
    for mcap_file in listed_files(recording):
        with open(mcap_file, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, value in reader.iter_decoded_messages(topics=topics, log_time_order=True):
                decoded.append((channel.topic, message.log_time, value))
    return decoded


def mcap_raw(recording: Path, topic: str) -> list[bytes]:
    """The stored bytes of ``topic`` as mcap reads them, undecoded."""
    raw = []
    for mcap_file in listed_files(recording):
        with open(mcap_file, "rb") as stream:
            raw += [bytes(message.data) for _, _, message in make_reader(stream).iter_messages(topics=[topic])]
    return raw


def channel_type_hashes(recording: Path) -> dict[str, set[str]]:
    """topic -> the ``topic_type_hash`` of its channel in every MCAP file of the bag."""
    hashes: dict[str, set[str]] = {}
    for mcap_file in listed_files(recording):
        with open(mcap_file, "rb") as stream:
            for channel in make_reader(stream).get_summary().channels.values():
                hashes.setdefault(channel.topic, set()).add(channel.metadata["topic_type_hash"])
    return hashes


def publisher_type_hashes(ros_node, topics) -> dict[str, str]:
    """topic -> the type hash its publishers announce in the ROS graph (what ``ros2 bag record`` stores)."""
    found = {}
    for topic in topics:
        hashes = {str(info.topic_type_hash) for info in ros_node.get_publishers_info_by_topic(topic)}
        assert len(hashes) == 1 and next(iter(hashes)).startswith("RIHS01_"), (topic, hashes)
        found[topic] = hashes.pop()
    return found


@pytest.mark.slow  # a recorded playback, read twice and drawn (GIF)
def test_planned_run_is_recorded_read_back_and_drawn(start_node, ros_node, call_service, spin_until, tmp_path):
    recording = tmp_path / "recording"
    received = {topic: [] for topic in DYNAMICS_TOPICS}
    subscriptions = [ros_node.create_subscription(kind, topic, received[topic].append, EVERY_SAMPLE_QOS)
                     for topic, kind in DYNAMICS_TOPICS.items()]
    # Small split files, so the run spans several and the readers must join them.
    recorder = start_node("heeltoe_recording", "recorder_node", services=["/recorder_status"],
                          parameters={"output_dir": str(recording), "segment_megabytes": 0.1, "status_seconds": 0.2})
    wait_for_recorder(spin_until, ros_node, ["/planned_gait", *DYNAMICS_TOPICS])
    start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])
    start_node("heeltoe_planner", "planner_node", services=["/plan_gait"], parameters={"publish_default_plan": False})
    wait_until_recorder_hears(call_service, ["/planned_gait", *DYNAMICS_TOPICS, "/walk_markers"])
    announced = publisher_type_hashes(ros_node, ["/planned_gait", *DYNAMICS_TOPICS])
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
    wanted = ["/planned_gait 1,", *(f"{topic} {count}," for topic in [*DYNAMICS_TOPICS, "/walk_markers"])]
    deadline = time.monotonic() + 20
    while not all(text in recorder.log() for text in wanted) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert recorder.stop() == 0, recorder.log()
    assert "closed" in recorder.log()

    files = listed_files(recording)
    assert len(files) >= 2 and not unfinished_files(recording)
    assert sorted(p.name for p in recording.iterdir()) == sorted(["metadata.yaml", *(p.name for p in files)])
    assert [p.name for p in files] == [f"recording_{i}.mcap" for i in range(len(files))]
    info = read_metadata(recording)
    assert info["ros_distro"] == "jazzy" and info["storage_identifier"] == "mcap"
    # planned_gait and robot_description once each; per sample the five dynamics topics and walk_markers
    assert sum(entry["message_count"] for entry in info["files"]) == info["message_count"] == 2 + 6 * params.sample_count
    listed_hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
                     for t in info["topics_with_message_count"]}
    in_channels = channel_type_hashes(recording)
    for topic, announced_hash in announced.items():
        assert in_channels[topic] == {announced_hash} and listed_hashes[topic] == announced_hash, topic
    with Reader(recording) as reader:
        assert reader.message_count == info["message_count"]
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
    assert "no finished bag files" in error and len(error.strip().splitlines()) == 1


@pytest.mark.parametrize("storage, stop_signal", [("mcap", signal.SIGTERM), ("sqlite3", signal.SIGINT)])
def test_feedback_trajectory_and_empty_effort_survive_either_storage_and_signal(
        start_node, ros_node, call_service, spin_until, tmp_path, storage, stop_signal):
    recording = tmp_path / "recording"
    recorder = start_node("heeltoe_recording", "recorder_node", services=["/recorder_status"],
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
    announced = publisher_type_hashes(ros_node, publishers)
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

    # The feedback's stored ros2msg definition names its nested type heeltoe_msgs/msg/OptimizeGait_Feedback
    # (the text form cannot say action/): its hash is that of the stored definition, which readers check.
    typestore = recording_typestore(recording)
    expected = dict(announced, **{FEEDBACK_TOPIC: typestore.hash_rihs01(FEEDBACK_TYPE)})
    assert expected[FEEDBACK_TOPIC] != announced[FEEDBACK_TOPIC]
    info = read_metadata(recording)
    assert {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
            for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] in publishers} == expected
    with AnyReader([recording]) as reader:  # checks every stored hash against the stored definition
        assert {c.topic for c in reader.connections} >= set(publishers)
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
        assert {topic: hashes for topic, hashes in channel_type_hashes(recording).items() if topic in publishers} == \
            {topic: {stored_hash} for topic, stored_hash in expected.items()}


FILE_SIZE_LIMIT = 300_000
"""bytes: RLIMIT_FSIZE set on the running recorder; a file of one 40 kB message fits, one of 400 kB does not."""


def test_file_size_limit_stops_recording_keeps_the_node_and_its_finished_files(
        start_node, ros_node, call_service, spin_until, tmp_path):
    """The kernel refuses to grow a file past RLIMIT_FSIZE (EFBIG), as a full disk refuses (ENOSPC)."""
    recording = tmp_path / "recording"
    recorder = start_node("heeltoe_recording", "recorder_node", services=["/recorder_status"],
                          parameters={"output_dir": str(recording), "segment_megabytes": 0.01, "status_seconds": 0.2})
    resource.prlimit(recorder.process.pid, resource.RLIMIT_FSIZE, (FILE_SIZE_LIMIT, FILE_SIZE_LIMIT))
    publisher = ros_node.create_publisher(JointState, "/joint_states", SAMPLE_QOS)
    assert spin_until(lambda: publisher.get_subscription_count() > 0, 10)
    wait_until_recorder_hears(call_service, ["/joint_states"])
    small = 5000  # float64 positions: 40 kB, one file each (splits after 10 kB)
    for index in range(3):
        publisher.publish(JointState(name=["right_hip_pitch"], position=[float(index)] * small))
    deadline = time.monotonic() + 20
    while recorder_status(call_service)["recorded"]["/joint_states"] < 3 and time.monotonic() < deadline:
        time.sleep(0.1)
    publisher.publish(JointState(name=["right_hip_pitch"], position=[3.0] * 50_000))  # 400 kB: over the limit
    deadline = time.monotonic() + 20
    while "recording stopped" not in recorder.log() and time.monotonic() < deadline:
        time.sleep(0.1)
    response = call_service(Trigger, "/recorder_status", Trigger.Request(), retries=2)
    status = json.loads(response.message)
    assert not response.success and "File too large" in status["stopped"], recorder.log()
    assert "3 finished file(s) kept" in status["stopped"] and recorder.running
    publisher.publish(JointState(name=["right_hip_pitch"], position=[4.0]))  # ignored, the node stays up
    assert json.loads(call_service(Trigger, "/recorder_status", Trigger.Request(), retries=2).message)[
        "recorded"]["/joint_states"] == 3
    assert sum("recording stopped" in line for line in recorder.log().splitlines()) == 1  # one clear line
    ros_node.destroy_publisher(publisher)
    assert recorder.stop() == 0, recorder.log()
    typestore = recording_typestore(recording)
    states = [typestore.deserialize_cdr(m.data, m.msgtype) for m in read_recording(recording, ["/joint_states"])]
    assert [s.position[0] for s in states] == [0.0, 1.0, 2.0] and all(len(s.position) == small for s in states)
