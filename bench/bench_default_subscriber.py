"""Samples a default subscriber receives from the dynamics node, per topic.

Starts the installed planner and dynamics nodes, subscribes to every per-sample topic
the way a plain ``ros2 topic echo`` of a reliable topic does (rclpy's default QoS:
reliable, volatile, keep last 10, one callback per message), plans ``--gaits`` gaits one
after the other and prints, per topic, how many of the planned samples arrived and
whether their stamps increase.  Run it against another build (e.g. an older checkout's
environment) for a before/after figure:

    source scripts/env.sh && python bench/bench_default_subscriber.py --gaits 3
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from pathlib import Path

from heeltoe_ros.ros_environment import apply_to_this_process

TOPICS = ("/joint_states", "/right_foot_wrench", "/left_foot_wrench", "/zmp", "/zmp_kinematic")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaits", type=int, default=3)
    parser.add_argument("--topics", nargs="+", default=list(TOPICS), choices=TOPICS,
                        help="topics to subscribe to (one rclpy node takes them all)")
    parser.add_argument("--playback-rate", type=float, help="the dynamics node's playback_rate (default: its own)")
    arguments = parser.parse_args()
    apply_to_this_process()
    import rclpy
    from geometry_msgs.msg import PointStamped, WrenchStamped
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    from heeltoe_msgs.srv import PlanGait
    from heeltoe_planner.gait_parameters import GaitParameters
    from heeltoe_planner.ros.messages import parameters_to_message
    from heeltoe_ros.node_processes import NodeProcess, wait_for_services

    kinds = {"/joint_states": JointState, "/right_foot_wrench": WrenchStamped, "/left_foot_wrench": WrenchStamped,
             "/zmp": PointStamped, "/zmp_kinematic": PointStamped}
    logs = Path(tempfile.mkdtemp(prefix="bench_default_subscriber_"))
    processes = [NodeProcess.start("heeltoe_planner", "planner_node", logs / "planner.log",
                                   ["--ros-args", "-p", "publish_default_plan:=false"]),
                 NodeProcess.start("heeltoe_dynamics", "dynamics_node", logs / "dynamics.log",
                                   [] if arguments.playback_rate is None
                                   else ["--ros-args", "-p", f"playback_rate:={arguments.playback_rate}"])]
    rclpy.init()
    node = rclpy.create_node("bench_default_subscriber")
    topics = tuple(arguments.topics)
    stamps: dict[str, list[int]] = {topic: [] for topic in topics}
    def stamp_recorder(topic: str):
        def record(message) -> None:
            stamps[topic].append(message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec)
        return record

    for topic in topics:
        node.create_subscription(kinds[topic], topic, stamp_recorder(topic), QoSProfile(depth=10))
    try:
        missing = wait_for_services(node, ["/plan_gait", "/compute_dynamics"], 60)
        if missing:
            raise SystemExit(f"nodes did not start: {missing}; logs in {logs}")
        deadline = time.monotonic() + 10
        while not all(node.count_publishers(t) for t in topics) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        client = node.create_client(PlanGait, "/plan_gait")
        expected = 0
        started = time.monotonic()
        for index in range(arguments.gaits):
            params = GaitParameters(speed=(1.0 + 0.1 * index) / 3.6)
            future = client.call_async(PlanGait.Request(parameters=parameters_to_message(params)))
            rclpy.spin_until_future_complete(node, future, timeout_sec=30)
            if not (future.done() and future.result().success):
                raise SystemExit(f"plan_gait failed; logs in {logs}")
            expected += params.sample_count
            before = sum(len(v) for v in stamps.values())
            first_deadline = time.monotonic() + 60  # the first plan may wait for generated dynamics code
            while sum(len(v) for v in stamps.values()) == before and time.monotonic() < first_deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            quiet_since, last = time.monotonic(), -1
            while time.monotonic() - quiet_since < 2.0:  # then until nothing arrived for 2 s
                rclpy.spin_once(node, timeout_sec=0.05)
                total = sum(len(v) for v in stamps.values())
                if total != last:
                    quiet_since, last = time.monotonic(), total
        elapsed = time.monotonic() - started
        print(f"{arguments.gaits} planned gaits, {expected} samples each topic, {elapsed:.1f} s")
        for topic in topics:
            received = stamps[topic]
            increasing = all(b > a for a, b in itertools.pairwise(received))
            gaps = [(a, b) for a, b in itertools.pairwise(received) if b - a > 1.5 * min(
                (y - x for x, y in itertools.pairwise(received) if y > x), default=0)]
            print(f"  {topic:20s} gaps (ns after the first stamp): "
                  f"{[(a - received[0], b - received[0]) for a, b in gaps][:6]}")
            print(f"  {topic:20s} received {len(received):5d} of {expected} "
                  f"({100 * len(received) / expected:5.1f} %), stamps strictly increasing: {increasing}, "
                  f"first stamp {received[0] * 1e-9 if received else float('nan'):.3f} s")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for process in processes:
            process.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
