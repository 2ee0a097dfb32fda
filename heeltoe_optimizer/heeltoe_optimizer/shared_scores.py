"""Scores shared by every run at one speed: each distinct genome evaluated once per study.

The studies run, at each speed, a GA per objective and a front search, all from the same seed
and reference gaits: their first generations are the same 100 genomes, and the two GA runs
meet again later (about 190 common genomes of ~8,400 at 1 km/h).  What each asks of a genome
comes from one evaluation of it (plan, dynamics, checks: ``evaluation.evaluate_genome``), so
``GaitScores`` returns all of it at once: the GA fitness of each objective
(``GaitMetrics.fitness``, as ``GaitFitness`` gives it) and the front search's
``ObjectivePoint`` (as ``ParetoFitness`` gives it), computed by the same functions from the
same metrics, hence the same doubles.  ``SharedScores`` keeps them by genome
(``evaluators.MemoisedEvaluator``) and gives each run a batch evaluator of its own value;
``ScoreBook`` holds one ``SharedScores`` per problem (speed, settings but the objective,
robot model) for a whole command.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Sequence
from dataclasses import dataclass

from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_genome
from heeltoe_optimizer.evaluators import Fitness, MemoisedEvaluator, SerialEvaluator, WorkerPool
from heeltoe_optimizer.optimisation import problem_key
from heeltoe_optimizer.pareto import objective_point
from heeltoe_optimizer.search_space import TABLE3_GENOME
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective

POINT_COLUMNS = slice(len(OBJECTIVES), len(OBJECTIVES) + 3)
"""Where ``GaitScores``' values hold the front search's (energy J/m, margin mm, violation)."""


@dataclass(frozen=True)
class GaitScores:
    """Per genome at ``speed`` (m/s): the GA fitness of each objective (``OBJECTIVES`` order),
    then the ``ObjectivePoint``; picklable, pure, deterministic.  ``settings.objective`` is
    not used."""

    speed: float
    settings: EvaluationSettings

    def __call__(self, genome: Sequence[float]) -> tuple[float, ...]:
        metrics = evaluate_genome(genome, self.speed, self.settings)
        measure = self.settings.energy_measure
        return (*(metrics.fitness(objective, measure) for objective in OBJECTIVES), *objective_point(metrics, measure))

    def warm_up(self) -> None:
        """Load the robot model and the compiled kernels (a pool worker calls it once at start)."""
        evaluate_genome(TABLE3_GENOME, self.speed, self.settings)


class ScoreView:
    """A run's batch evaluator over ``SharedScores``: the values at ``columns`` of each genome's
    scores (an int: one float, the GA's fitness; a slice: a tuple, the front's point).
    ``requested``/``computed`` count this run's genomes and those it had evaluated."""

    memoised = True
    """Repeats are answered from the shared memory (``evaluators.memoised`` adds no other)."""

    def __init__(self, memo: MemoisedEvaluator, columns: int | slice) -> None:
        self.memo = memo
        self.columns = columns
        self.requested = 0
        self.computed = 0

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        rows, computed = self.memo.evaluate(vectors)
        self.requested += len(vectors)
        self.computed += computed
        return [_scores(row)[self.columns] for row in rows]


def _scores(row: Fitness) -> tuple[float, ...]:
    if not isinstance(row, tuple):
        raise TypeError(f"expected a row of scores, got {row!r}")
    return row


class SharedScores:
    """The ``GaitScores`` of every genome any run at one speed asked for, each evaluated once,
    on ``pool`` if given, else in this process."""

    def __init__(self, speed: float, settings: EvaluationSettings, pool: WorkerPool | None = None) -> None:
        self.scores = GaitScores(speed, dataclasses.replace(settings, objective=Objective.MIN_ENERGY))
        self.memo = MemoisedEvaluator(SerialEvaluator(self.scores) if pool is None else pool.evaluator(self.scores))

    def fitness_evaluator(self, objective: Objective) -> ScoreView:
        """The GA's batch evaluator of ``objective``: ``GaitFitness`` of it, per genome."""
        return ScoreView(self.memo, OBJECTIVES.index(objective))

    def point_evaluator(self) -> ScoreView:
        """The front search's batch evaluator: ``ParetoFitness``'s ``ObjectivePoint`` per genome."""
        return ScoreView(self.memo, POINT_COLUMNS)


class ScoreBook:
    """One ``SharedScores`` per problem (speed, settings but the objective, robot model) on one
    pool, for every run of a command to share."""

    def __init__(self, pool: WorkerPool | None = None) -> None:
        self.pool = pool
        self._shared: dict[str, SharedScores] = {}
        self._lock = threading.Lock()

    def at(self, speed: float, settings: EvaluationSettings) -> SharedScores:
        """The shared scores at ``speed`` (m/s) under ``settings`` (whatever its objective)."""
        key = problem_key(speed, dataclasses.replace(settings, objective=Objective.MIN_ENERGY))
        with self._lock:
            if key not in self._shared:
                self._shared[key] = SharedScores(speed, settings, self.pool)
            return self._shared[key]

    def fitness_evaluator(self, speed: float, settings: EvaluationSettings) -> ScoreView:
        """The GA's batch evaluator of ``settings.objective`` at ``speed``."""
        return self.at(speed, settings).fitness_evaluator(settings.objective)

    def point_evaluator(self, speed: float, settings: EvaluationSettings) -> ScoreView:
        """The front search's batch evaluator at ``speed``."""
        return self.at(speed, settings).point_evaluator()

