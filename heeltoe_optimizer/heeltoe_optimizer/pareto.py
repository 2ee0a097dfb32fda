"""The energy-stability trade-off: NSGA-II over the GA's genome, one Pareto front per speed.

Objectives: minimise energy per metre (Eq. 17, J/m) and maximise the stability margin
(Eq. 18, mm) of the gait a genome (``search_space``) stands for.  Constraints by
constraint-domination (Deb 2000): a gait without violations dominates any gait with
some; of two gaits with violations the one with the smaller total violation
(``constraint_violation``) dominates; two gaits with equal violation (in particular two
without) compare by Pareto dominance of their objectives.  The domination lives in the
fitness class (``ConstrainedFitness.dominates``), so DEAP's NSGA-II selection
(``selNSGA2``: non-dominated sorting and crowding distance) and its dominance-and-crowding
tournament (``selTournamentDCD``) apply it unchanged.  The selection runs as
``select_nsga2``: DEAP's, with the same result, its O(n^2) pairwise ``dominates`` calls in
Python done as one array comparison (``domination_matrix``).

Why NSGA-II and not NSGA-III: with two objectives the crowding distance spreads a front
evenly along its one dimension; NSGA-III's reference directions are meant for many (>= 3)
objectives, where crowding fails, and would add a choice (their number and scaling)
without a gain here.

Each generation: tournament (dominance, then crowding) picks ``population_size``
parents, DEAP's ``varAnd`` applies the same bounded SBX crossover and polynomial
mutation as the single-objective GA (``genetic``), the changed children are evaluated
and NSGA-II selects the next population from parents and children (elitist).  The
front is the population's first non-domination level of gaits without violations.

Quality: the hypervolume of the front (``hypervolume_2d``) against ``ReferencePoint``,
per generation.  The run stops at ``max_generations``, when the hypervolume of a non-empty
front has not grown by more than ``tolerance`` (relative) for ``patience`` generations, or
when cancelled.  The same batch evaluators as the GA (serial, pool, Dask, the ROS service
loop through ``MetricsLoopPoints``) return per genome the ``ObjectivePoint``
``(energy J/m, margin mm, violation)``.

Reproducibility and resumption as in ``genetic``: the run's own ``random`` state is
installed only around initialisation, selection and variation, and after every
generation a checkpoint of plain data (genes, objective points, generator state as
integers, records) is written with ``genetic.write_checkpoint``; a run started again
with the same arguments resumes and ends with exactly the uninterrupted run's result.
"""

from __future__ import annotations

import hashlib
import math
import random
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from deap import algorithms, base, creator, tools
from deap.tools.emo import assignCrowdingDist
from tqdm import tqdm

from heeltoe_optimizer.evaluation import (
    Constraints,
    EvaluationSettings,
    GaitMetrics,
    cached_model,
    evaluate_gait,
    evaluate_genome,
)
from heeltoe_optimizer.evaluators import BatchEvaluator, Fitness, memoised
from heeltoe_optimizer.genetic import (
    CHECKPOINT_FORMAT,
    DEFAULT_MAX_GENERATIONS,
    PAPER_POPULATION_SIZE,
    RUN_LOCK,
    Bounds,
    CheckpointError,
    StopReason,
    _run_random,
    deep_copied_individual,
    read_checkpoint,
    write_checkpoint,
)
from heeltoe_optimizer.objectives import EnergyMeasure
from heeltoe_optimizer.optimisation import RunOptions
from heeltoe_optimizer.penalties import penalty
from heeltoe_optimizer.realisability import constrained_fitness
from heeltoe_optimizer.search_space import TABLE3_GENOME, TABLE5_BOUNDS, decode, repair_hip_order
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import RobotModel

PARETO_ALGORITHM = "nsga2"
PARETO_CHECKPOINT_VERSION = 1
_INDIVIDUAL_CLASS = "HeeltoeParetoIndividual"

ObjectivePoint = tuple[float, float, float]
"""(energy per metre J/m, stability margin mm, total constraint violation; 0 = none)."""
Repair = Callable[[list[float]], None]


def constraint_violation(metrics: GaitMetrics) -> float:
    """Total constraint violation of a gait, 0 for none: the one place the Pareto search
    asks how far a gait is from allowed.

    Under the "realisable" constraints (the default) the realisability module's
    feasibility-first measure (``realisability.constrained_fitness`` of a zero objective:
    an offset that puts refused gaits behind planned ones, plus the scaled total
    violation); under the paper's, the paper's penalty (``penalties.penalty``).
    """
    if not metrics.violations:
        return 0.0
    if metrics.constraints == Constraints.PAPER:
        return penalty(metrics.violations)
    return constrained_fitness(0.0, metrics.violations)


def objective_point(metrics: GaitMetrics, energy_measure: EnergyMeasure = EnergyMeasure.POSITIVE) -> ObjectivePoint:
    """The Pareto search's view of a gait; a non-finite objective (unplanned gait) becomes 0.

    Such a gait always carries a planning violation, so the stand-in value only orders it
    among gaits with the same violation.
    """
    energy = metrics.energy(energy_measure)
    margin = metrics.stability_margin_mm
    return (energy if math.isfinite(energy) else 0.0, margin if math.isfinite(margin) else 0.0,
            constraint_violation(metrics))


@dataclass(frozen=True)
class ParetoFitness:
    """Per-genome ``ObjectivePoint`` at ``speed`` (m/s): picklable, pure, deterministic."""

    speed: float
    settings: EvaluationSettings

    def __call__(self, genome: Sequence[float]) -> ObjectivePoint:
        return objective_point(evaluate_genome(genome, self.speed, self.settings), self.settings.energy_measure)

    def warm_up(self) -> None:
        """Load the robot model and the compiled kernels (a pool worker calls it once at start)."""
        evaluate_genome(TABLE3_GENOME, self.speed, self.settings)


class MetricsEvaluator(Protocol):
    """What ``MetricsLoopPoints`` needs of an evaluator of gaits (e.g. ``ServiceLoopEvaluator``)."""

    speed: float
    model: RobotModel
    settings: EvaluationSettings

    def evaluate(self, parameters: Sequence[GaitParameters]) -> list[GaitMetrics]: ...


class MetricsLoopPoints:
    """A batch evaluator of ``ObjectivePoint``s over an evaluator of gait metrics (the service loop)."""

    def __init__(self, loop: MetricsEvaluator) -> None:
        self.loop = loop

    def __call__(self, genomes: list[list[float]]) -> list[ObjectivePoint]:
        gaits = [decode(g, self.loop.speed, self.loop.model, self.loop.settings.base) for g in genomes]
        return [objective_point(m, self.loop.settings.energy_measure) for m in self.loop.evaluate(gaits)]


@dataclass(frozen=True)
class ReferencePoint:
    """Hypervolume reference: the worst energy and the least margin a front member counts with.

    Defaults: 0 mm, the support's edge (a gait with a negative margin tips, so it adds no
    volume), and 300 J/m, above every single-objective optimum of the reproduction sweep
    (the costliest, max-stability at 1.25 km/h, 208 J/m) with room for the front's
    high-margin end.
    """

    energy_per_metre: float = 300.0
    stability_margin_mm: float = 0.0


@dataclass(frozen=True)
class ParetoConfig:
    """NSGA-II settings; variation as the single-objective GA's (Eq. 19 where it gives one)."""

    population_size: int = PAPER_POPULATION_SIZE
    crossover_probability: float = 0.8
    mutation_probability: float = 0.2
    max_generations: int = DEFAULT_MAX_GENERATIONS
    patience: int = 15
    """Generations without hypervolume growth beyond ``tolerance`` before stopping."""
    tolerance: float = 1e-6
    """Smallest relative growth of the hypervolume that counts as an improvement."""
    crossover_eta: float = 15.0
    mutation_eta: float = 20.0
    gene_mutation_probability: float | None = None
    """Per-gene probability inside a mutated individual; ``None`` means 1/genes."""
    reference: ReferencePoint = field(default_factory=ReferencePoint)

    def __post_init__(self) -> None:
        if self.population_size < 4 or self.population_size % 4:
            raise ValueError("population_size must be a multiple of 4 (NSGA-II's pairwise tournament), >= 4")
        if self.max_generations < 0 or self.patience < 1:
            raise ValueError("max_generations must be >= 0 and patience >= 1")
        for name in ("crossover_probability", "mutation_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], is {getattr(self, name)}")


@dataclass(frozen=True)
class FrontMember:
    genome: tuple[float, ...]
    energy_per_metre: float
    """J/m."""
    stability_margin_mm: float


@dataclass(frozen=True)
class ParetoRecord:
    """One generation's line: deterministic, identical for identical runs."""

    generation: int
    hypervolume: float
    """Of the front against the reference point, J/m x mm."""
    front_size: int
    feasible: int
    """Population members without violations."""
    min_energy: float
    """Least energy on the front (J/m); NaN for an empty front."""
    max_margin: float
    """Largest margin on the front (mm); NaN for an empty front."""
    evaluations: int


@dataclass(frozen=True)
class ParetoReport:
    """What the per-generation callback receives."""

    record: ParetoRecord
    front: tuple[FrontMember, ...]
    evaluations_per_second: float


@dataclass(frozen=True)
class ParetoResult:
    front: tuple[FrontMember, ...]
    """Non-dominated members without violations, by increasing energy."""
    history: tuple[ParetoRecord, ...]
    generations: int
    evaluations: int
    stop_reason: StopReason
    reference: ReferencePoint
    resumed_from: int | None = None


class ConstrainedFitness(base.Fitness):  # type: ignore[misc]  # deap has no type information: base.Fitness is Any
    """(energy J/m, margin mm) with weights (-1, +1) and Deb's constraint-domination."""

    weights = (-1.0, 1.0)

    def __init__(self, values: Sequence[float] = ()) -> None:
        super().__init__(values)
        self.violation = 0.0

    def dominates(self, other: base.Fitness, obj: slice = slice(None)) -> bool:
        if self.violation != other.violation:
            return bool(self.violation < other.violation)
        return bool(super().dominates(other, obj))

    def __hash__(self) -> int:
        return hash((self.wvalues, self.violation))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ConstrainedFitness) and (self.wvalues, self.violation) == (
            other.wvalues, other.violation)

    def __deepcopy__(self, memo: dict[int, Any]) -> ConstrainedFitness:
        copy = self.__class__()
        copy.wvalues, copy.violation = self.wvalues, self.violation
        return copy


def _individual_class() -> type:
    with RUN_LOCK:
        if not hasattr(creator, _INDIVIDUAL_CLASS):
            creator.create(_INDIVIDUAL_CLASS, list, fitness=ConstrainedFitness, __deepcopy__=deep_copied_individual)
        individual_class: type = getattr(creator, _INDIVIDUAL_CLASS)
        return individual_class


def _set_point(individual: Any, point: Fitness) -> None:
    if not isinstance(point, Sequence):
        raise ValueError(f"evaluator returned {point!r}, not an (energy, margin, violation) point, "
                         f"for {list(individual)}")
    energy, margin, violation = (float(v) for v in point)
    if any(math.isnan(v) for v in (energy, margin, violation)) or violation < 0.0:
        raise ValueError(f"evaluator returned {tuple(point)} for {list(individual)}")
    individual.fitness.values = (energy, margin)
    individual.fitness.violation = violation


def _point(individual: Any) -> list[float]:
    return [*individual.fitness.values, individual.fitness.violation]


def hypervolume_2d(points: Sequence[tuple[float, float]], reference: ReferencePoint) -> float:
    """Area (J/m x mm) of objective space dominated by ``points`` = (energy, margin) and
    dominating the reference: energy below ``reference.energy_per_metre``, margin above
    ``reference.stability_margin_mm``.  Dominated points and points outside add nothing.

    Sweep over margins from the highest down: in the band between two consecutive margins
    the dominated energies run from the least energy of the points at or above the band to
    the reference energy.
    """
    inside = sorted(((m, e) for e, m in points
                     if e < reference.energy_per_metre and m > reference.stability_margin_mm), reverse=True)
    area, least_energy = 0.0, math.inf
    for index, (margin, energy) in enumerate(inside):
        least_energy = min(least_energy, energy)
        below = inside[index + 1][0] if index + 1 < len(inside) else reference.stability_margin_mm
        area += (margin - below) * (reference.energy_per_metre - least_energy)
    return area


def domination_matrix(fitnesses: Sequence[ConstrainedFitness]) -> np.ndarray:
    """``D[i, j] = fitnesses[i].dominates(fitnesses[j])`` for every pair, as one (n, n) bool array.

    The same rule as ``ConstrainedFitness.dominates``: the smaller violation dominates; at equal
    violation, Pareto dominance of the weighted values (no worse in any, better in one).
    """
    if not fitnesses:
        return np.zeros((0, 0), dtype=bool)
    weighted = np.array([fitness.wvalues for fitness in fitnesses], dtype=float)
    violation = np.array([fitness.violation for fitness in fitnesses], dtype=float)
    better = np.zeros((len(fitnesses), len(fitnesses)), dtype=bool)
    worse = better.copy()
    for column in weighted.T:
        better |= column[:, None] > column[None, :]
        worse |= column[:, None] < column[None, :]
    dominates: np.ndarray = np.where(violation[:, None] != violation[None, :],
                                     violation[:, None] < violation[None, :], better & ~worse)
    return dominates


def sort_nondominated(individuals: Sequence[Any], k: int) -> list[list[Any]]:
    """DEAP's ``tools.sortNondominated(individuals, k)``, with the same fronts in the same order,
    its pairwise ``dominates`` calls (O(n^2) in Python, most of a front search's own time)
    replaced by one ``domination_matrix``.

    As DEAP: individuals with equal fitness (``ConstrainedFitness.__eq__``) are one entry,
    in order of first appearance; for i < j DEAP asks "i dominates j?" and only if not "j
    dominates i?"; the first front is the entries nobody dominates, in index order; each next
    front the entries whose last dominators are in the current front, in the order DEAP's
    release loop (the current front's entries in turn, each over whom it dominates in index
    order) brings their count of dominators to zero.
    """
    if k == 0:
        return []
    groups: dict[Any, list[Any]] = {}
    for ind in individuals:
        groups.setdefault(ind.fitness, []).append(ind)
    fitnesses = list(groups)
    dominates = domination_matrix(fitnesses)
    recorded = np.triu(dominates, 1) | np.tril(dominates & ~dominates.T, -1)
    remaining = recorded.sum(axis=0)
    current = np.flatnonzero(remaining == 0)
    fronts = [[ind for i in current.tolist() for ind in groups[fitnesses[i]]]]
    placed = len(fronts[-1])
    wanted = min(len(individuals), k)
    while placed < wanted:
        released = recorded[current]
        hits = released.sum(axis=0)
        remaining -= hits
        following = np.flatnonzero((remaining == 0) & (hits > 0))
        # DEAP appends an entry when its last dominator in the current front releases it:
        # by that dominator's place in the front, then (each releases in index order) by index.
        last_dominator = len(current) - 1 - np.argmax(released[::-1, following], axis=0)
        current = following[np.lexsort((following, last_dominator))]
        fronts.append([ind for i in current.tolist() for ind in groups[fitnesses[i]]])
        placed += len(fronts[-1])
    return fronts


def select_nsga2(individuals: Sequence[Any], k: int) -> list[Any]:
    """DEAP's ``tools.selNSGA2(individuals, k)`` (same individuals, same order, same crowding
    distances) over ``sort_nondominated``."""
    fronts = sort_nondominated(individuals, k)
    for front in fronts:
        assignCrowdingDist(front)
    chosen = [ind for front in fronts[:-1] for ind in front]
    rest = k - len(chosen)
    if rest > 0:
        chosen.extend(sorted(fronts[-1], key=lambda ind: ind.fitness.crowding_dist, reverse=True)[:rest])
    return chosen


def _front(population: Sequence[Any]) -> tuple[FrontMember, ...]:
    """The non-dominated members without violations (one per distinct genome), by energy."""
    feasible = [ind for ind in population if ind.fitness.violation == 0.0]
    dominated: list[bool] = np.asarray(domination_matrix([ind.fitness for ind in feasible]).any(axis=0)).tolist()
    members: dict[tuple[float, ...], FrontMember] = {}
    for ind, is_dominated in zip(feasible, dominated):
        if not is_dominated:
            energy, margin = ind.fitness.values
            members.setdefault(tuple(ind), FrontMember(tuple(ind), energy, margin))
    return tuple(sorted(members.values(), key=lambda m: (m.energy_per_metre, -m.stability_margin_mm, m.genome)))


def _record(generation: int, population: Sequence[Any], evaluations: int,
            reference: ReferencePoint) -> tuple[ParetoRecord, tuple[FrontMember, ...]]:
    front = _front(population)
    return ParetoRecord(
        generation=generation,
        hypervolume=hypervolume_2d([(m.energy_per_metre, m.stability_margin_mm) for m in front], reference),
        front_size=len(front),
        feasible=sum(1 for ind in population if ind.fitness.violation == 0.0),
        min_energy=min((m.energy_per_metre for m in front), default=math.nan),
        max_margin=max((m.stability_margin_mm for m in front), default=math.nan),
        evaluations=evaluations,
    ), front


@dataclass
class _ParetoState:
    generation: int
    population: list[Any]
    logbook: list[ParetoRecord]
    random_state: Any
    stall: int
    evaluations: int
    stop_reason: StopReason | None = None


def _plain_random_state(state: tuple[int, tuple[int, ...], float | None]) -> list[Any]:
    version, internal, gauss_next = state
    return [int(version), [int(v) for v in internal], gauss_next]


def _random_state_from_plain(plain: Sequence[Any]) -> tuple[int, tuple[int, ...], float | None]:
    version, internal, gauss_next = plain
    return int(version), tuple(int(v) for v in internal), gauss_next


def _fingerprint(bounds: Bounds, config: ParetoConfig, seed: int, problem_key: str,
                 initial: tuple[tuple[float, ...], ...]) -> str:
    return hashlib.sha256(repr((PARETO_ALGORITHM, asdict(bounds), asdict(config), seed, problem_key, initial)
                               ).encode()).hexdigest()


def _checkpoint_payload(state: _ParetoState, fingerprint: str) -> dict[str, Any]:
    """Plain data only: lists of numbers and strings."""
    return {
        "format": CHECKPOINT_FORMAT,
        "algorithm": PARETO_ALGORITHM,
        "version": PARETO_CHECKPOINT_VERSION,
        "fingerprint": fingerprint,
        "generation": state.generation,
        "genomes": [[float(g) for g in ind] for ind in state.population],
        "points": [_point(ind) for ind in state.population],
        "logbook": [asdict(record) for record in state.logbook],
        "random_state": _plain_random_state(state.random_state),
        "stall": state.stall,
        "evaluations": state.evaluations,
        "stop_reason": state.stop_reason,
    }


def _restore(payload: dict[str, Any], individual_class: type) -> _ParetoState:
    population = []
    for genes, point in zip(payload["genomes"], payload["points"]):
        individual = individual_class(float(g) for g in genes)
        _set_point(individual, point)
        population.append(individual)
    return _ParetoState(
        generation=payload["generation"], population=population,
        logbook=[ParetoRecord(**record) for record in payload["logbook"]],
        random_state=_random_state_from_plain(payload["random_state"]), stall=payload["stall"],
        evaluations=payload["evaluations"],
        stop_reason=None if payload["stop_reason"] is None else StopReason(payload["stop_reason"]))


def _evaluate(evaluator: BatchEvaluator, individuals: Sequence[Any]) -> tuple[int, float]:
    """Give each individual lacking one its point; return (evaluations, evaluations per second)."""
    pending = [ind for ind in individuals if not ind.fitness.valid]
    if not pending:
        return 0, 0.0
    start = time.perf_counter()
    points = list(evaluator([list(ind) for ind in pending]))
    elapsed = time.perf_counter() - start
    if len(points) != len(pending):
        raise ValueError(f"evaluator returned {len(points)} points for {len(pending)} vectors")
    for ind, point in zip(pending, points):
        _set_point(ind, point)
    return len(pending), (len(pending) / elapsed if elapsed > 0 else math.inf)


def _assign_crowding(population: list[Any]) -> None:
    """Crowding distances within the population's own fronts, as the tournament needs them."""
    for front in sort_nondominated(population, len(population)):
        assignCrowdingDist(front)


def _result(state: _ParetoState, reference: ReferencePoint, resumed_from: int | None) -> ParetoResult:
    assert state.stop_reason is not None
    return ParetoResult(front=_front(state.population), history=tuple(state.logbook), generations=state.generation,
                        evaluations=state.evaluations, stop_reason=state.stop_reason, reference=reference,
                        resumed_from=resumed_from)


def run_nsga2(
    evaluator: BatchEvaluator,
    bounds: Bounds,
    config: ParetoConfig = ParetoConfig(),
    seed: int = 0,
    *,
    checkpoint_path: Path | str | None = None,
    problem_key: str = "",
    repair: Repair | None = None,
    initial: Sequence[Sequence[float]] = (),
    on_generation: Callable[[ParetoReport], None] | None = None,
    should_cancel: Callable[[], bool] | None = None,
    progress: bool = True,
) -> ParetoResult:
    """The Pareto front of the evaluator's ``ObjectivePoint``s over ``bounds``; resume from
    ``checkpoint_path`` if present.

    Arguments as ``genetic.run_ga``'s: ``problem_key`` names what the evaluator computes
    (a checkpoint of another seed, bounds, config or key is refused), ``repair`` edits a
    new individual in place, ``initial`` individuals replace the first random ones of the
    first generation, ``should_cancel`` is polled before each generation (a cancelled run
    returns its front so far and keeps its checkpoint).
    """
    individual_class = _individual_class()
    low, up = list(bounds.lower), list(bounds.upper)
    toolbox = base.Toolbox()
    toolbox.register("mate", tools.cxSimulatedBinaryBounded, eta=config.crossover_eta, low=low, up=up)
    toolbox.register("mutate", tools.mutPolynomialBounded, eta=config.mutation_eta, low=low, up=up,
                     indpb=config.gene_mutation_probability or 1.0 / bounds.size)
    seeds = tuple(tuple(float(g) for g in genes) for genes in initial)
    if len(seeds) > config.population_size or any(
            len(genes) != bounds.size or not all(lo <= g <= hi for g, lo, hi in zip(genes, low, up)) for genes in seeds):
        raise ValueError(f"initial individuals must be at most {config.population_size} vectors inside the bounds")
    fingerprint = _fingerprint(bounds, config, seed, problem_key, seeds)
    path = Path(checkpoint_path) if checkpoint_path is not None else None

    payload = read_checkpoint(path) if path is not None else None
    resumed_from = None
    if payload is not None:
        if (payload.get("algorithm") != PARETO_ALGORITHM or payload.get("version") != PARETO_CHECKPOINT_VERSION
                or payload.get("fingerprint") != fingerprint):
            raise CheckpointError(f"{path} belongs to a different run (algorithm, seed, bounds, config or problem)")
        state = _restore(payload, individual_class)
        resumed_from = state.generation
        if state.stop_reason is not None:
            return _result(state, config.reference, resumed_from)
    else:
        state = _ParetoState(generation=0, population=[], logbook=[], random_state=random.Random(seed).getstate(),
                             stall=0, evaluations=0)
        with _run_random(state):  # type: ignore[arg-type]  # any object with a random_state
            state.population = [individual_class(random.uniform(lo, hi) for lo, hi in zip(low, up))
                                for _ in range(config.population_size)]
        for index, genes in enumerate(seeds):
            state.population[index] = individual_class(genes)
        if repair is not None:
            for ind in state.population:
                repair(ind)

    def finish_generation(evaluations: int, rate: float) -> None:
        record, front = _record(state.generation, state.population, evaluations, config.reference)
        previous = state.logbook[-1].hypervolume if state.logbook else None
        # Patience counts only once the front has a member: a search that has not yet found a
        # gait without violations has not converged (it runs on, up to max_generations).
        if previous is not None and record.front_size > 0:
            improved = record.hypervolume - previous > config.tolerance * max(abs(previous), 1e-12)
            state.stall = 0 if improved else state.stall + 1
        state.logbook.append(record)
        if path is not None:
            write_checkpoint(path, _checkpoint_payload(state, fingerprint))
        if on_generation is not None:
            on_generation(ParetoReport(record, front, rate))

    bar = tqdm(total=config.max_generations, initial=state.generation, desc="NSGA-II", unit="gen",
               file=sys.stderr, disable=not progress)
    try:
        if not state.logbook:
            evaluations, rate = _evaluate(evaluator, state.population)
            state.evaluations += evaluations
            state.population = select_nsga2(state.population, config.population_size)
            finish_generation(evaluations, rate)
        while True:
            if state.generation >= config.max_generations:
                state.stop_reason = StopReason.MAX_GENERATIONS
            elif state.stall >= config.patience:
                state.stop_reason = StopReason.CONVERGED
            elif should_cancel is not None and should_cancel():
                state.stop_reason = StopReason.CANCELLED
                return _result(state, config.reference, resumed_from)
            if state.stop_reason is not None:
                if path is not None:
                    write_checkpoint(path, _checkpoint_payload(state, fingerprint))
                return _result(state, config.reference, resumed_from)

            _assign_crowding(state.population)
            with _run_random(state):  # type: ignore[arg-type]
                parents = tools.selTournamentDCD(state.population, config.population_size)
                offspring = algorithms.varAnd(parents, toolbox, config.crossover_probability,
                                              config.mutation_probability)
            if repair is not None:
                for ind in offspring:
                    if not ind.fitness.valid:
                        repair(ind)
            evaluations, rate = _evaluate(evaluator, offspring)
            state.population = select_nsga2(state.population + offspring, config.population_size)
            state.generation += 1
            state.evaluations += evaluations
            finish_generation(evaluations, rate)
            bar.update(1)
            bar.set_postfix(hv=f"{state.logbook[-1].hypervolume:.6g}", front=state.logbook[-1].front_size)
    finally:
        bar.close()


@dataclass(frozen=True)
class GaitFront:
    """A front at one speed: the NSGA-II outcome and each member as gait parameters with its metrics."""

    speed: float
    """m/s."""
    result: ParetoResult
    parameters: tuple[GaitParameters, ...]
    metrics: tuple[GaitMetrics, ...]
    """Of each member, in the order of ``result.front`` (by increasing energy)."""


def pareto_problem_key(speed: float, settings: EvaluationSettings) -> str:
    """Names what a front search optimises (speed, settings, robot physics): a checkpoint's identity."""
    return f"{ParetoFitness(speed, settings)!r} model={cached_model(settings.urdf_path).fingerprint}"


def optimise_front(
    speed: float,
    settings: EvaluationSettings = EvaluationSettings(),
    config: ParetoConfig = ParetoConfig(),
    seed: int = 0,
    options: RunOptions = RunOptions(),
) -> GaitFront:
    """NSGA-II over ``TABLE5_BOUNDS`` at ``speed`` (m/s); every front member decoded and evaluated.

    ``options`` as for ``optimisation.optimise_gait`` (the reference gaits seed the first
    generation under the "realisable" constraints, as there); its ``evaluator``, if given, must
    return ``ObjectivePoint``s (e.g. ``MetricsLoopPoints`` over the service loop) and its
    ``on_generation`` receives ``ParetoReport``s.  Each distinct genome is evaluated once
    (``evaluators.memoised``), as in ``optimise_gait``.
    """
    with options.opened_evaluator(ParetoFitness(speed, settings)) as evaluator:
        result = run_nsga2(memoised(evaluator), TABLE5_BOUNDS, config, seed, checkpoint_path=options.checkpoint_path,
                           problem_key=pareto_problem_key(speed, settings), repair=repair_hip_order,
                           initial=options.initial_genomes(settings),
                           on_generation=options.on_generation,  # type: ignore[arg-type]
                           should_cancel=options.should_cancel, progress=options.progress)
    model = cached_model(settings.urdf_path)
    parameters = tuple(decode(member.genome, speed, model, settings.base) for member in result.front)
    return GaitFront(speed, result, parameters, tuple(evaluate_gait(p, model, settings) for p in parameters))
