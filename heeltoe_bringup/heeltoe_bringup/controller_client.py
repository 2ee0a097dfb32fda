"""The main job's sample controller client: it asks the pattern server for a pattern and for a front
member, and checks the JointTrajectory it receives."""

from __future__ import annotations

import threading
import time

from heeltoe_bringup.pattern_checks import physics_check_of
from heeltoe_bringup.run_settings import SERVICE_WAIT, RunSettings, say
from heeltoe_optimizer.evaluation import Constraints
from heeltoe_patterns.pattern_store import FrontSelection, Objective

FRONT_REQUEST_MARGIN = 0.020
"""m: the sample controller's front request, "least energy with a margin of at least this"."""


def request_from_front(client_node, settings: RunSettings) -> dict:
    """The sample controller asks the stored fronts for the least energy with a margin of at
    least FRONT_REQUEST_MARGIN at the served speed (the server selects among members whose
    complete walk passed the physics check)."""
    from heeltoe_msgs.srv import GetPattern
    from heeltoe_optimizer.ros.service_client import ServiceClient

    client = ServiceClient(client_node, GetPattern, "get_pattern")
    asked = (f"least energy with margin >= {1000 * FRONT_REQUEST_MARGIN:.0f} mm at "
             f"{3.6 * settings.served_speed:.2f} km/h")
    try:
        response = client.call(GetPattern.Request(speed=settings.served_speed, selection=str(FrontSelection.LEAST_ENERGY),
                                                  min_margin=FRONT_REQUEST_MARGIN,
                                                  allow_unrealisable=settings.constraints == Constraints.PAPER),
                              SERVICE_WAIT)
    finally:
        client.destroy()
    if not response.success:
        say(f"controller client: front request ({asked}) refused: {response.message}")
        return {"asked": asked, "success": False, "message": response.message}
    metrics = response.pattern.metrics
    say(f"controller client: front request ({asked}): {response.message}, {metrics.energy_per_metre:.2f} J/m, "
        f"margin {1000 * metrics.stability_margin:.1f} mm")
    return {"asked": asked, "success": True, "message": response.message, "front_id": response.front_id,
            "energy_per_metre": metrics.energy_per_metre, "stability_margin_mm": 1000 * metrics.stability_margin,
            "realisable": metrics.realisable}


def serve_to_controller(client_node, settings: RunSettings) -> dict:
    """A sample controller client: request a pattern, receive the JointTrajectory, check it."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory

    from heeltoe_msgs.srv import GetPattern
    from heeltoe_optimizer.ros.service_client import ServiceClient
    from heeltoe_patterns.controller_trajectory import controller_rejection, sender_problems

    received: list[JointTrajectory] = []
    arrived = threading.Event()

    def on_trajectory(message: JointTrajectory) -> None:
        received.append(message)
        arrived.set()

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    subscription = client_node.create_subscription(
        JointTrajectory, "joint_trajectory_controller/joint_trajectory", on_trajectory, qos)
    client = ServiceClient(client_node, GetPattern, "get_pattern")
    try:
        deadline = time.monotonic() + 10
        while not client_node.count_publishers(subscription.topic_name) and time.monotonic() < deadline:
            time.sleep(0.1)  # the one-shot trajectory is volatile: wait until the server's publisher is known
        time.sleep(0.2)
        allow_unrealisable = settings.constraints == Constraints.PAPER
        response = client.call(GetPattern.Request(speed=settings.served_speed, objective=Objective.MIN_ENERGY,
                                                  allow_unrealisable=allow_unrealisable), SERVICE_WAIT)
        verified = response.success
        if not response.success and "physics check" in response.message:
            say(f"controller client: {response.message}; asking again with allow_unverified, for the report")
            response = client.call(GetPattern.Request(speed=settings.served_speed, objective=Objective.MIN_ENERGY,
                                                      allow_unrealisable=allow_unrealisable, allow_unverified=True),
                                   SERVICE_WAIT)
        if not response.success:
            raise RuntimeError(f"get_pattern failed: {response.message}")
        if not arrived.wait(10):
            raise RuntimeError("the controller received no trajectory")
        trajectory = received[0]
        rejection = controller_rejection(trajectory) or sender_problems(trajectory) or standing_problem(trajectory)
        say(f"controller client: received {len(trajectory.points)} points for {len(trajectory.joint_names)} joints; "
            + ("accepted by the joint_trajectory_controller rules, from standing to standing" if not rejection
               else f"REJECTED: {rejection}"))
        physics = physics_check_of(response.pattern)
        say(f"controller client: the served walk in MuJoCo: {physics['summary']}")
        return {"speed": settings.served_speed, "points": len(trajectory.points), "exact": response.exact,
                "accepted": not rejection, "rejection": rejection, "verified": verified, "physics": physics,
                "pattern": response.pattern}
    finally:
        client_node.destroy_subscription(subscription)
        client.destroy()


def standing_problem(trajectory) -> str:
    """'' if the trajectory starts and ends with every joint exactly at rest, else why not."""
    for which, point in (("first", trajectory.points[0]), ("last", trajectory.points[-1])):
        if any(point.velocities) or any(point.accelerations):
            return f"the {which} point is not at rest"
    return ""
