"""heeltoe_msgs over real DDS: a topic round trip, a service call, and the action's types."""

import math
import time

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectoryPoint

from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.msg import GaitParameters, GaitPattern
from heeltoe_msgs.srv import GetPattern, PlanGait


def sample_pattern() -> GaitPattern:
    pattern = GaitPattern()
    pattern.parameters = GaitParameters(speed=1 / 3.6, step_length=0.4, q_ff=math.radians(10),
                                        q_fb=math.radians(10), sample_rate=200.0)
    pattern.joint_trajectory.joint_names = ["right_hip_pitch", "right_knee_pitch"]
    for k in range(3):
        point = JointTrajectoryPoint(positions=[0.1 * k, 0.2 * k], velocities=[1.0, 2.0],
                                     accelerations=[0.0, -1.0])
        point.time_from_start.nanosec = 5_000_000 * k
        pattern.joint_trajectory.points.append(point)
    pattern.right_foot_phase = [GaitPattern.PHASE_FLAT, GaitPattern.PHASE_TOE, GaitPattern.PHASE_SWING]
    pattern.metrics.infeasibility_reasons = ["knee angle 3.1 deg below 5 deg"]
    pattern.robot_model_fingerprint = "ab" * 32
    return pattern


def test_gait_pattern_round_trips_through_a_topic(executor_with):
    add, thread = executor_with
    publisher_node, subscriber_node = add("pattern_pub"), add("pattern_sub")
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher = publisher_node.create_publisher(GaitPattern, "pattern_round_trip", qos)
    sent = sample_pattern()
    publisher.publish(sent)  # published before the subscriber exists: transient local keeps it
    received = []
    subscriber_node.create_subscription(GaitPattern, "pattern_round_trip", received.append, qos)
    thread.start()
    deadline = time.monotonic() + 10
    while not received and time.monotonic() < deadline:
        time.sleep(0.05)
    assert received, "no GaitPattern arrived over DDS"
    assert received[0] == sent


def test_service_call_round_trips(executor_with, call_service):
    add, thread = executor_with
    server = add("pattern_server_stub")

    def handle(request, response):
        response.success = request.objective == "min_energy"
        response.message = f"speed {request.speed:.3f} m/s"
        response.pattern = sample_pattern()
        return response

    server.create_service(GetPattern, "get_pattern_round_trip", handle)
    thread.start()
    response = call_service(GetPattern, "get_pattern_round_trip",
                            GetPattern.Request(speed=0.25, objective="min_energy"))
    assert response.success and response.message == "speed 0.250 m/s"
    assert response.pattern == sample_pattern()


def test_plan_and_action_types_have_their_fields():
    request = PlanGait.Request(parameters=GaitParameters(speed=0.3))
    assert request.parameters.speed == 0.3
    goal = OptimizeGait.Goal(speed=0.3, objective="max_stability", seed=7)
    feedback = OptimizeGait.Feedback(generation=3, best_fitness=-1.0, evaluations_per_second=50.0)
    result = OptimizeGait.Result(success=True, generations=3)
    assert (goal.seed, feedback.generation, result.generations) == (7, 3, 3)
