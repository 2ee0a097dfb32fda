"""The QoS profiles heeltoe's nodes, clients and recorder share: one home, so that a
subscriber (the recorder, a test, a robot's controller) uses what the publisher offers.

Every profile here is reliable; depths are message counts.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATEST_PLAN_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""A subscriber that joins late still receives the latest plan."""

SAMPLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
"""Reliable with a bounded history (0.5 s at 200 Hz): a subscriber that falls further
behind loses its oldest samples instead of filling the publisher's resources."""

ROBOT_DESCRIPTION_QOS = LATEST_PLAN_QOS
"""Reliable, transient local, depth 1: as robot_state_publisher offers ``robot_description``."""

CONTROLLER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
"""What joint_trajectory_controller's ``~/joint_trajectory`` subscription expects (reliable, volatile)."""

ACTION_FEEDBACK_QOS = QoSProfile(depth=10)
"""rclpy's ActionServer default feedback QoS (reliable, volatile, keep last 10)."""


def request_queue_qos(depth: int) -> QoSProfile:
    """Reliable, the last ``depth`` requests kept: the default service QoS keeps only 10, so a
    controller's burst (e.g. 100 requests per second) would lose requests silently, and
    KEEP_ALL lets an overload queue requests without bound.  Clients that send bursts
    should keep that many responses too."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE)


REQUEST_QUEUE_QOS = request_queue_qos(200)
"""What a client sending bursts should use for its responses (and the server's default depth)."""
