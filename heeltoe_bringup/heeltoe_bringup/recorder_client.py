"""The main job's recorder client: wait until the recorder hears the suite, and record the served gait's dynamics."""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING

from heeltoe_bringup.run_settings import SERVICE_WAIT, say

if TYPE_CHECKING:  # rclpy is imported only once the run's ROS environment is set
    from heeltoe_optimizer.ros.service_client import ServiceClient


FEEDBACK_TOPIC = "/optimize_gait/_action/feedback"


SAMPLE_TOPICS = ("/joint_states", "/right_foot_wrench", "/left_foot_wrench", "/zmp", "/zmp_kinematic")


def recorder_status(status: ServiceClient) -> dict[str, dict[str, int]]:
    """The recorder's ``recorder_status``: {"recorded": {topic: n}, "publishers": {topic: n}}.

    A std_srvs Trigger has no handshake request, but this one has no side effect: it is
    simply asked again after a missed deadline."""
    from std_srvs.srv import Trigger

    return json.loads(status.call(Trigger.Request(), 10, retries=2).message)


def recorder_status_client(client_node) -> ServiceClient:
    from std_srvs.srv import Trigger

    from heeltoe_optimizer.ros.service_client import ServiceClient

    return ServiceClient(client_node, Trigger, "recorder_status")


def wait_until_recorder_hears(client_node, topics: tuple[str, ...]) -> None:
    """Block until the recorder has discovered a publisher on each of ``topics``.

    Discovery is per process: the suite seeing a publisher says nothing of the recorder,
    and what is published before the recorder matches it is lost to the bag.  The other
    direction, the optimiser discovering the recorder, is the optimiser's own
    ``feedback_subscribers`` wait (set in ``node_parameters``).
    """
    status = recorder_status_client(client_node)
    try:
        deadline = time.monotonic() + SERVICE_WAIT
        while True:
            publishers = recorder_status(status)["publishers"]
            deaf = [topic for topic in topics if not publishers.get(topic)]
            if not deaf:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"the recorder discovered no publisher on {deaf} within {SERVICE_WAIT} s")
            time.sleep(0.05)
    finally:
        status.destroy()


def record_best_gait(client_node, pattern) -> None:
    """Plan the served gait once more, and wait until its dynamics samples are all in the bag.

    The planner publishes the plan, the dynamics node publishes every sample's joint
    state, foot wrenches and ZMPs, and the recorder's ``recorder_status`` says how many
    of each it has written.
    """
    from heeltoe_msgs.srv import PlanGait
    from heeltoe_optimizer.ros.service_client import ServiceClient

    planner = ServiceClient(client_node, PlanGait, "plan_gait")
    status = recorder_status_client(client_node)
    try:
        before = recorder_status(status)["recorded"]
        response = planner.call(PlanGait.Request(parameters=pattern.parameters), SERVICE_WAIT)
        if not response.success:
            raise RuntimeError(f"re-planning the served gait failed: {response.message}")
        samples = len(response.pattern.joint_trajectory.points)
        deadline = time.monotonic() + 60
        while True:
            counts = recorder_status(status)["recorded"]
            recorded = min(counts.get(topic, 0) - before.get(topic, 0) for topic in SAMPLE_TOPICS)
            if recorded >= samples:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"the recorder wrote {recorded} of {samples} samples of the served gait")
            time.sleep(0.2)
        say(f"recorded the served gait's dynamics: {samples} samples on each of {len(SAMPLE_TOPICS)} topics")
    finally:
        planner.destroy()
        status.destroy()
