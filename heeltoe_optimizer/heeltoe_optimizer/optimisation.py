"""Optimise Table 5's parameters for one speed: the GA over the genome, scored by ``GaitFitness``.

Under the realisability constraints the GA's first generation includes the
``search_space.REFERENCE_GENOMES`` (Table 3's gait and a stable reference gait, decoded
at the run's speed) unless ``seed_reference_gaits`` is False: the feasibility-first
ranking then starts from a realisable gait where one of them is realisable at that speed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from heeltoe_optimizer.evaluation import (
    Constraints,
    EvaluationSettings,
    GaitFitness,
    GaitMetrics,
    cached_model,
    evaluate_gait,
)
from heeltoe_optimizer.evaluators import BatchEvaluator, FitnessFunction, WorkerPool, memoised, open_evaluator
from heeltoe_optimizer.genetic import GAConfig, GAResult, GenerationRecord, GenerationReport, run_ga
from heeltoe_optimizer.realisability import REALISABLE_FITNESS_BOUND
from heeltoe_optimizer.search_space import REFERENCE_GENOMES, TABLE5_BOUNDS, decode, repair_hip_order
from heeltoe_planner.gait_parameters import GaitParameters


@dataclass(frozen=True)
class GaitOptimum:
    """The GA's outcome, its best genome as gait parameters, and that gait's metrics."""

    result: GAResult
    parameters: GaitParameters
    metrics: GaitMetrics
    first_realisable_generation: int | None
    """First generation whose best gait so far is realisable (0: the initial population);
    None if none was, or the constraints are the paper's (whose fitness does not say)."""


@dataclass(frozen=True)
class RunOptions:
    """How the GA runs, as opposed to what it optimises."""

    evaluator: BatchEvaluator | None = None
    """Batch evaluator to use (e.g. a ROS service loop); None opens one from the fields below."""
    pool: WorkerPool | None = None
    """Worker processes to evaluate on when no evaluator is given, shared by several runs
    (e.g. a study's), so they start and warm up once."""
    processes: int | None = None
    """Pool size when neither an evaluator nor a pool is given (None: all cores; 1: serial)."""
    scheduler_address: str | None = None
    """Dask scheduler to evaluate on when no evaluator is given."""
    checkpoint_path: Path | str | None = None
    on_generation: Callable[[GenerationReport], None] | None = None
    should_cancel: Callable[[], bool] | None = None
    progress: bool = True
    seed_reference_gaits: bool = True
    """Start the realisable-constraints GA from the reference gaits too (module docstring)."""

    def opened_evaluator(self, fitness: FitnessFunction) -> contextlib.AbstractContextManager[BatchEvaluator]:
        """The batch evaluator of ``fitness`` these options name, as a context: the given
        ``evaluator`` (left open), one on the shared ``pool``, or one opened for the run."""
        if self.evaluator is not None:
            return contextlib.nullcontext(self.evaluator)
        if self.pool is not None:
            return self.pool.evaluator(fitness)
        return open_evaluator(fitness, self.processes, self.scheduler_address)

    def initial_genomes(self, settings: EvaluationSettings) -> tuple[tuple[float, ...], ...]:
        """The genomes the first generation starts from besides random ones: the reference gaits
        under the realisable constraints, if ``seed_reference_gaits``."""
        return REFERENCE_GENOMES if self.seed_reference_gaits and settings.constraints == Constraints.REALISABLE else ()


def problem_key(speed: float, settings: EvaluationSettings) -> str:
    """Names what a run optimises (speed, settings, robot physics): a checkpoint's identity."""
    model = cached_model(settings.urdf_path)
    return f"{GaitFitness(speed, settings)!r} model={model.fingerprint}"


def first_realisable_generation(history: tuple[GenerationRecord, ...], settings: EvaluationSettings) -> int | None:
    """The first generation whose best-so-far fitness is that of a realisable gait."""
    if settings.constraints != Constraints.REALISABLE:
        return None
    return next((record.generation for record in history if record.best_fitness < REALISABLE_FITNESS_BOUND), None)


def optimise_gait(
    speed: float,
    settings: EvaluationSettings = EvaluationSettings(),
    config: GAConfig = GAConfig(),
    seed: int = 0,
    options: RunOptions = RunOptions(),
) -> GaitOptimum:
    """Run the GA over ``TABLE5_BOUNDS`` at ``speed`` (m/s) and evaluate the best gait found.

    Each distinct genome is evaluated once (``evaluators.memoised``): a repeat gets the value
    its first evaluation gave, so the run is the one without memoisation, to the bit."""
    with options.opened_evaluator(GaitFitness(speed, settings)) as evaluator:
        result = run_ga(
            memoised(evaluator),  # a genome asked for again is not evaluated again
            TABLE5_BOUNDS,
            config,
            seed,
            checkpoint_path=options.checkpoint_path,
            problem_key=problem_key(speed, settings),
            repair=repair_hip_order,
            initial=options.initial_genomes(settings),
            on_generation=options.on_generation,
            should_cancel=options.should_cancel,
            progress=options.progress,
        )
    model = cached_model(settings.urdf_path)
    parameters = decode(result.best_individual, speed, model, settings.base)
    return GaitOptimum(result, parameters, evaluate_gait(parameters, model, settings),
                       first_realisable_generation(result.history, settings))
