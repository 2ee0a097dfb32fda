"""Benchmark of the pattern server over DDS on loopback: get_pattern throughput and latency.

    source scripts/env.sh && python bench/bench_server.py [--requests 200] [--speed 0.3] [--wait spin]

Builds a temporary store with planned Table 3 cycles at two speeds, starts the
installed ``pattern_server_node`` as a subprocess in a ROS domain of its own
(loopback only, via heeltoe_ros.ros_environment), then sends ``--requests``
sequential get_pattern calls of each form, alternating (each with a deadline): the samples
as two JointTrajectory (the reference, as before) and ``packed`` (compact arrays), and
prints requests per second, the median and p99 round-trip latency (ms) and the CPU time per
request of the server and of the client process (robust to the machine's load, where the
latencies are not) of each, with the server's answer cache off (every request looked up,
verified and built) and on, in the same run.  ``--wait spin`` makes the client spin with
``spin_until_future_complete`` instead of in an executor thread.  Before that, in process: the handler's time per request, rclpy's serialisation
and deserialisation of each form of the response, which every send and every receipt pays
(rclpy has no service call that sends an already serialised response), the client's reading
of each into arrays, and the serialisation of the complete walk's JointTrajectory that
``--controller-output once`` publishes (once per pattern; the server keeps the bytes).
``--speed`` between the stored speeds measures the nearest-pattern path.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from heeltoe_ros.node_processes import NodeProcess
from heeltoe_ros.ros_environment import apply_to_this_process

STORED_SPEEDS = (0.25, 0.35)
"""m/s of the benchmark store's min_energy patterns."""
PASSED_CHECKS = tuple({"kind": kind, "passed": True, "headroom": 0.01, "unit": unit, "first_time": None,
                       "detail": "benchmark"} for kind, unit in (("zmp_margin", "m"), ("contact_forces", "fraction"),
                                                                 ("joint_position", "rad")))
"""Stored as realisable and physics-checked (the figures are not the point) so that the
served path, not a refusal, is measured."""
CALL_TIMEOUT = 10.0
"""s: deadline of one get_pattern call."""
FORMS = {False: "trajectories", True: "packed"}
"""GetPattern.Request.packed: the response form's name."""
BLOCK = 25
"""Requests of one form in a row; the forms alternate block by block, and the first request of
each block is not timed (a trajectories answer leaves the client's memory and garbage
collector busy with its thousand objects, which one packed answer after it pays for)."""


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


@dataclasses.dataclass
class FormFigures:
    """One response form's timed requests: round trips (s), failures, and CPU time (s) used
    by the server process and by the client process (all its threads) during them."""

    latencies: list[float] = dataclasses.field(default_factory=list)
    failures: int = 0
    server_cpu: float = 0.0
    client_cpu: float = 0.0


def process_cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) of process ``pid`` so far, all threads (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(requests: int, speed: float, server_pid: int, wait: str) -> dict[bool, FormFigures]:
    """Per form (``packed``): ``requests`` sequential calls, timed.

    The forms alternate in blocks of BLOCK, so that a change of the machine's load falls on both alike.
    ``wait``: ``thread``, the client's executor spins in a thread of its own and the caller
    waits for the future (as heeltoe's ServiceClient does); ``spin``, the caller spins it
    with ``spin_until_future_complete`` (this benchmark's way before issue 17).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from heeltoe_msgs.srv import GetPattern
    from heeltoe_optimizer.ros.service_client import done_within

    rclpy.init()
    node = rclpy.create_node("bench_server_client")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if wait == "thread":
        threading.Thread(target=executor.spin, daemon=True).start()
    client = node.create_client(GetPattern, "/get_pattern")
    try:
        if not client.wait_for_service(timeout_sec=30.0):
            raise RuntimeError("get_pattern did not appear within 30 s")
        figures = {packed: FormFigures() for packed in FORMS}
        blocks = math.ceil(requests / (BLOCK - 1))
        for index in range(2 * blocks * BLOCK):
            packed = bool(index // BLOCK % 2)
            server_cpu, client_cpu = process_cpu_seconds(server_pid), time.process_time()
            start = time.perf_counter()
            future = client.call_async(GetPattern.Request(speed=speed, objective="min_energy", allow_unverified=True,
                                                          packed=packed))
            if wait == "thread":
                done_within(future, CALL_TIMEOUT)
            else:
                executor.spin_until_future_complete(future, timeout_sec=CALL_TIMEOUT)
            if not future.done():
                future.cancel()
                client.remove_pending_request(future)
                raise RuntimeError(f"get_pattern did not answer within {CALL_TIMEOUT} s")
            elapsed = time.perf_counter() - start
            form = figures[packed]
            if index % BLOCK and len(form.latencies) < requests:
                form.latencies.append(elapsed)
                form.failures += not future.result().success
                form.server_cpu += process_cpu_seconds(server_pid) - server_cpu
                form.client_cpu += time.process_time() - client_cpu
        return figures
    finally:
        executor.shutdown()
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
    """ms per request of the server's handler (answer cache off and on), of rclpy's conversion of
    each form of its response to and from the wire format, which each send and each receipt
    pays, of the client's reading of each into arrays, and of serialising the complete walk's
    JointTrajectory for the controller topic."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message, serialize_message

    from heeltoe_msgs.srv import GetPattern
    from heeltoe_patterns.controller_trajectory import serialised_trajectory, walk_trajectory
    from heeltoe_patterns.ros.pattern_server_node import PatternServerNode, served_walk
    from heeltoe_planner.ros.messages import motion_from_message, motion_from_sampled_message

    figures = {}
    responses = {}
    for answer_cache in (False, True):
        context = rclpy.Context()
        rclpy.init(context=context)
        node = PatternServerNode(context=context, parameter_overrides=[
            Parameter("store_path", value=str(store)), Parameter("controller_output", value="none"),
            Parameter("answer_cache", value=answer_cache)])
        try:
            for packed, form in FORMS.items():
                request = GetPattern.Request(speed=speed, objective="min_energy", allow_unverified=True, packed=packed)
                figures[f"handler, {form}, answer_cache {str(answer_cache).lower()}"] = per_call_ms(
                    lambda node=node, request=request: node.handle_get_pattern(request, GetPattern.Response()),
                    repeats)
                responses[packed] = node.handle_get_pattern(request, GetPattern.Response())
                if not responses[packed].success:
                    raise RuntimeError(f"the in-process server refused: {responses[packed].message}")
            served_cycles = node.parameters.current.served_cycles
            walk_message = walk_trajectory(served_walk(node.open_store().nearest("min_energy", speed), served_cycles,
                                                       node.model))
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)
    read = {False: lambda response: motion_from_message(response.pattern),
            True: lambda response: motion_from_sampled_message(response.samples)}
    for packed, form in FORMS.items():
        response = responses[packed]
        wire = serialize_message(response)
        figures[f"serialise the {form} response ({len(wire) / 1e3:.0f} kB)"] = per_call_ms(
            lambda response=response: serialize_message(response), repeats // 5)
        figures[f"deserialise the {form} response (the client's share)"] = per_call_ms(
            lambda wire=wire: deserialize_message(wire, GetPattern.Response), repeats // 5)
        received = deserialize_message(wire, GetPattern.Response)
        figures[f"the client reading the {form} response into arrays"] = per_call_ms(
            lambda received=received, packed=packed: read[packed](received), repeats // 5)
    figures[f"serialise the complete walk's JointTrajectory ({len(walk_message.points)} points, "
            f"{served_cycles} cycles) for the controller topic, once per pattern"] = per_call_ms(
        lambda: serialised_trajectory(walk_message), repeats // 10)
    return figures


def run_server(folder: Path, store: Path, controller_output: str, answer_cache: bool, requests: int,
               speed: float, wait: str) -> dict[bool, FormFigures]:
    """Start the installed server on ``store``, measure, stop it; RuntimeError with its log on failure."""
    server = NodeProcess.start(
        "heeltoe_patterns", "pattern_server_node", folder / f"server_{controller_output}_{answer_cache}.log",
        ["--ros-args", "-p", f"store_path:={store}", "-p", f"controller_output:={controller_output}",
         "-p", f"answer_cache:={str(answer_cache).lower()}"])
    try:
        return measure(requests, speed, server.process.pid, wait)
    except RuntimeError as error:
        raise RuntimeError(f"{error}; server log:\n{server.log()}") from None
    finally:
        server.stop()

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=200,
                        help=f"timed requests of each form (in blocks of {BLOCK - 1} after an untimed one)")
    parser.add_argument("--speed", type=float, default=STORED_SPEEDS[0], help="requested speed, m/s")
    parser.add_argument("--sample-rate", type=float, default=200.0, help="Hz of the stored cycles")
    parser.add_argument("--controller-output", choices=("none", "once"), default="none",
                        help="also publish each served pattern's complete walk to the controller topic")
    parser.add_argument("--wait", choices=("thread", "spin"), default="thread",
                        help="how the client waits: its executor spinning in a thread, or spin_until_future_complete")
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
                                                   arguments.requests, arguments.speed, arguments.wait)
            except RuntimeError as error:
                print(f"bench_server: {error}", file=sys.stderr)
                return 1
    print(f"get_pattern over DDS on loopback (domain {domain}), {samples}-sample cycle, "
          f"speed {arguments.speed} m/s, controller output {arguments.controller_output}, client wait "
          f"{arguments.wait}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores:")
    print("  in-process, ms per request:")
    for what, ms in breakdown.items():
        print(f"    {what}: {ms:.3f} ms")
    summary = {}
    for answer_cache, forms in figures.items():
        for packed, form in forms.items():
            times = np.array(form.latencies)
            summary[answer_cache, packed] = rate, median = len(times) / times.sum(), 1e3 * np.median(times)
            print(f"  answer_cache {str(answer_cache).lower():5}, {FORMS[packed]:12}: {len(times)} sequential "
                  f"requests, {form.failures} failed; {rate:.1f} requests/s (target >= 200), latency median "
                  f"{median:.2f} ms (target <= 5), p99 {1e3 * np.percentile(times, 99):.2f} ms; CPU per request "
                  f"{1e3 * form.server_cpu / len(times):.2f} ms server, {1e3 * form.client_cpu / len(times):.2f} ms "
                  "client")
    for answer_cache in figures:
        packed, reference = summary[answer_cache, True], summary[answer_cache, False]
        print(f"  packed / trajectories, answer_cache {str(answer_cache).lower()}: throughput "
              f"x{packed[0] / reference[0]:.2f}, median latency x{packed[1] / reference[1]:.2f}")
    return 0 if all(form.failures == 0 for forms in figures.values() for form in forms.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
