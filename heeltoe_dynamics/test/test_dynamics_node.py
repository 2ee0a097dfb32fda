"""The dynamics node over real DDS: every sample of a planned cycle, paced in ROS time; lagging
subscribers; malformed input."""

import copy
import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_msgs.srv import ComputeDynamics, PlanGait
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, default_urdf_path, load_robot_model
from heeltoe_planner.ros.messages import cycle_to_sampled_message, parameters_to_message
from heeltoe_ros.qos import ROBOT_DESCRIPTION_QOS
from heeltoe_testing.default_subscriber import DefaultSubscriber

TOPICS = {"/joint_states": JointState, "/right_foot_wrench": WrenchStamped, "/left_foot_wrench": WrenchStamped,
          "/zmp": PointStamped, "/zmp_kinematic": PointStamped}


@pytest.fixture
def dynamics(shared_node):
    """One dynamics node for the tests that only send it bad and good requests."""
    return shared_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])


def receive_a_plan(call_service, spin_until, topics, params, directory):
    """Subscribe to ``topics`` at default QoS from a process of their own, plan ``params``;
    every message received per topic."""
    kinds = {**TOPICS, "/walk_markers": MarkerArray}
    subscriber = DefaultSubscriber({topic: kinds[topic] for topic in topics}, directory)
    try:
        assert spin_until(subscriber.matched, 20)  # the child is up, subscribed and matched
        spin_until(lambda: False, 0.5)  # the publishers' side of the match, which no one here can see
        response = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(params)))
        assert response.success, response.message
        spin_until(lambda: all(subscriber.count(t) >= params.sample_count for t in topics), 60)
        spin_until(lambda: False, 0.5)  # nothing more arrives
    finally:
        subscriber.stop()
    return {topic: subscriber.messages(topic) for topic in topics}


def ros_nanoseconds(message) -> int:
    """The header stamp as integer ns (a float of seconds since 1970 resolves only 0.2 us)."""
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


SAMPLE_RATE = 50.0
"""Hz of the gaits whose every sample is counted: a quarter of the default 200 Hz, with the
playback rate four times higher, so the same messages per second arrive as at 200 Hz and a
tenth of real time, in a quarter of the time (every sample arriving does not depend on how many)."""
PLAYBACK_RATE = 0.4
"""The tests' playback rate.  A default subscriber's queue holds 10 messages, 50 ms of samples
at the real-time 200 Hz; this one Python process takes six topics (1200 messages/s at
real time) and, on a shared 2-core machine, was seen to stall for over 200 ms (at a quarter
of real time it lost 11 consecutive samples of 480).  At 20 messages per second and topic
(SAMPLE_RATE * PLAYBACK_RATE, a tenth of the real-time 200 Hz) it has 0.5 s of slack."""


@pytest.mark.slow  # two slowed-down playbacks
def test_a_default_subscriber_receives_every_sample_in_ros_time(start_node, ros_node, call_service, spin_until,
                                                                tmp_path):
    node = start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"],
                      parameters={"playback_rate": PLAYBACK_RATE})
    start_node("heeltoe_planner", "planner_node", services=["/plan_gait"],
               parameters={"publish_default_plan": False})
    params = GaitParameters(speed=2.0 / 3.6, sample_rate=SAMPLE_RATE)
    count = params.sample_count
    requested = ros_node.get_clock().now().nanoseconds
    received = receive_a_plan(call_service, spin_until, [*TOPICS, "/walk_markers"], params,
                              tmp_path / "first")
    assert node.process.poll() is None
    stamps = np.array([ros_nanoseconds(s) for s in received["/joint_states"]])
    step = np.diff(stamps).min() if len(stamps) > 1 else 0
    assert {topic: len(messages) for topic, messages in received.items()} == {topic: count for topic in received}, \
        f"gaps after samples {np.flatnonzero(np.diff(stamps) > 1.5 * step).tolist()} of {len(stamps)}"
    # ROS time: the playback starts after the request, and sample k is stamped start + t_k / rate.
    assert requested <= stamps[0] < requested + 10_000_000_000
    assert np.all(np.diff(stamps) > 0)
    cycle = plan_cycle(params, load_robot_model())
    np.testing.assert_allclose((stamps - stamps[0]) * 1e-9, (cycle.time - cycle.time[0]) / PLAYBACK_RATE, atol=8e-9)
    for topic in (*TOPICS, "/walk_markers"):
        stamped = [array.markers[0] if topic == "/walk_markers" else array for array in received[topic]]
        np.testing.assert_array_equal([ros_nanoseconds(m) for m in stamped], stamps, err_msg=topic)

    # The next plan continues after the last sample: stamps keep increasing from plan to plan.
    again = receive_a_plan(call_service, spin_until, ["/zmp"], params, tmp_path / "again")["/zmp"]
    assert len(again) == count and ros_nanoseconds(again[0]) > stamps[-1]
    expected = compute_dynamics(cycle, split="constrained")  # the node's default split (dynamics.yaml)
    states = received["/joint_states"]
    assert all(list(s.name) == list(JOINT_NAMES) for s in states)
    np.testing.assert_allclose(np.array([s.effort for s in states]), expected.tau, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(np.array([s.position for s in states]), cycle.q[:, :6])
    for side, index in (("right", 0), ("left", 1)):
        wrenches = received[f"/{side}_foot_wrench"]
        assert {w.header.frame_id for w in wrenches} == {f"{side}_sole"}
        # Turning the sole-frame force back to world axes gives the computed wrench.
        pitch = cycle.ankle[:, index, 2]
        fx = np.array([w.wrench.force.x for w in wrenches])
        fz = np.array([w.wrench.force.z for w in wrenches])
        world_fx = fx * np.cos(pitch) + fz * np.sin(pitch)
        world_fz = -fx * np.sin(pitch) + fz * np.cos(pitch)
        np.testing.assert_allclose(world_fx, expected.wrench[:, index, 0], atol=1e-6)
        np.testing.assert_allclose(world_fz, expected.wrench[:, index, 1], atol=1e-6)
    zmp = received["/zmp"]
    assert {p.header.frame_id for p in zmp} == {"world"}
    np.testing.assert_allclose([p.point.x for p in zmp], expected.zmp_reaction, atol=1e-9)
    np.testing.assert_allclose([p.point.x for p in received["/zmp_kinematic"]], expected.zmp_kinematic, atol=1e-6)

    # The markers: each leg's ankle where the planner put it (its own ankle trajectory, from
    # which the joints were solved), the ZMP sphere at the reaction ZMP, the support on the ground.
    markers = received["/walk_markers"]
    assert {m.header.frame_id for array in markers for m in array.markers} == {"world"}
    for index in (0, 1):
        ankles = np.array([[array.markers[index].points[2].x, array.markers[index].points[2].z] for array in markers])
        np.testing.assert_allclose(ankles, cycle.ankle[:, index, :2], atol=1e-9)
    np.testing.assert_allclose([array.markers[2].pose.position.x for array in markers], expected.zmp_reaction,
                               atol=1e-9)
    np.testing.assert_allclose([[p.x for p in array.markers[3].points] for array in markers],
                               expected.support_interval, atol=1e-9)


def set_playback_rate(call_service, rate: float) -> bool:
    request = SetParameters.Request(parameters=[Parameter("playback_rate", value=rate).to_parameter_msg()])
    return call_service(SetParameters, "/dynamics_node/set_parameters", request, retries=2).results[0].successful


STALLED_SUBSCRIBER = """
import sys, time
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import PointStamped, WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray
from visualization_msgs.msg import MarkerArray
rclpy.init()
node = rclpy.create_node("lagging_subscriber")
qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
counts = {}
def counter(topic):
    def count(message):
        counts[topic] = counts.get(topic, 0) + 1
    return count
for topic, kind in (("joint_states", JointState), ("right_foot_wrench", WrenchStamped),
                    ("left_foot_wrench", WrenchStamped), ("zmp", PointStamped), ("zmp_kinematic", PointStamped),
                    ("walk_markers", MarkerArray)):
    node.create_subscription(kind, topic, counter(topic), qos)
print("subscribed", flush=True)
if sys.argv[1] == "stall":
    time.sleep(3600)  # never takes a sample
else:
    rclpy.spin(node)  # takes everything until it is killed
"""


def start_subscriber_process(mode, tmp_path):
    """A separate process with reliable KEEP_ALL subscriptions on every sample topic."""
    import subprocess
    import sys

    log = open(tmp_path / f"subscriber_{mode}.log", "w")  # noqa: SIM115 - the subprocess outlives this function
    process = subprocess.Popen([sys.executable, "-c", STALLED_SUBSCRIBER, mode], stdout=log, stderr=subprocess.STDOUT)
    return process


def quiet_for(count, seconds: float):
    """A condition that holds once ``count()`` has not grown for ``seconds``."""
    last = [count(), time.monotonic()]

    def quiet() -> bool:
        if count() != last[0]:
            last[:] = [count(), time.monotonic()]
        return time.monotonic() - last[1] >= seconds
    return quiet


def plan_and_count(call_service, spin_until, params, directory):
    """Plan ``params`` and count what a default subscriber (a process of its own) receives on /joint_states."""
    subscriber = DefaultSubscriber({"/joint_states": JointState}, directory)
    try:
        assert spin_until(subscriber.matched, 20)  # the child is up, subscribed and matched
        spin_until(lambda: False, 0.5)  # the publisher's side of the match, which no one here can see
        # The plan before may still be playing (late, behind a stalled subscriber): its samples are
        # not this plan's, so count only after half a second without any.
        before = quiet_for(lambda: subscriber.count("/joint_states"), 0.5)
        assert spin_until(before, 60), f"{subscriber.count('/joint_states')} samples and still arriving"
        already = subscriber.count("/joint_states")
        response = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(params)))
        assert response.success, response.message
        spin_until(lambda: subscriber.count("/joint_states") - already >= params.sample_count, 30)
        spin_until(lambda: False, 0.5)  # nothing more arrives
    finally:
        subscriber.stop()
    return subscriber.count("/joint_states") - already


@pytest.mark.slow  # 25 plans behind a stalled subscriber, then a counted playback
@pytest.mark.parametrize("mode", ["stall", "kill"])
def test_a_lagging_or_vanished_subscriber_costs_only_its_own_samples(mode, start_node, ros_node, call_service,
                                                                     spin_until, tmp_path):
    """A reliable KEEP_ALL subscriber that takes nothing (issue 16: the node died after ~18 plans) or
    that is SIGKILLed mid-playback: the node keeps publishing, answers services, and a default
    subscriber still receives every sample of the next plan."""
    dynamics = start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"],
                          parameters={"playback_rate": 20.0})
    start_node("heeltoe_planner", "planner_node", services=["/plan_gait"], parameters={"publish_default_plan": False})
    subscriber = start_subscriber_process(mode, tmp_path)
    try:
        assert spin_until(lambda: ros_node.count_subscribers("/joint_states") >= 1, 20)
        gaits = [GaitParameters(speed=(0.8 + 0.05 * k) / 3.6) for k in range(25 if mode == "stall" else 3)]
        for index, params in enumerate(gaits):
            response = call_service(PlanGait, "/plan_gait",
                                    PlanGait.Request(parameters=parameters_to_message(params)))
            assert response.success, response.message
            if mode == "kill" and index == 1:
                spin_until(lambda: False, 0.05)  # mid-playback (a 20x playback lasts about 0.13 s)
                subscriber.kill()
            spin_until(lambda: False, params.cycle_period / 20.0 + 0.05)
        assert dynamics.process.poll() is None, dynamics.log()
        good = planned_cycle_message()
        answer = call_service(ComputeDynamics, "/compute_dynamics", ComputeDynamics.Request(cycles=[good]), timeout=30)
        assert answer.success and answer.computed[0]
        assert set_playback_rate(call_service, PLAYBACK_RATE)
        params = GaitParameters(speed=2.0 / 3.6, sample_rate=SAMPLE_RATE)
        assert plan_and_count(call_service, spin_until, params, tmp_path / "counted") == params.sample_count
        assert dynamics.process.poll() is None, dynamics.log()
    finally:
        subscriber.kill()
        subscriber.wait()


def planned_cycle_message():
    return cycle_to_sampled_message(plan_cycle(GaitParameters(), load_robot_model()))


def unknown_joint(cycle):
    cycle.coordinate_names[0] = "right_elbow"


def missing_joint(cycle):
    count = len(cycle.time)
    cycle.coordinate_names = cycle.coordinate_names[:5] + cycle.coordinate_names[6:]
    for field in ("positions", "velocities", "accelerations"):
        values = np.delete(np.reshape(getattr(cycle, field), (count, 9)), 5, axis=1)
        setattr(cycle, field, values.ravel())


def time_backwards(cycle):
    cycle.time[7] = 0.0


def not_a_number(cycle):
    cycle.positions[3 * 9 + 2] = math.nan


def too_few(cycle):
    cycle.time = cycle.time[:2]
    for field in ("positions", "velocities", "accelerations"):
        setattr(cycle, field, getattr(cycle, field)[:18])
    cycle.right_foot_phase = cycle.right_foot_phase[:2]
    cycle.left_foot_phase = cycle.left_foot_phase[:2]


def inconsistent_velocity(cycle):
    velocities = np.reshape(cycle.velocities, (-1, 9))
    velocities[:, 1] = 3.0 * velocities[:, 1] + 0.5
    cycle.velocities = velocities.ravel()


def foreign_model(cycle):
    cycle.robot_model_fingerprint = "0" * 64


MALFORMED = [
    (unknown_joint, "unknown joints ['right_elbow']"),
    (missing_joint, "missing joints ['left_ankle_pitch']"),
    (time_backwards, "time not strictly increasing at sample 7"),
    (not_a_number, "non-finite positions at sample 3"),
    (too_few, "2 samples"),
    (inconsistent_velocity, "velocities of right_knee_pitch disagree"),
    (foreign_model, "another robot model"),
]


def test_malformed_trajectories_are_rejected_and_the_node_keeps_serving(dynamics, call_service):
    good = planned_cycle_message()
    cycles = []
    for corrupt, _ in MALFORMED:
        cycle = copy.deepcopy(good)
        corrupt(cycle)
        cycles.append(cycle)
    response = call_service(ComputeDynamics, "/compute_dynamics",
                            ComputeDynamics.Request(cycles=[*cycles, good]), timeout=30)
    assert response.success
    for (_, reason), computed, message in zip(MALFORMED, response.computed, response.messages):
        assert not computed and reason in message, message
    assert response.computed[-1] and response.messages[-1] == ""
    # The node's default split, and the second step mirrored from the first as the node solves it.
    expected = compute_dynamics(plan_cycle(GaitParameters(), load_robot_model()), split="constrained", mirror_steps=True)
    np.testing.assert_array_equal(np.reshape(response.results[-1].effort, (-1, 6)), expected.tau)
    bad_split = call_service(ComputeDynamics, "/compute_dynamics",
                             ComputeDynamics.Request(cycles=[good], double_support_split="magic"))
    assert not bad_split.success and "double_support_split" in bad_split.message
    assert dynamics.process.poll() is None


def non_finite_time(value):
    def corrupt(cycle):
        time = np.array(cycle.time)
        time[4] = value
        cycle.time = time
    return corrupt


def test_non_finite_times_are_refused_naming_the_sample(dynamics, call_service):
    good = planned_cycle_message()
    cycles = []
    for value in (math.nan, math.inf, -math.inf):
        cycle = copy.deepcopy(good)
        non_finite_time(value)(cycle)
        cycles.append(cycle)
    response = call_service(ComputeDynamics, "/compute_dynamics", ComputeDynamics.Request(cycles=[*cycles, good]),
                            timeout=30)
    assert response.success and list(response.computed) == [False, False, False, True]
    assert all(message == "non-finite time at sample 4" for message in response.messages[:3]), response.messages
    assert dynamics.running


def test_the_robot_description_reaches_a_late_subscriber(dynamics, ros_node, spin_until):
    """The shared node published its description when it started, before this subscription."""
    received = []
    subscription = ros_node.create_subscription(String, "/robot_description", received.append, ROBOT_DESCRIPTION_QOS)
    spin_until(lambda: received, 10)
    ros_node.destroy_subscription(subscription)
    assert received and received[0].data == default_urdf_path().read_text()


def test_oversized_batches_are_refused_before_any_cycle_is_read(start_node, call_service):
    from heeltoe_msgs.msg import SampledCycle

    node = start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"], memory_limit=3 * 2**30)
    many = call_service(ComputeDynamics, "/compute_dynamics",
                        ComputeDynamics.Request(cycles=[SampledCycle() for _ in range(10_000)]), timeout=30)
    assert not many.success and "max_cycles_per_batch" in many.message and len(many.results) == 0
    long_cycle = SampledCycle(time=np.arange(600_000, dtype=float))  # 2 x 600,000 samples > 1,000,000
    heavy = call_service(ComputeDynamics, "/compute_dynamics",
                         ComputeDynamics.Request(cycles=[long_cycle, long_cycle]), timeout=30)
    assert not heavy.success and "max_samples_per_batch" in heavy.message
    huge_split = call_service(ComputeDynamics, "/compute_dynamics",
                              ComputeDynamics.Request(cycles=[], double_support_split="x" * 1_000_000))
    assert not huge_split.success and len(huge_split.message) < 300 and "1000000 characters" in huge_split.message
    good = call_service(ComputeDynamics, "/compute_dynamics", ComputeDynamics.Request(cycles=[planned_cycle_message()]))
    assert good.success and list(good.computed) == [True] and node.running
