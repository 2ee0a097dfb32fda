"""Benchmark: where one service-loop generation's CPU time goes, stage by stage, without DDS.

    source scripts/env.sh && python bench/bench_service_loop_stages.py [--population 100] [--repeats 5]
                                                                      [--plannable]

Runs, in this one process, what each process of the service loop does with a generation of
Table 5 genomes (bench_service_loop's), each stage timed in CPU time (so other load on the
machine matters little): the optimiser's request, the planner node's parse, planning
(``plan_cycles``, one numpy pass) and answer, the request to the dynamics node, its parse,
checks, dynamics and answer, and the optimiser's scoring, every message serialised and
parsed by rclpy as DDS would carry it.  Beside it the in-process evaluation of the same
genomes (compiled planner), the reference of bench_service_loop.  What this leaves out is
DDS itself and the executors' own cost per call, which bench_service_loop's CPU figures
include (their difference).
"""

from __future__ import annotations

import argparse
import random
import statistics
import time
from collections import defaultdict
from contextlib import contextmanager

from heeltoe_ros.ros_environment import apply_to_this_process


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--speed-kmh", type=float, default=1.0)
    parser.add_argument("--plannable", action="store_true", help="only genomes the planner accepts")
    args = parser.parse_args()
    apply_to_this_process()

    from rclpy.serialization import deserialize_message, serialize_message

    from heeltoe_dynamics.compiled_planning import plan_cycle as compiled_plan_cycle
    from heeltoe_dynamics.dynamics import compute_dynamics, compute_dynamics_from_arrays
    from heeltoe_dynamics.ros.dynamics_node import check_rates
    from heeltoe_dynamics.ros.result_message import result_to_message
    from heeltoe_msgs.msg import SampledCycle
    from heeltoe_msgs.srv import ComputeDynamics, PlanGaits
    from heeltoe_optimizer.evaluation import EvaluationSettings, score_motion, unplanned_metrics
    from heeltoe_optimizer.penalties import planning_violation
    from heeltoe_optimizer.ros.service_loop import metrics_from_messages
    from heeltoe_optimizer.search_space import TABLE5_BOUNDS, decode
    from heeltoe_planner.errors import GaitPlanningError
    from heeltoe_planner.gait import plan_cycle, plan_cycles
    from heeltoe_planner.robot_model import load_robot_model
    from heeltoe_planner.ros.messages import (
        cycle_to_sampled_message,
        motion_from_sampled_message,
        parameters_from_message,
        parameters_to_message,
    )

    model, settings, speed = load_robot_model(), EvaluationSettings(), args.speed_kmh / 3.6
    rng = random.Random(0)

    def genome() -> list[float]:
        while True:
            candidate = [rng.uniform(lo, up) for lo, up in zip(TABLE5_BOUNDS.lower, TABLE5_BOUNDS.upper)]
            try:
                if args.plannable:
                    plan_cycle(decode(candidate, speed, model, settings.base), model)
                return candidate
            except GaitPlanningError:
                continue

    generations = [[genome() for _ in range(args.population)] for _ in range(args.repeats + 1)]
    spent: dict[str, list[float]] = defaultdict(list)

    @contextmanager
    def stage(name: str):
        started = time.process_time()
        yield
        spent[name].append(time.process_time() - started)

    planned_counts = []
    for genomes in generations:  # the first generation warms up and is dropped below
        with stage("in-process evaluation (reference)"):
            for candidate in genomes:
                gait = decode(candidate, speed, model, settings.base)
                try:
                    cycle = compiled_plan_cycle(gait, model)
                except GaitPlanningError as error:
                    unplanned_metrics(planning_violation(error), settings)
                    continue
                dynamics = compute_dynamics(cycle, split=settings.split,
                                            friction_coefficient=settings.friction_coefficient, mirror_steps=True)
                score_motion(gait, model, cycle.q, cycle.qd, dynamics.tau, dynamics.zmp_kinematic,
                             dynamics.support_interval, dynamics.feasible, dynamics.reason, settings,
                             dynamics.foot_point_height)
        with stage("optimiser: decode, plan_gaits request"):
            gaits = [decode(candidate, speed, model, settings.base) for candidate in genomes]
            data = serialize_message(PlanGaits.Request(parameters=[parameters_to_message(g) for g in gaits]))
        with stage("planner: parse request"):
            received = [parameters_from_message(m) for m in deserialize_message(data, PlanGaits.Request).parameters]
        with stage("planner: plan (plan_cycles)"):
            outcomes = plan_cycles(received, model)
        with stage("planner: answer (SampledCycle), serialise"):
            planned = [not isinstance(outcome, GaitPlanningError) for outcome in outcomes]
            data = serialize_message(PlanGaits.Response(
                success=True, planned=planned, messages=[""] * len(outcomes), failure_kinds=[""] * len(outcomes),
                failure_amounts=[0.0] * len(outcomes),
                cycles=[cycle_to_sampled_message(o) if ok else SampledCycle() for o, ok in zip(outcomes, planned)]))
        with stage("optimiser: parse plans, compute_dynamics request"):
            plans = deserialize_message(data, PlanGaits.Response)
            indices = [index for index, ok in enumerate(plans.planned) if ok]
            data = serialize_message(ComputeDynamics.Request(
                cycles=[plans.cycles[i] for i in indices], double_support_split=settings.split,
                friction_coefficient=settings.friction_coefficient))
        planned_counts.append(len(indices))
        with stage("dynamics: parse request, read and check cycles"):
            motions = [motion_from_sampled_message(c) for c in deserialize_message(data, ComputeDynamics.Request).cycles]
            for motion in motions:
                check_rates(motion, 0.5)
        with stage("dynamics: compute"):
            results = [compute_dynamics_from_arrays(m.time, m.q, m.qd, m.qdd, m.phase, model, split=settings.split,
                                                    friction_coefficient=settings.friction_coefficient,
                                                    mirror_steps=True)  # as the dynamics node solves them
                       for m in motions]
        with stage("dynamics: answer, serialise"):
            data = serialize_message(ComputeDynamics.Response(
                success=True, computed=[True] * len(results), messages=[""] * len(results),
                results=[result_to_message(result) for result in results]))
        with stage("optimiser: parse results, score"):
            answered = deserialize_message(data, ComputeDynamics.Response)
            for index, result in zip(indices, answered.results):
                metrics_from_messages(gaits[index], model, plans.cycles[index], result, settings)
    print(f"CPU per generation of {args.population} {'plannable' if args.plannable else 'random'} genomes at "
          f"{args.speed_kmh} km/h ({statistics.median(planned_counts[1:]):.0f} planned), median of {args.repeats}:")
    medians = {name: statistics.median(values[1:]) * 1e3 for name, values in spent.items()}
    reference = medians.pop("in-process evaluation (reference)")
    for name, value in medians.items():
        print(f"  {name:50s} {value:7.1f} ms")
    loop = sum(medians.values())
    print(f"  {'service loop stages, summed':50s} {loop:7.1f} ms")
    print(f"  {'in-process evaluation (reference)':50s} {reference:7.1f} ms   (loop stages / in-process "
          f"{loop / reference:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
