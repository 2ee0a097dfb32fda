"""Benchmark of the NSGA-II front search against the single-objective GA in the same run.

Both run at 1 km/h with the same population, generations, variation and one serial
in-process evaluator; neither may stop early.  Prints, for each, the wall time, the
evaluations, evaluations per second, and the share of the wall time spent outside the
evaluator (selection, variation, records, checkpoints none): the selection must not
dominate the cost.  The two runs evaluate different genomes (their populations differ),
so their per-evaluation cost differs a little for that reason alone; the overhead share
is the figure that isolates the algorithm.

    PYTHONPATH=heeltoe_planner:heeltoe_dynamics:heeltoe_optimizer \\
        .venv/bin/python bench/bench_pareto.py [--population 40 --generations 10] [--paper-setting]
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core per evaluation: set before numpy loads

import argparse
import time
from collections.abc import Callable, Sequence

from heeltoe_dynamics.contacts import Split
from heeltoe_optimizer.evaluation import Constraints, EvaluationSettings, GaitFitness
from heeltoe_optimizer.evaluators import SerialEvaluator
from heeltoe_optimizer.genetic import GAConfig, run_ga
from heeltoe_optimizer.pareto import ParetoConfig, ParetoFitness, run_nsga2
from heeltoe_optimizer.search_space import TABLE5_BOUNDS, repair_hip_order

SPEED = 1.0 / 3.6


class TimedEvaluator:
    """A batch evaluator that adds up the time spent inside it (s) and the vectors it scored."""

    def __init__(self, evaluator: Callable[[list[list[float]]], Sequence[object]]) -> None:
        self.evaluator, self.seconds, self.count = evaluator, 0.0, 0

    def __call__(self, vectors: list[list[float]]) -> Sequence[object]:
        start = time.perf_counter()
        values = self.evaluator(vectors)
        self.seconds += time.perf_counter() - start
        self.count += len(vectors)
        return values


def _report(name: str, wall: float, evaluator: TimedEvaluator) -> float:
    rate = evaluator.count / wall
    overhead = 1.0 - evaluator.seconds / wall
    print(f"  {name:<22} {wall:7.2f} s  {evaluator.count:6d} evaluations  {rate:7.1f} evaluations/s  "
          f"outside the evaluator {100 * overhead:5.1f} % ({1e3 * (wall - evaluator.seconds):.0f} ms)")
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=40, help="both runs (multiple of 4; default 40)")
    parser.add_argument("--generations", type=int, default=10, help="both runs (default 10)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--paper-setting", action="store_true",
                        help="the paper's setting (pseudoinverse split, printed penalties): ~50x cheaper evaluations, "
                             "so the selection's share shows most")
    args = parser.parse_args()
    settings = (EvaluationSettings(split=Split.PSEUDOINVERSE, constraints=Constraints.PAPER) if args.paper_setting
                else EvaluationSettings())
    never_converge = args.generations + 1

    ga_evaluator = TimedEvaluator(SerialEvaluator(GaitFitness(SPEED, settings)))
    ga_config = GAConfig(population_size=args.population, max_generations=args.generations, patience=never_converge)
    start = time.perf_counter()
    run_ga(ga_evaluator, TABLE5_BOUNDS, ga_config, args.seed, repair=repair_hip_order, progress=False)
    ga_wall = time.perf_counter() - start

    front_evaluator = TimedEvaluator(SerialEvaluator(ParetoFitness(SPEED, settings)))
    front_config = ParetoConfig(population_size=args.population, max_generations=args.generations,
                                patience=never_converge)
    start = time.perf_counter()
    result = run_nsga2(front_evaluator, TABLE5_BOUNDS, front_config, args.seed, repair=repair_hip_order,
                       progress=False)
    front_wall = time.perf_counter() - start

    setting = "paper setting" if args.paper_setting else "realisable setting (constrained split)"
    print(f"1 km/h, {setting}, population {args.population}, {args.generations} generations, "
          "serial in-process evaluator:")
    ga_rate = _report("single-objective GA", ga_wall, ga_evaluator)
    front_rate = _report("NSGA-II front search", front_wall, front_evaluator)
    print(f"  NSGA-II / GA evaluations per second: x{front_rate / ga_rate:.2f}"
          f"  (final front: {len(result.front)} members)")


if __name__ == "__main__":
    main()
