"""Benchmark of the pattern server over DDS on loopback: get_pattern throughput and latency.

    source scripts/env.sh && python bench/bench_server.py [--requests 200] [--speed 0.3]

Builds a temporary store with planned Table 3 cycles at two speeds, starts the
installed ``pattern_server_node`` as a subprocess in a ROS domain of its own
(loopback only, via heeltoe_ros.ros_environment), then sends ``--requests``
sequential get_pattern calls (each with a deadline) and prints requests per second
and the median and p99 round-trip latency (ms). ``--speed`` between the stored
speeds measures the nearest-pattern path.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from heeltoe_ros.ros_environment import apply_to_this_process

REPO = Path(__file__).resolve().parents[1]
SERVER = REPO / "ros2_ws" / "install" / "heeltoe_patterns" / "lib" / "heeltoe_patterns" / "pattern_server_node"
STORED_SPEEDS = (0.25, 0.35)
"""m/s of the benchmark store's min_energy patterns."""
CALL_TIMEOUT = 10.0
"""s: deadline of one get_pattern call."""


def build_store(path: Path, sample_rate: float) -> int:
    """A store with a planned cycle per stored speed; returns the samples per cycle of the first."""
    from heeltoe_patterns.pattern_store import PatternMetrics, PatternStore, Provenance, WalkingPattern
    from heeltoe_planner.gait import plan_cycle
    from heeltoe_planner.gait_parameters import GaitParameters
    from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model

    model = load_robot_model()
    samples = 0
    with PatternStore(path, model.fingerprint) as store:
        for speed in STORED_SPEEDS:
            cycle = plan_cycle(GaitParameters(speed=speed, sample_rate=sample_rate), model)
            samples = samples or cycle.time.size
            peaks = dict.fromkeys(JOINT_NAMES, 0.0)
            store.put(WalkingPattern(
                model_fingerprint=model.fingerprint, objective="min_energy", speed=speed, parameters={},
                metrics=PatternMetrics(0.0, 0.0, peaks, peaks, True),
                arrays={"time": cycle.time, "q": cycle.q, "qd": cycle.qd, "qdd": cycle.qdd, "phase": cycle.phase},
                joint_names=JOINT_NAMES,
                provenance=Provenance("bench", 0, {}, "pseudoinverse")))
    return samples


def measure(requests: int, speed: float) -> tuple[list[float], int]:
    """Latencies (s) of ``requests`` sequential calls, and how many failed."""
    import rclpy

    from heeltoe_msgs.srv import GetPattern

    rclpy.init()
    node = rclpy.create_node("bench_server_client")
    client = node.create_client(GetPattern, "/get_pattern")
    try:
        if not client.wait_for_service(timeout_sec=30.0):
            raise RuntimeError("get_pattern did not appear within 30 s")
        latencies, failures = [], 0
        for index in range(requests + 5):  # the first 5 warm up
            start = time.perf_counter()
            future = client.call_async(GetPattern.Request(speed=speed, objective="min_energy", allow_unverified=True))
            rclpy.spin_until_future_complete(node, future, timeout_sec=CALL_TIMEOUT)
            if not future.done():
                future.cancel()
                client.remove_pending_request(future)
                raise RuntimeError(f"get_pattern did not answer within {CALL_TIMEOUT} s")
            elapsed = time.perf_counter() - start
            if index >= 5:
                latencies.append(elapsed)
                failures += not future.result().success
        return latencies, failures
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=200, help="timed requests (after 5 warm-up ones)")
    parser.add_argument("--speed", type=float, default=STORED_SPEEDS[0], help="requested speed, m/s")
    parser.add_argument("--sample-rate", type=float, default=200.0, help="Hz of the stored cycles")
    parser.add_argument("--controller-output", choices=("none", "once"), default="none",
                        help="also publish each served pattern to the controller topic")
    arguments = parser.parse_args(argv)
    domain = apply_to_this_process()
    with tempfile.TemporaryDirectory(prefix="bench_server_") as folder:
        store = Path(folder) / "patterns.sqlite3"
        samples = build_store(store, arguments.sample_rate)
        os.environ["ROS_LOG_DIR"] = folder
        with open(Path(folder) / "server.log", "w") as log:
            server = subprocess.Popen(
                [str(SERVER), "--ros-args", "-p", f"store_path:={store}",
                 "-p", f"controller_output:={arguments.controller_output}"],
                stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ), start_new_session=True)
        try:
            latencies, failures = measure(arguments.requests, arguments.speed)
        except RuntimeError as error:
            print(f"bench_server: {error}; server log:\n{(Path(folder) / 'server.log').read_text()}", file=sys.stderr)
            return 1
        finally:
            server.send_signal(signal.SIGINT)
            try:
                server.wait(10)
            except subprocess.TimeoutExpired:
                server.kill()
    times = np.array(latencies)
    print(f"get_pattern over DDS on loopback (domain {domain}), {samples}-sample cycle, "
          f"speed {arguments.speed} m/s, controller output {arguments.controller_output}:")
    print(f"  {len(times)} sequential requests, {failures} failed")
    print(f"  throughput {len(times) / times.sum():.1f} requests/s")
    print(f"  latency median {1e3 * np.median(times):.2f} ms, p99 {1e3 * np.percentile(times, 99):.2f} ms")
    return 0 if failures == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
