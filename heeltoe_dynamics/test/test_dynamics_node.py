"""The dynamics node over real DDS: every sample of a planned cycle, and malformed input."""

import copy
import math

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, WrenchStamped
from sensor_msgs.msg import JointState

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_dynamics.dynamics_node import EVERY_SAMPLE_QOS
from heeltoe_msgs.srv import ComputeDynamics, PlanGait
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.messages import cycle_to_sampled_message, parameters_to_message
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model

TOPICS = {"/joint_states": JointState, "/right_foot_wrench": WrenchStamped, "/left_foot_wrench": WrenchStamped,
          "/zmp": PointStamped, "/zmp_kinematic": PointStamped}


@pytest.fixture
def dynamics(start_node):
    return start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])


def test_every_sample_is_published_with_names_and_frames(start_node, ros_node, call_service, spin_until):
    received = {topic: [] for topic in TOPICS}
    subscriptions = [ros_node.create_subscription(kind, topic, received[topic].append, EVERY_SAMPLE_QOS)
                     for topic, kind in TOPICS.items()]
    node = start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])
    assert spin_until(lambda: all(ros_node.count_publishers(t) for t in TOPICS), 10)
    start_node("heeltoe_planner", "planner_node", services=["/plan_gait"],
               parameters={"publish_default_plan": False})
    params = GaitParameters(speed=1.2 / 3.6)
    response = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(params)))
    assert response.success, response.message
    count = params.sample_count
    assert spin_until(lambda: all(len(v) >= count for v in received.values()), 30), \
        {t: len(v) for t, v in received.items()}
    for subscription in subscriptions:
        ros_node.destroy_subscription(subscription)
    assert node.process.poll() is None

    cycle = plan_cycle(params, load_robot_model())
    expected = compute_dynamics(cycle, split="constrained")  # the node's default split (dynamics.yaml)
    states = received["/joint_states"]
    assert len(states) == count and all(list(s.name) == list(JOINT_NAMES) for s in states)
    stamps = np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states])
    np.testing.assert_allclose(stamps, cycle.time, atol=1e-9)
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
    expected = compute_dynamics(plan_cycle(GaitParameters(), load_robot_model()), split="constrained")  # node default
    np.testing.assert_array_equal(np.reshape(response.results[-1].effort, (-1, 6)), expected.tau)
    bad_split = call_service(ComputeDynamics, "/compute_dynamics",
                             ComputeDynamics.Request(cycles=[good], double_support_split="magic"))
    assert not bad_split.success and "double_support_split" in bad_split.message
    assert dynamics.process.poll() is None
