"""Benchmark: one GA generation evaluated in-process against through the service loop.

    source scripts/env.sh && python bench/bench_service_loop.py [--population 100] [--repeats 7]
                                                               [--plannable] [--chunk-size 20]

Starts the installed planner and dynamics nodes as processes in a ROS domain of this
run's own (loopback only), then scores the same random generations of Table 5
genomes (a) serially in this process and (b) through the nodes' plan_gaits and
compute_dynamics services, as the optimiser node does (pipelined in chunks of
``--chunk-size`` gaits).  Prints evaluations per second of both, their ratio (of the
medians, and the spread of the per-generation ratios: on a shared 2-core machine the loop's
three processes make single generations vary by tens of percent), the CPU time per
generation of each process (the loop's three run at once, so its wall time can be less
than the sum), and checks that both gave the same fitness values to 1e-12 relative (the
planner node plans with numpy, the in-process evaluation with the compiled planner: numpy's
vectorised arctan2 and the C library's differ by up to one ulp).
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from heeltoe_ros.ros_environment import apply_to_this_process

_TICKS_PER_SECOND = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) a process has used, from /proc (to 1/CLK_TCK s)."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS_PER_SECOND


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--speed-kmh", type=float, default=1.0)
    parser.add_argument("--chunk-size", type=int, default=None,
                        help="gaits per service call (default: ServiceLoopConfig's, as the optimiser node's yaml)")
    parser.add_argument("--plannable", action="store_true",
                        help="only genomes the planner accepts, as in a GA's later generations "
                             "(default: uniform in the Table 5 box, as its first)")
    args = parser.parse_args()
    apply_to_this_process()

    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    from heeltoe_optimizer.evaluation import EvaluationSettings, GaitFitness
    from heeltoe_optimizer.evaluators import SerialEvaluator
    from heeltoe_optimizer.ros.service_loop import ServiceLoopConfig, ServiceLoopEvaluator
    from heeltoe_optimizer.search_space import TABLE5_BOUNDS, decode
    from heeltoe_planner.errors import GaitPlanningError
    from heeltoe_planner.gait import plan_cycle
    from heeltoe_planner.robot_model import load_robot_model
    from heeltoe_ros.node_processes import NodeProcess, wait_for_services

    speed = args.speed_kmh / 3.6
    settings = EvaluationSettings()
    model = load_robot_model()
    rng = random.Random(0)

    def genome() -> list[float]:
        return [rng.uniform(lo, up) for lo, up in zip(TABLE5_BOUNDS.lower, TABLE5_BOUNDS.upper)]

    def plannable_genome() -> list[float]:
        while True:
            candidate = genome()
            try:
                plan_cycle(decode(candidate, speed, model, settings.base), model)
                return candidate
            except GaitPlanningError:
                continue

    draw = plannable_genome if args.plannable else genome
    generations = [[draw() for _ in range(args.population)] for _ in range(args.repeats)]
    logs = Path(tempfile.mkdtemp(prefix="heeltoe-bench-"))
    rclpy.init()
    node = rclpy.create_node("bench_service_loop")
    processes = [NodeProcess.start("heeltoe_planner", "planner_node", logs / "planner.log",
                                   ["--ros-args", "-p", "publish_default_plan:=false"]),
                 NodeProcess.start("heeltoe_dynamics", "dynamics_node", logs / "dynamics.log")]
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    try:
        missing = wait_for_services(node, ["/plan_gaits", "/compute_dynamics"], 60, spin=False)
        if missing:
            print(f"bench_service_loop: nodes did not start ({missing}); logs in {logs}")
            return 1
        config = ServiceLoopConfig() if args.chunk_size is None else ServiceLoopConfig(chunk_size=args.chunk_size)
        loop = ServiceLoopEvaluator(node, model, speed, settings, config)
        pids = [process.process.pid for process in processes]
        serial = SerialEvaluator(GaitFitness(speed, settings))
        loop(generations[0][:4])  # warm both paths: generated code, DDS matching
        serial(generations[0][:4])
        rows = []
        largest_difference = 0.0
        cpu = []  # per generation: in-process, then the loop's optimiser, planner and dynamics (s)
        for genomes in generations:
            started, before = time.perf_counter(), time.process_time()
            in_process = serial(genomes)
            middle, between = time.perf_counter(), [time.process_time(), *map(cpu_seconds, pids)]
            through_loop = loop(genomes)
            finished, after = time.perf_counter(), [time.process_time(), *map(cpu_seconds, pids)]
            cpu.append([between[0] - before, *(b - a for a, b in zip(between, after))])
            expected, received = np.asarray(in_process, dtype=float), np.asarray(through_loop, dtype=float)
            if expected.shape != received.shape:
                print("bench_service_loop: the service loop answered a different number of genomes")
                return 1
            scale = np.maximum(np.maximum(np.abs(expected), np.abs(received)), 1e-300)
            difference = float(np.max(np.abs(expected - received) / scale, initial=0.0))
            if not difference <= 1e-12:
                print(f"bench_service_loop: the two evaluations disagree (largest relative difference {difference:.1e})")
                return 1
            largest_difference = max(largest_difference, difference)
            rows.append((len(genomes) / (middle - started), len(genomes) / (finished - middle)))
        loop.close()
    finally:
        executor.shutdown()
        for process in processes:
            process.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    in_rate = statistics.median(r[0] for r in rows)
    loop_rate = statistics.median(r[1] for r in rows)
    ratios = sorted(in_process / loop for in_process, loop in rows)
    print(f"generation of {args.population} at {args.speed_kmh} km/h, median of {args.repeats}:")
    print(f"  in-process (serial, 1 core): {in_rate:7.1f} evaluations/s")
    print(f"  service loop:                {loop_rate:7.1f} evaluations/s")
    print(f"  service loop / in-process time per generation: {in_rate / loop_rate:.2f}x (target <= 1.5x); "
          f"single generations {ratios[0]:.2f}-{ratios[-1]:.2f}x")
    used = [statistics.mean(generation[k] for generation in cpu) * 1e3 for k in range(4)]
    print(f"  CPU per generation (mean): in-process {used[0]:.0f} ms; service loop {sum(used[1:]):.0f} ms = "
          f"optimiser {used[1]:.0f} + planner {used[2]:.0f} + dynamics {used[3]:.0f} "
          f"({sum(used[1:]) / used[0]:.2f}x; chunks of {config.chunk_size})")
    print(f"  fitness values agree: largest relative difference {largest_difference:.1e} (limit 1e-12)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
