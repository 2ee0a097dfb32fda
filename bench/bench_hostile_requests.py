"""Figures of issue 16: refusal time and memory peak of oversized requests, and the time to
abort a goal whose dynamics node was killed.

    source scripts/env.sh && python bench/bench_hostile_requests.py [--skip-abort]

Starts the installed planner, dynamics and optimiser nodes in a ROS domain of this
run's own (loopback only), each under a 3 GiB address-space limit, and sends each
request that once exhausted memory or blocked a node.  Printed per request: the
round-trip time of its refusal, and the node's resident-memory peak (VmHWM of
/proc/<pid>/status) before and after it; then a good request proves the node alive.
The reference in the same run is a good request of ordinary size.

Then (unless ``--skip-abort``) a goal runs through the service loop with the shipped
deadlines, its dynamics node is SIGKILLed after the first generation, and the time
until the goal is aborted is printed (180 s before issue 16).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from heeltoe_ros.ros_environment import apply_to_this_process

MEMORY_LIMIT = 3 * 2**30


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-abort", action="store_true", help="leave out the killed-dynamics measurement")
    arguments = parser.parse_args(argv)
    domain = apply_to_this_process()

    import rclpy
    from action_msgs.msg import GoalStatus

    from heeltoe_msgs.action import OptimizeGait
    from heeltoe_msgs.msg import SampledCycle
    from heeltoe_msgs.srv import ComputeDynamics, PlanGait, PlanGaits
    from heeltoe_optimizer.ros.service_client import OptimizeGaitClient, ServiceClient
    from heeltoe_planner.gait import plan_cycle
    from heeltoe_planner.gait_parameters import GaitParameters
    from heeltoe_planner.robot_model import load_robot_model
    from heeltoe_planner.ros.messages import cycle_to_sampled_message, parameters_to_message
    from heeltoe_ros.node_processes import NodeProcess, wait_for_services

    rclpy.init()
    node = rclpy.create_node("bench_hostile_client")

    def spin_wait(future, timeout):
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        return future.done()

    folder = Path(tempfile.mkdtemp(prefix="bench_hostile_"))
    processes = {}

    def start(package, executable, services, *parameters):
        arguments_ = ["--ros-args", *[item for p in parameters for item in ("-p", p)]]
        processes[executable] = NodeProcess.start(package, executable, folder / f"{executable}.log", arguments_,
                                                  memory_limit=MEMORY_LIMIT)
        missing = wait_for_services(node, services, 60)
        if missing:
            raise SystemExit(f"{executable} did not start: {processes[executable].log()}")
        return processes[executable]

    try:
        start("heeltoe_planner", "planner_node", ["/plan_gait", "/plan_gaits"], "publish_default_plan:=false")
        dynamics = start("heeltoe_dynamics", "dynamics_node", ["/compute_dynamics"])
        start("heeltoe_optimizer", "optimizer_node", ["/evaluate_gaits"], "evaluation:=service_loop",
                          f"checkpoint_dir:={folder / 'checkpoints'}", f"results_file:={folder / 'results.jsonl'}",
                          "feedback_subscribers:=1")
        clients = {name: ServiceClient(node, kind, name, wait=spin_wait)
                   for name, kind in (("/plan_gait", PlanGait), ("/plan_gaits", PlanGaits),
                                      ("/compute_dynamics", ComputeDynamics))}
        goals = OptimizeGaitClient(node, "/optimize_gait", wait=spin_wait)
        good_cycle = cycle_to_sampled_message(plan_cycle(GaitParameters(), load_robot_model()))

        def gait(**change):
            return parameters_to_message(GaitParameters(**change))

        def goal(**change):
            base = dict(speed=1 / 3.6, objective="min_energy", population_size=8, max_generations=6,
                        crossover_probability=-1.0, mutation_probability=-1.0, seed=1)
            return OptimizeGait.Goal(**{**base, **change})

        def service(name, request):
            def send():
                response = clients[name].call(request, 120.0)
                return response.success, response.message or (response.messages[0] if hasattr(response, "messages")
                                                                and len(response.messages) else "")
            return send

        def action(request):
            def send():
                result = goals.result(goals.send(request), 120.0)
                return result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
            return send

        cases = [
            ("planner_node", "plan_gait, Table 3 at 200 Hz (reference)", service("/plan_gait", PlanGait.Request(parameters=gait()))),
            ("planner_node", "plan_gait sample_rate 1e6 Hz", service("/plan_gait", PlanGait.Request(parameters=gait(sample_rate=1e6)))),
            ("planner_node", "plan_gait sample_rate 1e5 Hz", service("/plan_gait", PlanGait.Request(parameters=gait(sample_rate=1e5)))),
            ("planner_node", "plan_gait speed 1e-3 m/s", service("/plan_gait", PlanGait.Request(parameters=gait(speed=1e-3)))),
            ("planner_node", "plan_gait speed 1e300 m/s", service("/plan_gait", PlanGait.Request(parameters=gait(speed=1e300)))),
            ("planner_node", "plan_gaits x 100 (reference)", service("/plan_gaits", PlanGaits.Request(parameters=[gait()] * 100))),
            ("planner_node", "plan_gaits x 10,000", service("/plan_gaits", PlanGaits.Request(parameters=[gait()] * 10_000))),
            ("dynamics_node", "compute_dynamics x 100 (reference)",
             service("/compute_dynamics", ComputeDynamics.Request(cycles=[good_cycle] * 100))),
            ("dynamics_node", "compute_dynamics x 10,000 empty cycles",
             service("/compute_dynamics", ComputeDynamics.Request(cycles=[SampledCycle() for _ in range(10_000)]))),
            ("dynamics_node", "compute_dynamics x 1,001 planned cycles",
             service("/compute_dynamics", ComputeDynamics.Request(cycles=[good_cycle] * 1_001))),
            ("optimizer_node", "OptimizeGait population 8 x 6 generations (reference)", action(goal())),
            ("optimizer_node", "OptimizeGait population 1e9", action(goal(population_size=1_000_000_000))),
        ]
        print(f"oversized requests over DDS on loopback (domain {domain}), nodes under a {MEMORY_LIMIT / 2**30:g} GiB "
              "address-space limit:")
        print(f"  {'request':<55} {'answer':>9} {'time':>8}  node VmHWM before -> after")
        for executable, label, send in cases:
            pid = processes[executable].process.pid
            before = peak_rss_mb(pid)
            start_time = time.perf_counter()
            success, message = send()
            elapsed = time.perf_counter() - start_time
            print(f"  {label:<55} {'served' if success else 'refused':>9} {elapsed:7.3f}s  "
                  f"{before:6.0f} -> {peak_rss_mb(pid):6.0f} MB   {message[:70]}")
        alive = {name: process.running for name, process in processes.items()}
        print(f"  alive afterwards: {alive}")

        if not arguments.skip_abort:
            feedback = []
            handle = goals.send(goal(max_generations=40, seed=2),
                                lambda message: feedback.append(message.feedback.generation))
            deadline = time.monotonic() + 120
            while not feedback and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
            dynamics.process.kill()
            killed = time.monotonic()
            result = goals.result(handle, 600.0)
            print(f"goal aborted {time.monotonic() - killed:.1f} s after its dynamics node was SIGKILLed "
                  f"(status {result.status}); message: {result.result.message[:160]}")
    finally:
        for process in processes.values():
            process.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
