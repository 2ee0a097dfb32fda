"""Benchmark of parallel evaluation: what a process pool and Dask gain over serial, and what limits it.

Prints, in one run, with the machine's load average beside each figure:

- evaluations/s of plannable genomes serial, on a pool of ``--processes`` workers and on a
  Dask LocalCluster of as many (bench_optimizer's throughput run), with their ratios to
  serial (target, issue 17: >= 1.8x with 2 workers);
- the pool's own cost per batch: the same pool on a no-op fitness (the sum of the genes), a
  GA generation's batch of vectors out and its values back, against serial no-op;
- the CPU time the pool's workers got per second of wall time (cores obtained) and their CPU
  time per evaluation against serial's: a pool below 1.8x whose workers spend no more CPU per
  evaluation than serial is limited by the cores the machine leaves it, not by its own costs;
- the pool's start-up: from creating it to its first batch answered (processes started,
  modules imported, robot model loaded, kernels warmed up), which a study sharing one pool
  over its runs pays once;
- the share of a GA run's wall time spent in the parent (selection, variation, bookkeeping)
  rather than in evaluation, serial and pooled, and the speed-up Amdahl's law then allows.

    source scripts/env.sh && python bench/bench_parallel.py [--processes 2] [--no-dask]
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core per evaluation: set before numpy loads

import argparse
import math
import multiprocessing
import statistics
import time
from collections.abc import Sequence
from pathlib import Path

from bench_optimizer import _plannable_genomes, _throughput

from heeltoe_optimizer.evaluation import EvaluationSettings, GaitFitness
from heeltoe_optimizer.evaluators import BatchEvaluator, Fitness, PoolEvaluator, SerialEvaluator
from heeltoe_optimizer.genetic import GAConfig, run_ga
from heeltoe_optimizer.search_space import REFERENCE_GENOMES, TABLE5_BOUNDS, repair_hip_order

SPEED = 1.0 / 3.6
"""1 km/h, m/s."""


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (5 min {five:.2f}) on {os.cpu_count()} cores"


def _cpu_seconds(pids: Sequence[int]) -> float:
    """User + system CPU s used so far by the processes ``pids`` (Linux /proc)."""
    ticks = os.sysconf("SC_CLK_TCK")
    total = 0
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += int(fields[11]) + int(fields[12])  # utime, stime (fields 14 and 15 of stat)
    return total / ticks


def _cpu_use(fitness: GaitFitness, genomes: list[list[float]], processes: int, rounds: int) -> None:
    """Serial and pooled wall and CPU time per evaluation, and the cores the pool's workers got."""
    serial = SerialEvaluator(fitness)
    with PoolEvaluator(fitness, processes=processes) as pool:
        pool(genomes[:processes])
        workers = [child.pid for child in multiprocessing.active_children() if child.pid is not None]
        serial_wall = serial_cpu = pool_wall = pool_cpu = 0.0
        for _ in range(rounds):
            start, cpu = time.perf_counter(), time.process_time()
            serial(genomes)
            serial_wall += time.perf_counter() - start
            serial_cpu += time.process_time() - cpu
            start, cpu = time.perf_counter(), _cpu_seconds(workers)
            pool(genomes)
            pool_wall += time.perf_counter() - start
            pool_cpu += _cpu_seconds(workers) - cpu
    count = rounds * len(genomes)
    print(f"CPU use over {count} plannable evaluations each: serial {1e3 * serial_cpu / count:.2f} ms CPU per "
          f"evaluation ({serial_cpu / serial_wall:.2f} cores obtained), pool of {processes} "
          f"{1e3 * pool_cpu / count:.2f} ms CPU per evaluation in {len(workers)} workers "
          f"({pool_cpu / pool_wall:.2f} cores obtained); wall ratio x{serial_wall / pool_wall:.2f} ({_load()})")


def _batch_ms(evaluator: BatchEvaluator, vectors: list[list[float]], repeats: int) -> float:
    """Median ms of one batch, after one warm-up batch."""
    evaluator(vectors)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        evaluator(vectors)
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


class _TimedEvaluator:
    """Wraps a batch evaluator, adding up the wall time spent inside it."""

    def __init__(self, evaluator: BatchEvaluator) -> None:
        self.evaluator = evaluator
        self.seconds = 0.0

    def __call__(self, vectors: list[list[float]]) -> Sequence[Fitness]:
        start = time.perf_counter()
        values = self.evaluator(vectors)
        self.seconds += time.perf_counter() - start
        return values


def _ga_split(evaluator: BatchEvaluator, config: GAConfig) -> tuple[float, float]:
    """(wall s, s outside the evaluator) of a GA run at 1 km/h from the reference gaits."""
    timed = _TimedEvaluator(evaluator)
    start = time.perf_counter()
    run_ga(timed, TABLE5_BOUNDS, config, seed=0, repair=repair_hip_order, initial=REFERENCE_GENOMES, progress=False)
    wall = time.perf_counter() - start
    return wall, wall - timed.seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processes", type=int, default=2, help="pool and Dask workers (default 2)")
    parser.add_argument("--batch", type=int, default=400, help="plannable genomes per throughput run")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved throughput rounds")
    parser.add_argument("--generations", type=int, default=10, help="GA generations of the parent-share run")
    parser.add_argument("--no-dask", action="store_true", help="leave out the Dask LocalCluster")
    args = parser.parse_args()
    settings = EvaluationSettings()
    fitness = GaitFitness(SPEED, settings)
    print(f"parallel evaluation, constrained split, every check, 1 km/h; {_load()} at start")

    genomes = _plannable_genomes(args.batch, seed=2, speed=SPEED, settings=settings)
    _throughput(fitness, {"plannable": genomes}, args.processes, not args.no_dask, args.rounds)
    _cpu_use(fitness, genomes, args.processes, args.rounds)

    start = time.perf_counter()
    with PoolEvaluator(fitness, processes=args.processes) as pool:
        pool(genomes[: args.processes])
        print(f"pool start-up: {time.perf_counter() - start:.1f} s from creating a pool of {args.processes} to its "
              f"first batch answered, warmed up ({_load()})")
    config = GAConfig(max_generations=args.generations)
    generation = [list(g) for g in genomes[: config.population_size - config.elite_count]]
    no_op = math.fsum
    with PoolEvaluator(no_op, processes=args.processes) as pool:
        pooled_ms = _batch_ms(pool, generation, 50)
    serial_ms = _batch_ms(SerialEvaluator(no_op), generation, 50)
    evaluated_ms = _batch_ms(SerialEvaluator(fitness), generation, 1)
    print(f"pool overhead: a no-op batch of {len(generation)} vectors takes {pooled_ms:.2f} ms on the pool of "
          f"{args.processes} against {serial_ms:.3f} ms serial; the same batch evaluated serially takes "
          f"{evaluated_ms:.0f} ms, so the pool's own cost is {100 * pooled_ms / evaluated_ms:.1f} % of it ({_load()})")

    serial_wall, serial_parent = _ga_split(SerialEvaluator(fitness), config)
    with PoolEvaluator(fitness, processes=args.processes) as pool:
        pool(generation[: args.processes])  # the workers started and warmed up
        pooled_wall, pooled_parent = _ga_split(pool, config)
    share = serial_parent / serial_wall
    bound = 1.0 / (share + (1.0 - share) / args.processes)
    print(f"GA run (population {config.population_size}, {config.max_generations} generations): serial "
          f"{serial_wall:.1f} s, {100 * share:.1f} % of it in the parent; pool of {args.processes} {pooled_wall:.1f} s "
          f"(x{serial_wall / pooled_wall:.2f}), {pooled_parent:.2f} s in the parent; Amdahl's bound with that "
          f"serial share: x{bound:.2f} ({_load()})")


if __name__ == "__main__":
    main()
