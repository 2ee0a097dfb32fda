"""Benchmark of the optimiser's inner loop: one full gait evaluation, and evaluations/s.

Prints the min and median wall time and the median CPU time (the process's own, which on
a shared machine leaves out the time others held the core) of one evaluation (plan +
dynamics + objectives and realisability checks) of Table 3's gait at the sample rate given,
on one core, split into its stages and timed interleaved with the yardstick: a Python loop over Pinocchio's RNEA
on the same samples (inverse dynamics alone); the same full evaluation under the default
(constrained split, realisable constraints) against the previous default (pseudoinverse
split, the paper's penalties); and the evaluations per second of a batch of random genomes
and of plannable ones, serial, on a process pool and on a Dask LocalCluster of as many
worker processes (``local_dask_cluster``).  Targets (issue 17): full evaluation <= 1.0 ms and no slower than the
Pinocchio loop; pool and Dask >= 1.8x serial on plannable genomes with 2 workers.
Each stage also shows its minor page faults per call: the process keeps its freed heap
memory, as the evaluators make their processes do (``process_memory``; ``--default-malloc``
leaves malloc's defaults, under which every evaluation faults its arrays' pages in afresh).

    PYTHONPATH=heeltoe_planner:heeltoe_dynamics:heeltoe_optimizer \\
        .venv/bin/python bench/bench_optimizer.py
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core per evaluation: set before numpy loads

import argparse
import contextlib
import dataclasses
import math
import random
import resource
import statistics
import time
from collections.abc import Callable

from heeltoe_dynamics import compiled_planning
from heeltoe_dynamics.contacts import Split
from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer.evaluation import (
    Constraints,
    EvaluationSettings,
    GaitFitness,
    cached_model,
    evaluate_gait,
    score_motion,
)
from heeltoe_optimizer.evaluators import DaskEvaluator, PoolEvaluator, SerialEvaluator, local_dask_cluster
from heeltoe_optimizer.search_space import TABLE5_BOUNDS, decode, repair_hip_order
from heeltoe_planner.errors import GaitPlanningError
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_ros.process_memory import retain_freed_memory
from heeltoe_testing.pinocchio_reference import PinocchioReference

TABLE3_GENOME = (0.4, 0.15, 0.1, 0.87, 0.9, math.radians(10), math.radians(10), 0.0)


def _interleaved_ms(actions: dict[str, Callable[[], object]], repeats: int
                    ) -> dict[str, tuple[float, float, float, float]]:
    """(min, median) wall ms, median CPU ms (this process's, so not the time other
    processes held the core) and mean minor page faults of each action, timed in turn
    ``repeats`` times after one warm-up each (generated code loaded, caches filled), so load
    on the machine hits all alike; every other round runs the actions in reverse order, so
    that no action always follows the same one (the cache state an action leaves)."""
    for action in actions.values():
        action()
    times: dict[str, list[float]] = {name: [] for name in actions}
    cpu: dict[str, list[float]] = {name: [] for name in actions}
    faults = dict.fromkeys(actions, 0)
    forward = list(actions.items())
    for round_index in range(repeats):
        for name, action in (forward if round_index % 2 == 0 else forward[::-1]):
            start_faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            start, start_cpu = time.perf_counter(), time.process_time()
            action()
            times[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
            faults[name] += resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start_faults
    return {name: (1e3 * min(values), 1e3 * statistics.median(values), 1e3 * statistics.median(cpu[name]),
                   faults[name] / repeats)
            for name, values in times.items()}


def _random_genomes(count: int, seed: int) -> list[list[float]]:
    rng = random.Random(seed)
    genomes = []
    for _ in range(count):
        genome = [rng.uniform(lo, up) for lo, up in zip(TABLE5_BOUNDS.lower, TABLE5_BOUNDS.upper)]
        repair_hip_order(genome)
        genomes.append(genome)
    return genomes


def _plannable_genomes(count: int, seed: int, speed: float, settings: EvaluationSettings) -> list[list[float]]:
    """``count`` random Table 5 genomes the planner accepts at ``speed`` (m/s)."""
    rng = random.Random(seed)
    model = cached_model(settings.urdf_path)
    genomes: list[list[float]] = []
    while len(genomes) < count:
        genome = [rng.uniform(lo, up) for lo, up in zip(TABLE5_BOUNDS.lower, TABLE5_BOUNDS.upper)]
        repair_hip_order(genome)
        try:
            plan_cycle(decode(genome, speed, model, settings.base), model)
        except GaitPlanningError:
            continue
        genomes.append(genome)
    return genomes


def _rates(evaluators: dict[str, Callable[[list[list[float]]], object]], genomes: list[list[float]],
           rounds: int) -> dict[str, list[float]]:
    """Evaluations/s of each evaluator over ``genomes``, ``rounds`` times in turn (so a change
    of the machine's load hits all alike), after a warm-up batch that reaches every worker
    (each loads the compiled kernels once)."""
    for evaluator in evaluators.values():
        evaluator(genomes[: min(len(genomes), 32)])
    rates: dict[str, list[float]] = {name: [] for name in evaluators}
    for _ in range(rounds):
        for name, evaluator in evaluators.items():
            start = time.perf_counter()
            evaluator(genomes)
            rates[name].append(len(genomes) / (time.perf_counter() - start))
    return rates


def _throughput(fitness: GaitFitness, batches: dict[str, list[list[float]]], processes: int | None,
                with_dask: bool, rounds: int) -> None:
    """Serial, pool and (optionally) Dask evaluations/s of each batch: the median over rounds,
    and the median of each round's ratio to the serial run beside it."""
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(PoolEvaluator(fitness, processes=processes))
        evaluators: dict[str, Callable[[list[list[float]]], object]] = {
            "serial": SerialEvaluator(fitness), f"pool of {pool.processes}": pool}
        if with_dask:
            from distributed import Client

            cluster = stack.enter_context(local_dask_cluster(pool.processes))
            client = stack.enter_context(Client(cluster))
            evaluators[f"Dask, {pool.processes} workers"] = stack.enter_context(DaskEvaluator(fitness, client))
        for batch, genomes in batches.items():
            rates = _rates(evaluators, genomes, rounds)
            print(f"{len(genomes)} {batch} genomes, median of {rounds} interleaved rounds:")
            for name, values in rates.items():
                line = f"  {name:<18}{statistics.median(values):7.1f} evaluations/s"
                if name != "serial":
                    ratio = statistics.median(v / s for v, s in zip(values, rates["serial"]))
                    line += f"  (x{ratio:.2f}{'; target >= x1.80' if batch == 'plannable' else ''})"
                print(line)
    print(f"  (load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores at the end: the ratios need the cores free)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-rate", type=float, default=200.0, help="Hz (default 200)")
    parser.add_argument("--split", default="constrained", choices=("pseudoinverse", "constrained"))
    parser.add_argument("--repeats", type=int, default=200, help="timed single evaluations")
    parser.add_argument("--batch", type=int, default=400, help="random genomes per throughput run")
    parser.add_argument("--processes", type=int, default=None, help="pool size (default: all cores)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved throughput rounds")
    parser.add_argument("--no-dask", action="store_true", help="leave out the Dask LocalCluster")
    parser.add_argument("--no-throughput", action="store_true", help="only the single-evaluation figures")
    parser.add_argument("--default-malloc", action="store_true",
                        help="leave malloc's thresholds alone (the evaluators set them: process_memory)")
    args = parser.parse_args()
    retained = False if args.default_malloc else retain_freed_memory()

    base = dataclasses.replace(GaitParameters(), sample_rate=args.sample_rate)
    settings = EvaluationSettings(split=args.split, base=base)
    model = cached_model(None)
    speed = 1.0 / 3.6
    params = decode(TABLE3_GENOME, speed, model, base)
    cycle = plan_cycle(params, model)

    reference = PinocchioReference(model)
    dynamics = compute_dynamics(cycle, split=args.split, mirror_steps=True)  # as the evaluation does
    times = _interleaved_ms({
        "plan": lambda: plan_cycle(params, model),
        "compiled plan": lambda: compiled_planning.plan_cycle(params, model),
        "dynamics": lambda: compute_dynamics(cycle, split=args.split, mirror_steps=True),
        "checks": lambda: score_motion(params, model, cycle.q, cycle.qd, dynamics.tau, dynamics.zmp_kinematic,
                                       dynamics.support_interval, dynamics.feasible, dynamics.reason, settings,
                                       dynamics.foot_point_height),
        "full": lambda: evaluate_gait(params, model, settings),
        "pinocchio": lambda: reference.rnea(cycle.q, cycle.qd, cycle.qdd),
    }, args.repeats)
    print(f"Table 3 gait at 1 km/h, {params.sample_count} samples ({args.sample_rate:g} Hz), split {args.split}, "
          f"{args.repeats} interleaved runs on one core (load average {os.getloadavg()[0]:.2f}): wall min / median, "
          f"CPU median (the process's own time: on a loaded machine the fairer figure), each median's ratio to "
          f"the Pinocchio RNEA loop's, minor page faults per call; freed heap memory "
          f"{'retained (process_memory, as the evaluators do)' if retained else 'returned (malloc defaults)'}:")
    for name, label in (("plan", "plan_cycle (numpy)"), ("compiled plan", "plan_cycle (compiled)"),
                        ("dynamics", "dynamics (1st step)"), ("checks", "objectives + checks"),
                        ("full", "full evaluation"), ("pinocchio", "Pinocchio RNEA loop")):
        low, wall, cpu, faults = times[name]
        print(f"  {label:<22}{low:7.3f} / {wall:7.3f} ms wall (x{wall / times['pinocchio'][1]:.2f}), "
              f"{cpu:7.3f} ms CPU (x{cpu / times['pinocchio'][2]:.2f}), {faults:6.1f} faults")
    full, pinocchio = times["full"], times["pinocchio"]
    print(f"  full evaluation / Pinocchio RNEA loop (inverse dynamics alone) = {full[1] / pinocchio[1]:.2f} wall, "
          f"{full[2] / pinocchio[2]:.2f} CPU (target <= 1.00; median {full[1]:.3f} ms wall, {full[2]:.3f} ms CPU, "
          f"target <= 1.0 ms); by the minimums {full[0] / pinocchio[0]:.2f} ({full[0]:.3f} against "
          f"{pinocchio[0]:.3f} ms)")
    default = EvaluationSettings(base=base)
    previous = EvaluationSettings(split=Split.PSEUDOINVERSE, constraints=Constraints.PAPER, base=base)
    compared = _interleaved_ms({
        "default": lambda: evaluate_gait(params, model, default),
        "previous": lambda: evaluate_gait(params, model, previous, check_contacts=False),
    }, args.repeats)
    print("one full evaluation, same run, median on one core:")
    print(f"  default: constrained split, every realisability check        {compared['default'][1]:7.3f} ms")
    print(f"  previous default: pseudoinverse split, the paper's penalties {compared['previous'][1]:7.3f} ms  "
          f"(default / previous = {compared['default'][1] / compared['previous'][1]:.2f})")

    if args.no_throughput:
        return
    fitness = GaitFitness(speed, settings)
    batches = {"random (unplannable ones are cheap)": _random_genomes(args.batch, seed=1),
               "plannable": _plannable_genomes(args.batch, seed=2, speed=speed, settings=settings)}
    _throughput(fitness, batches, args.processes, not args.no_dask, args.rounds)

if __name__ == "__main__":
    main()
