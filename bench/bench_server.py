"""Benchmark of the pattern server over DDS on loopback: get_pattern throughput and latency.

    source scripts/env.sh && python bench/bench_server.py [--requests 200] [--speed 0.3]

Builds a temporary store with planned Table 3 cycles at two speeds, starts the
installed ``pattern_server_node`` as a subprocess in a ROS domain of its own
(loopback only, via heeltoe_ros.ros_environment), then sends ``--requests``
sequential get_pattern calls (each with a deadline) and prints requests per second
and the median and p99 round-trip latency (ms), with the server's answer cache off (the old
path, every request looked up, verified and built) and on, in the same run.  Before that, in
process: the handler's time per request both ways, and rclpy's serialisation and
deserialisation of the response, which every send and every receipt pays (rclpy has no
service call that sends an already serialised response).  ``--speed`` between the stored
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
PASSED_CHECKS = tuple({"kind": kind, "passed": True, "headroom": 0.01, "unit": unit, "first_time": None,
                       "detail": "benchmark"} for kind, unit in (("zmp_margin", "m"), ("contact_forces", "fraction"),
                                                                 ("joint_position", "rad")))
"""Stored as realisable and physics-checked (the figures are not the point) so that the
served path, not a refusal, is measured."""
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
                metrics=PatternMetrics(0.0, 0.0, peaks, peaks, True, realisable=True, checks=PASSED_CHECKS,
                                       physics={"passed": True, "reason": ""}),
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


def per_call_ms(call, repeats: int) -> float:
    """Mean ms of ``call()`` over ``repeats`` calls, after one warm-up call."""
    call()
    start = time.perf_counter()
    for _ in range(repeats):
        call()
    return 1e3 * (time.perf_counter() - start) / repeats


def in_process_breakdown(store: Path, speed: float, repeats: int = 100) -> dict[str, float]:
    """ms per request of the server's handler (answer cache off and on) and of rclpy's conversion
    of its response to and from the wire format, which each send and each receipt pays."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message, serialize_message

    from heeltoe_msgs.srv import GetPattern
    from heeltoe_patterns.ros.pattern_server_node import PatternServerNode

    figures = {}
    request = GetPattern.Request(speed=speed, objective="min_energy")
    for answer_cache in (False, True):
        context = rclpy.Context()
        rclpy.init(context=context)
        node = PatternServerNode(context=context, parameter_overrides=[
            Parameter("store_path", value=str(store)), Parameter("controller_output", value="none"),
            Parameter("answer_cache", value=answer_cache)])
        try:
            figures[f"handler, answer_cache {str(answer_cache).lower()}"] = per_call_ms(
                lambda node=node: node.handle_get_pattern(request, GetPattern.Response()), repeats)
            response = node.handle_get_pattern(request, GetPattern.Response())
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)
    wire = serialize_message(response)
    figures[f"serialise the response ({len(wire) / 1e3:.0f} kB)"] = per_call_ms(
        lambda: serialize_message(response), repeats // 5)
    figures["deserialise it (the client's share)"] = per_call_ms(
        lambda: deserialize_message(wire, GetPattern.Response), repeats // 5)
    return figures


def run_server(folder: Path, store: Path, controller_output: str, answer_cache: bool, requests: int,
               speed: float) -> tuple[list[float], int]:
    """Start the installed server on ``store``, measure, stop it; RuntimeError with its log on failure."""
    log_path = folder / f"server_{controller_output}_{answer_cache}.log"
    with open(log_path, "w") as log:
        server = subprocess.Popen(
            [str(SERVER), "--ros-args", "-p", f"store_path:={store}", "-p", f"controller_output:={controller_output}",
             "-p", f"answer_cache:={str(answer_cache).lower()}"],
            stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ), start_new_session=True)
    try:
        return measure(requests, speed)
    except RuntimeError as error:
        raise RuntimeError(f"{error}; server log:\n{log_path.read_text()}") from None
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=200, help="timed requests (after 5 warm-up ones)")
    parser.add_argument("--speed", type=float, default=STORED_SPEEDS[0], help="requested speed, m/s")
    parser.add_argument("--sample-rate", type=float, default=200.0, help="Hz of the stored cycles")
    parser.add_argument("--controller-output", choices=("none", "once"), default="none",
                        help="also publish each served pattern's complete walk to the controller topic")
    arguments = parser.parse_args(argv)
    domain = apply_to_this_process()
    figures = {}
    with tempfile.TemporaryDirectory(prefix="bench_server_") as name:
        folder = Path(name)
        store = folder / "patterns.sqlite3"
        samples = build_store(store, arguments.sample_rate)
        os.environ["ROS_LOG_DIR"] = name
        breakdown = in_process_breakdown(store, arguments.speed)
        for answer_cache in (False, True):  # the old path first, as the reference of the same run
            try:
                figures[answer_cache] = run_server(folder, store, arguments.controller_output, answer_cache,
                                                   arguments.requests, arguments.speed)
            except RuntimeError as error:
                print(f"bench_server: {error}", file=sys.stderr)
                return 1
    print(f"get_pattern over DDS on loopback (domain {domain}), {samples}-sample cycle, "
          f"speed {arguments.speed} m/s, controller output {arguments.controller_output}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores:")
    print("  in-process, ms per request:")
    for what, ms in breakdown.items():
        print(f"    {what}: {ms:.3f} ms")
    summary = {}
    for answer_cache, (latencies, failures) in figures.items():
        times = np.array(latencies)
        summary[answer_cache] = rate, median = len(times) / times.sum(), 1e3 * np.median(times)
        print(f"  answer_cache {str(answer_cache).lower():5}: {len(times)} sequential requests, {failures} failed; "
              f"{rate:.1f} requests/s (target >= 200), latency median {median:.2f} ms (target <= 5), "
              f"p99 {1e3 * np.percentile(times, 99):.2f} ms")
    print(f"  cached / uncached: throughput x{summary[True][0] / summary[False][0]:.2f}, "
          f"median latency x{summary[True][1] / summary[False][1]:.2f}")
    return 0 if all(failures == 0 for _, failures in figures.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
