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
  by its own costs; beside it the CPU this process used meanwhile (a LocalCluster's scheduler and
  nannies run in it, competing with the workers for the cores) and how evenly a batch's CPU fell
  on the workers (1.00: even; about 0: one worker did the batch); Dask on ``local_dask_cluster``
  with lean workers (as ``DaskEvaluator`` runs by default) and on a LocalCluster of Dask's
  defaults with its workers as started (sampling profiler, eager malloc trimming, housekeeping
  every 20-100 ms);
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
import resource
import statistics
import time
from collections.abc import Sequence
from pathlib import Path

from bench_optimizer import _plannable_genomes, _throughput

from heeltoe_optimizer.evaluation import EvaluationSettings, GaitFitness
from heeltoe_optimizer.evaluators import (
    BatchEvaluator,
    DaskEvaluator,
    Fitness,
    PoolEvaluator,
    SerialEvaluator,
    local_dask_cluster,
)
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


def _this_process_seconds() -> float:
    """User + system CPU s used so far by this process, all its threads (for Dask: the scheduler, the
    nannies and the client's event loop, which a LocalCluster runs here)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _cpu_use(fitness: GaitFitness, genomes: list[list[float]], processes: int, rounds: int, with_dask: bool) -> None:
    """Wall and CPU time (user + system) per evaluation, serial, on the pool and on Dask, and the cores
    each obtained; for the pool and Dask also this process's CPU (Dask's scheduler and nannies run
    here) and how evenly the batch's CPU fell on the workers.  Dask runs twice, each time beside
    serial and the pool in interleaved rounds and with no other cluster alive (an idle cluster's
    housekeeping takes CPU too): on ``local_dask_cluster`` with lean workers, as ``DaskEvaluator``
    is meant to run, and on a LocalCluster of Dask's defaults with its workers as started."""
    clusters: list[tuple[str, bool]] = [("", False)]
    if with_dask:
        clusters = [("Dask, local_dask_cluster", True), ("Dask, Dask's defaults", False)]
    print(f"CPU use over {rounds * len(genomes)} plannable evaluations each (ms of CPU per evaluation, user + "
          f"system; cores the evaluating processes obtained; cores this process used meanwhile; lowest / "
          f"highest worker CPU in a batch, median):")
    with PoolEvaluator(fitness, processes=processes) as pool:
        pool(genomes[:processes])
        pool_pids = [c.pid for c in multiprocessing.active_children() if c.pid is not None]
        for dask_name, lean in clusters:
            with contextlib.ExitStack() as stack:
                evaluators: dict[str, tuple[BatchEvaluator, list[int] | None]] = {
                    "serial": (SerialEvaluator(fitness), None), f"pool of {processes}": (pool, pool_pids)}
                if dask_name:
                    from distributed import Client, LocalCluster

                    cluster = stack.enter_context(local_dask_cluster(processes) if lean else LocalCluster(
                        n_workers=processes, threads_per_worker=1, processes=True, dashboard_address=None))
                    client = stack.enter_context(Client(cluster))
                    dask = stack.enter_context(DaskEvaluator(fitness, client, lean_workers=lean))
                    dask(genomes[: 8 * processes])
                    evaluators[dask_name] = (dask, list(client.run(os.getpid).values()))
                _print_cpu_use(evaluators, genomes, rounds)
    print(f"  ({_load()}; serial's CPU is this thread's, user and system together)")


def _print_cpu_use(evaluators: dict[str, tuple[BatchEvaluator, list[int] | None]], genomes: list[list[float]],
                   rounds: int) -> None:
    """``_cpu_use``'s figures for ``evaluators`` (name: evaluator, worker pids or None for this thread)."""
    totals = {name: [0.0, 0.0, 0.0, 0.0] for name in evaluators}  # wall, user, system, this process
    balance: dict[str, list[float]] = {name: [] for name in evaluators}
    for _ in range(rounds):
        for name, (evaluator, pids) in evaluators.items():
            before = [_user_system_seconds([pid]) for pid in pids or []]
            this_process, thread = _this_process_seconds(), time.thread_time()
            start = time.perf_counter()
            evaluator(genomes)
            wall = time.perf_counter() - start
            after = [_user_system_seconds([pid]) for pid in pids or []]
            if pids is None:
                user, system, here = time.thread_time() - thread, 0.0, 0.0
            else:
                user = sum(a[0] - b[0] for a, b in zip(after, before))
                system = sum(a[1] - b[1] for a, b in zip(after, before))
                here = _this_process_seconds() - this_process
                per_worker = [sum(a) - sum(b) for a, b in zip(after, before)]
                balance[name].append(min(per_worker) / max(max(per_worker), 1e-9))
            for index, value in enumerate((wall, user, system, here)):
                totals[name][index] += value
    count = rounds * len(genomes)
    serial_wall = totals["serial"][0]
    for name, (wall, user, system, here) in totals.items():
        line = (f"  {name:<26} {1e3 * (user + system) / count:5.2f} ms ({1e3 * user / count:.2f} + "
                f"{1e3 * system / count:.2f}), {(user + system) / wall:.2f} cores obtained")
        if balance[name]:
            line += f", this process {here / wall:.3f} cores, worker balance {statistics.median(balance[name]):.2f}"
        print(line + f", wall x{serial_wall / wall:.2f}")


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
        from distributed import Client

        with local_dask_cluster(args.processes) as cluster, Client(cluster) as client, DaskEvaluator(no_op, client) as dask:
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
