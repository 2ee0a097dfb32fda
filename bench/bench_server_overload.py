"""Benchmark of the pattern server under overload: 4 clients offering 200 get_pattern requests/s.

    source scripts/env.sh && python bench/bench_server_overload.py [--duration 10] [--rate 200]

Builds a temporary store (as bench/bench_server.py), starts the installed
``pattern_server_node`` in a ROS domain of this run's own (loopback only), and runs
4 client processes that together offer ``--rate`` requests/s for ``--duration`` s,
each request sent without waiting for the previous one, then wait ``--grace`` s for
late answers and leave.  Printed per server configuration: requests offered, served,
refused (by reason), unanswered, the latency of served requests (p50, p99), and the
recovery time: from the moment the last client left until a new client's request is
served (tried once a second, each try with a 1 s deadline, at most
``--recovery-limit`` s).

Two configurations run in the same session: ``bounded`` (the shipped defaults:
requests that waited longer than ``request_deadline`` are refused at once) and the
``reference`` of before (no deadline, an effectively unbounded queue), for the ratio.
Bounded in count and time: at most ``rate * duration`` requests per configuration.
Requests ask for the packed form (``GetPattern.Request.packed``, compact arrays, as
bench_server.py measures it) unless ``--forms`` also or only names ``trajectories`` (the
two JointTrajectory of before); each form runs both configurations.
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from heeltoe_ros.node_processes import NodeProcess
from heeltoe_ros.ros_environment import apply_to_this_process

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_server import FORMS, STORED_SPEEDS, build_store

CLIENTS = 4
CONFIGURATIONS = {
    "bounded": [],  # the YAML defaults
    "reference": ["-p", "request_deadline:=0.0", "-p", "request_abandon_after:=0.0",
                  "-p", "request_queue_depth:=100000"],
}


def client_process(index: int, rate: float, duration: float, grace: float, deep_responses: bool, packed: bool,
                   results: multiprocessing.Queue) -> None:
    """Offer ``rate`` requests/s for ``duration`` s; report (served latencies, refusal messages, unanswered)."""
    import rclpy
    from rclpy.qos import QoSProfile

    from heeltoe_msgs.srv import GetPattern
    from heeltoe_ros.qos import request_queue_qos

    rclpy.init()
    node = rclpy.create_node(f"bench_overload_client_{index}")
    qos = request_queue_qos(int(rate * duration) + 10) if deep_responses else QoSProfile(depth=10)
    client = node.create_client(GetPattern, "/get_pattern", qos_profile=qos)
    try:
        client.wait_for_service(timeout_sec=30.0)
        for _ in range(30):  # handshake: an answered refusal proves both directions are matched
            probe = client.call_async(GetPattern.Request(speed=STORED_SPEEDS[0], objective="none"))
            rclpy.spin_until_future_complete(node, probe, timeout_sec=2.0)
            if probe.done():
                break
            client.remove_pending_request(probe)
        else:
            results.put(([], [], 0, 0))  # reported as nothing offered: the server never answered
            return
        sent: list[tuple[float, object]] = []
        answered: dict[int, float] = {}
        start = time.monotonic()
        count = int(rate * duration)
        for k in range(count):
            while time.monotonic() < start + k / rate:
                rclpy.spin_once(node, timeout_sec=max(0.0, start + k / rate - time.monotonic()))
            future = client.call_async(GetPattern.Request(speed=STORED_SPEEDS[0], objective="min_energy",
                                                          packed=packed))
            future.add_done_callback(lambda _, k=k: answered.setdefault(k, time.monotonic()))
            sent.append((time.monotonic(), future))
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and len(answered) < count:
            rclpy.spin_once(node, timeout_sec=0.05)
        done = [(k, f.result()) for k, (_, f) in enumerate(sent) if k in answered]
        latencies = [answered[k] - sent[k][0] for k, response in done if response.success]
        refusals = [re.sub(r"\d+(\.\d+)? s in", "X s in", response.message.split(" (")[0])
                    for _, response in done if not response.success]
        unanswered = count - len(done)
        results.put((latencies, refusals, unanswered, count))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def recovery_time(limit: float, packed: bool) -> float:
    """s until a new client's get_pattern is served (inf beyond ``limit``)."""
    import rclpy

    from heeltoe_msgs.srv import GetPattern

    start = time.monotonic()
    rclpy.init()
    node = rclpy.create_node("bench_overload_probe")
    client = node.create_client(GetPattern, "/get_pattern")
    try:
        while time.monotonic() - start < limit:
            future = client.call_async(GetPattern.Request(speed=STORED_SPEEDS[0], objective="min_energy",
                                                          packed=packed))
            rclpy.spin_until_future_complete(node, future, timeout_sec=1.0)
            if future.done() and future.result().success:
                return time.monotonic() - start
            client.remove_pending_request(future)
            time.sleep(max(0.0, 1.0 - (time.monotonic() - start) % 1.0))
        return float("inf")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def run(configuration: str, packed: bool, store: Path, folder: Path, arguments) -> dict:
    server = NodeProcess.start("heeltoe_patterns", "pattern_server_node", folder / f"server-{configuration}.log",
                               ["--ros-args", "-p", f"store_path:={store}", "-p", "controller_output:=once",
                                *CONFIGURATIONS[configuration]])
    try:
        time.sleep(2.0)
        results = multiprocessing.Queue()
        workers = [multiprocessing.Process(target=client_process,
                                           args=(index, arguments.rate / CLIENTS, arguments.duration, arguments.grace,
                                                 arguments.deep_responses, packed, results))
                   for index in range(CLIENTS)]
        for worker in workers:
            worker.start()
        reports = [results.get(timeout=arguments.duration + arguments.grace + 120) for _ in workers]
        for worker in workers:
            worker.join(30)
        recovery = recovery_time(arguments.recovery_limit, packed)
    finally:
        server.stop()
    latencies = np.array([value for report in reports for value in report[0]])
    return {"offered": sum(r[3] for r in reports), "served": latencies.size,
            "refused": collections.Counter(reason for r in reports for reason in r[1]),
            "unanswered": sum(r[2] for r in reports), "latencies": latencies, "recovery": recovery}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=200.0, help="requests/s offered by all clients together")
    parser.add_argument("--duration", type=float, default=10.0, help="s of offered load")
    parser.add_argument("--grace", type=float, default=3.0, help="s a client waits for late answers before leaving")
    parser.add_argument("--recovery-limit", type=float, default=120.0, help="s at most to wait for recovery")
    parser.add_argument("--deep-responses", action="store_true",
                        help="clients keep every response (KEEP_LAST as deep as their requests) instead of the "
                             "default service QoS (depth 10)")
    parser.add_argument("--configurations", nargs="+", default=list(CONFIGURATIONS), choices=list(CONFIGURATIONS))
    parser.add_argument("--forms", nargs="+", default=[FORMS[True]], choices=list(FORMS.values()),
                        help="response forms requested, each run in every configuration (default: packed)")
    arguments = parser.parse_args(argv)
    domain = apply_to_this_process()
    multiprocessing.set_start_method("spawn")
    with tempfile.TemporaryDirectory(prefix="bench_overload_") as folder:
        store = Path(folder) / "patterns.sqlite3"
        samples = build_store(store, 200.0)
        os.environ["ROS_LOG_DIR"] = folder
        print(f"get_pattern overload over DDS on loopback (domain {domain}): {CLIENTS} clients offering "
              f"{arguments.rate:g} requests/s for {arguments.duration:g} s, {samples}-sample cycles, controller "
              f"output once, client responses {'deep' if arguments.deep_responses else 'default QoS'}")
        for form in arguments.forms:
            report_form(form, store, Path(folder), arguments)
    return 0


def report_form(form: str, store: Path, folder: Path, arguments) -> None:
    """Run every configuration with requests for the response ``form`` and print its figures."""
    packed = form == FORMS[True]
    figures = {}
    for configuration in arguments.configurations:
        figures[configuration] = outcome = run(configuration, packed, store, folder, arguments)
        times = outcome["latencies"]
        print(f"  {configuration}, {form} form: offered {outcome['offered']}, served {outcome['served']} "
              f"({outcome['served'] / arguments.duration:.0f}/s), unanswered {outcome['unanswered']}")
        for reason, count in outcome["refused"].most_common():
            print(f"    refused {count}: {reason}")
        if times.size:
            print(f"    served latency p50 {1e3 * np.median(times):.0f} ms, p99 {1e3 * np.percentile(times, 99):.0f} ms")
        print(f"    recovery after the clients left: {outcome['recovery']:.1f} s")
    if len(figures) == 2:
        bounded, reference = figures["bounded"], figures["reference"]
        print(f"  bounded / reference ({form} form): served {bounded['served'] / max(reference['served'], 1):.2f}, "
              f"recovery {bounded['recovery'] / reference['recovery']:.3f}")


if __name__ == "__main__":
    raise SystemExit(main())
