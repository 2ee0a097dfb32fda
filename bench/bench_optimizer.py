"""Benchmark of the optimiser's inner loop: one full gait evaluation, and evaluations/s.

Prints the median time of one evaluation (plan + dynamics + objectives and realisability
checks) of Table 3's gait at the sample rate given, on one core, split into its stages;
the same full evaluation under the default (constrained split, realisable constraints)
against the previous default (pseudoinverse split, the paper's penalties) in the same run;
and the evaluations per second of a batch of random genomes, serial and on a process pool.

    PYTHONPATH=heeltoe_planner:heeltoe_dynamics:heeltoe_optimizer \\
        .venv/bin/python bench/bench_optimizer.py
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core per evaluation: set before numpy loads

import argparse
import dataclasses
import math
import random
import statistics
import time
from collections.abc import Callable

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer.evaluation import EvaluationSettings, GaitFitness, cached_model, evaluate_gait
from heeltoe_optimizer.evaluators import PoolEvaluator, SerialEvaluator
from heeltoe_optimizer.search_space import TABLE5_BOUNDS, decode, repair_hip_order
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters

TABLE3_GENOME = (0.4, 0.15, 0.1, 0.87, 0.9, math.radians(10), math.radians(10), 0.0)


def _median_ms(action: Callable[[], object], repeats: int) -> float:
    action()  # warm-up: generated code loaded, caches filled
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        action()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def _random_genomes(count: int, seed: int) -> list[list[float]]:
    rng = random.Random(seed)
    genomes = []
    for _ in range(count):
        genome = [rng.uniform(lo, up) for lo, up in zip(TABLE5_BOUNDS.lower, TABLE5_BOUNDS.upper)]
        repair_hip_order(genome)
        genomes.append(genome)
    return genomes


def _rate(evaluator: Callable[[list[list[float]]], object], genomes: list[list[float]]) -> float:
    evaluator(genomes[:4])  # warm-up (pool workers import and generate-load the dynamics)
    start = time.perf_counter()
    evaluator(genomes)
    return len(genomes) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-rate", type=float, default=200.0, help="Hz (default 200)")
    parser.add_argument("--split", default="constrained", choices=("pseudoinverse", "constrained"))
    parser.add_argument("--repeats", type=int, default=200, help="timed single evaluations")
    parser.add_argument("--batch", type=int, default=400, help="random genomes per throughput run")
    parser.add_argument("--processes", type=int, default=None, help="pool size (default: all cores)")
    args = parser.parse_args()

    base = dataclasses.replace(GaitParameters(), sample_rate=args.sample_rate)
    settings = EvaluationSettings(split=args.split, base=base)
    model = cached_model(None)
    speed = 1.0 / 3.6
    params = decode(TABLE3_GENOME, speed, model, base)
    cycle = plan_cycle(params, model)

    plan_ms = _median_ms(lambda: plan_cycle(params, model), args.repeats)
    dynamics_ms = _median_ms(lambda: compute_dynamics(cycle, split=args.split), args.repeats)
    total_ms = _median_ms(lambda: evaluate_gait(params, model, settings), args.repeats)
    print(f"Table 3 gait at 1 km/h, {params.sample_count} samples ({args.sample_rate:g} Hz), split {args.split}")
    print(f"  plan_cycle          {plan_ms:7.2f} ms (median of {args.repeats})")
    print(f"  compute_dynamics    {dynamics_ms:7.2f} ms")
    print(f"  full evaluation     {total_ms:7.2f} ms  (objectives + checks: "
          f"{total_ms - plan_ms - dynamics_ms:.2f} ms)")
    default = EvaluationSettings(base=base)
    previous = EvaluationSettings(split="pseudoinverse", constraints="paper", base=base)
    default_ms = _median_ms(lambda: evaluate_gait(params, model, default), args.repeats)
    previous_ms = _median_ms(lambda: evaluate_gait(params, model, previous, check_contacts=False), args.repeats)
    print("one full evaluation, same run, median on one core:")
    print(f"  default: constrained split, every realisability check        {default_ms:7.2f} ms")
    print(f"  previous default: pseudoinverse split, the paper's penalties {previous_ms:7.2f} ms  "
          f"(default / previous = {default_ms / previous_ms:.2f})")

    fitness = GaitFitness(speed, settings)
    genomes = _random_genomes(args.batch, seed=1)
    serial = _rate(SerialEvaluator(fitness), genomes)
    with PoolEvaluator(fitness, processes=args.processes) as pool:
        pooled = _rate(pool, genomes)
        processes = pool.processes
    print(f"{args.batch} random genomes in the Table 5 box (unplannable ones are cheap):")
    print(f"  serial              {serial:7.1f} evaluations/s")
    print(f"  pool of {processes:<2d}          {pooled:7.1f} evaluations/s  (x{pooled / serial:.2f})")


if __name__ == "__main__":
    main()
