"""Benchmark of parallel evaluation: what a process pool and Dask gain over serial, and what limits it.

Prints, in one run, with the machine's load average beside each figure:

- evaluations/s of plannable genomes serial, on a pool of ``--processes`` workers and on a
  Dask LocalCluster of as many (bench_optimizer's throughput run), with their ratios to
  serial (target, issue 17: >= 1.8x with 2 workers);
- the pool's and Dask's own cost per batch: a no-op fitness (the sum of the genes), a GA
  generation's batch of vectors out and its values back, against serial no-op;
- the CPU time the pool's and Dask's workers got per second of wall time (cores obtained) and
  their CPU time per evaluation (user + system) against serial's: a pool below 1.8x whose workers
  spend no more CPU per evaluation than serial is limited by the cores the machine leaves it, not
  by its own costs; Dask's workers as Dask starts them (sampling profiler, eager malloc trimming)
  beside the lean ones ``DaskEvaluator`` makes by default;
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
import contextlib
import math
import multiprocessing
import statistics
import time
from collections.abc import Sequence
from pathlib import Path

from bench_optimizer import _plannable_genomes, _throughput

from heeltoe_optimizer.evaluation import EvaluationSettings, GaitFitness
from heeltoe_optimizer.evaluators import BatchEvaluator, DaskEvaluator, Fitness, PoolEvaluator, SerialEvaluator
from heeltoe_optimizer.genetic import GAConfig, run_ga
from heeltoe_optimizer.search_space import REFERENCE_GENOMES, TABLE5_BOUNDS, repair_hip_order

SPEED = 1.0 / 3.6
"""1 km/h, m/s."""


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (5 min {five:.2f}) on {os.cpu_count()} cores"


def _cpu_seconds(pids: Sequence[int]) -> float:
    """User + system CPU s used so far by the processes ``pids`` (Linux /proc)."""
    return sum(_user_system_seconds(pids))


def _user_system_seconds(pids: Sequence[int]) -> tuple[float, float]:
    """(user, system) CPU s used so far by the processes ``pids`` (Linux /proc)."""
    ticks = os.sysconf("SC_CLK_TCK")
    user = system = 0
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        user, system = user + int(fields[11]), system + int(fields[12])  # utime, stime (fields 14 and 15 of stat)
    return user / ticks, system / ticks


def _cpu_use(fitness: GaitFitness, genomes: list[list[float]], processes: int, rounds: int, with_dask: bool) -> None:
    """Wall and CPU time (user + system) per evaluation, serial, on the pool and on Dask (its workers
    as Dask starts them and as ``DaskEvaluator`` makes them lean), and the cores each obtained."""
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(PoolEvaluator(fitness, processes=processes))
        pool(genomes[:processes])
        evaluators: dict[str, tuple[BatchEvaluator, list[int] | None]] = {
            "serial": (SerialEvaluator(fitness), None),
            f"pool of {processes}": (pool, [c.pid for c in multiprocessing.active_children() if c.pid is not None])}
        if with_dask:
            from distributed import Client, LocalCluster

            for name, lean in (("Dask, workers as started", False), ("Dask, lean workers", True)):
                cluster = stack.enter_context(LocalCluster(n_workers=processes, threads_per_worker=1, processes=True,
                                                           dashboard_address=None))
                client = stack.enter_context(Client(cluster))
                evaluators[name] = (stack.enter_context(DaskEvaluator(fitness, client, lean_workers=lean)),
                                    list(client.run(os.getpid).values()))
        totals = {name: [0.0, 0.0, 0.0] for name in evaluators}  # wall, user, system
        for _ in range(rounds):
            for name, (evaluator, pids) in evaluators.items():
                start = time.perf_counter()
                user, system = (time.thread_time(), 0.0) if pids is None else _user_system_seconds(pids)
                evaluator(genomes)
                end_user, end_system = (time.thread_time(), 0.0) if pids is None else _user_system_seconds(pids)
                for index, value in enumerate((time.perf_counter() - start, end_user - user, end_system - system)):
                    totals[name][index] += value
    count = rounds * len(genomes)
    serial_wall = totals["serial"][0]
    print(f"CPU use over {count} plannable evaluations each (ms of CPU per evaluation, user + system):")
    for name, (wall, user, system) in totals.items():
        print(f"  {name:<26} {1e3 * (user + system) / count:5.2f} ms ({1e3 * user / count:.2f} + "
              f"{1e3 * system / count:.2f}), {(user + system) / wall:.2f} cores obtained, wall x{serial_wall / wall:.2f}")
    print(f"  ({_load()}; serial's CPU is this thread's, user and system together)")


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
    _cpu_use(fitness, genomes, args.processes, args.rounds, not args.no_dask)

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
    if not args.no_dask:
        from distributed import Client, LocalCluster

        with (LocalCluster(n_workers=args.processes, threads_per_worker=1, processes=True, dashboard_address=None)
              as cluster, Client(cluster) as client, DaskEvaluator(no_op, client) as dask):
            dask_ms = _batch_ms(dask, generation, 50)
        print(f"Dask overhead: the same no-op batch takes {dask_ms:.1f} ms on a LocalCluster of {args.processes} "
              f"workers (scheduler round trips), {100 * dask_ms / evaluated_ms:.1f} % of its serial evaluation "
              f"({_load()})")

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
