"""A checkpointed, exactly reproducible DEAP genetic algorithm over a bounded real box.

The GA minimises a fitness given by a batch evaluator (see ``evaluators``).  Each
generation: tournament selection of ``population_size - elite_count`` parents,
DEAP's ``varAnd`` with simulated binary crossover (probability 0.8) and
polynomial mutation (probability 0.2) bounded to the box (Eq. 19's population
100, crossover 0.8, mutation 0.2), an optional repair, evaluation of the
changed individuals only, and elitism: the best ``elite_count`` of the hall of
fame are carried over unchanged.  The run stops when the best fitness has not
improved by more than ``tolerance`` for ``patience`` generations, at
``max_generations``, or when cancelled.

Reproducibility: DEAP's operators draw from the global ``random`` module.  The
run keeps its own state of that generator and installs it only around
initialisation, selection and variation, restoring the caller's state after, so
neither the evaluator, the callbacks nor other code drawing random numbers
disturb the run; a lock (``RUN_LOCK``) makes that block atomic, so runs in several
threads (a study's concurrent runs) each draw from their own state only.  After every
generation a checkpoint (population, generation,
hall of fame, logbook, generator state) is written atomically; a run killed at
any point and started again with the same arguments resumes from it and ends
with exactly the result of an uninterrupted run.

Checkpoints are data, never code: JSON (floats written by ``repr``, so exact; the
generator state as its 625 integers) with a SHA-256 of the content, which is
verified before anything in it is used; a file whose checksum does not match was
changed after it was written and is refused.  The checksum guards against damage and
careless edits, not against someone who can write the folder and recompute it; such a
file can still only hold numbers, each checked for type and range before use.  The
pickle checkpoints of version 1 are not loaded (they could run code): a run finding
one starts afresh under its new ``.json`` name, or is refused if given the old path.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import math
import random
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from deap import algorithms, base, creator, tools
from tqdm import tqdm

from heeltoe_optimizer.evaluators import BatchEvaluator
from heeltoe_ros.atomic_file import write_atomically
from heeltoe_ros.choices import Choice

CHECKPOINT_FORMAT = "heeltoe-ga-checkpoint"
CHECKPOINT_VERSION = 2
"""2: JSON with a checksum; 1 (pickle) is no longer read."""
_FITNESS_CLASS = "HeeltoeFitnessMin"
_INDIVIDUAL_CLASS = "HeeltoeIndividual"

class StopReason(Choice):
    """Why a GA or front search stopped (the strings of results, checkpoints and messages)."""

    CONVERGED = "converged"
    """The best fitness (the hypervolume for a front) did not improve for ``patience`` generations."""
    MAX_GENERATIONS = "max_generations"
    CANCELLED = "cancelled"


Repair = Callable[[list[float]], None]


class CheckpointError(RuntimeError):
    """A checkpoint is unreadable or belongs to a different run."""


@dataclass(frozen=True)
class Bounds:
    """A named box: ``lower[i] <= x[i] <= upper[i]`` (units those of each parameter)."""

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (len(self.names) == len(self.lower) == len(self.upper)) or not self.names:
            raise ValueError("names, lower and upper must be non-empty and of equal length")
        for name, low, up in zip(self.names, self.lower, self.upper):
            if not low < up:
                raise ValueError(f"bound of {name}: lower {low} must be below upper {up}")

    @property
    def size(self) -> int:
        return len(self.names)


PAPER_POPULATION_SIZE = 100
"""Eq. 19's GA population: the default of every GA and NSGA-II run (and the optimiser node's YAML)."""
DEFAULT_MAX_GENERATIONS = 100
"""Generation cap of a run by default (the optimiser node's YAML too).  The paper gives none; runs
usually stop earlier, converged (``GAConfig.patience``); the reproduction sweep ran with this cap."""


@dataclass(frozen=True)
class GAConfig:
    """GA settings; the defaults follow Eq. 19 where the paper gives a value."""

    population_size: int = PAPER_POPULATION_SIZE
    crossover_probability: float = 0.8
    mutation_probability: float = 0.2
    max_generations: int = DEFAULT_MAX_GENERATIONS
    patience: int = 15
    """Generations without improvement beyond ``tolerance`` before stopping."""
    tolerance: float = 1e-6
    """Smallest decrease of the best fitness that counts as an improvement (fitness units)."""
    tournament_size: int = 3
    elite_count: int = 2
    hall_of_fame_size: int = 10
    crossover_eta: float = 15.0
    """SBX distribution index: larger keeps children closer to their parents."""
    mutation_eta: float = 20.0
    """Polynomial-mutation distribution index."""
    gene_mutation_probability: float | None = None
    """Per-gene probability inside a mutated individual; ``None`` means 1/genes."""

    def __post_init__(self) -> None:
        if self.population_size < 2 or self.population_size % 2:
            raise ValueError("population_size must be an even number >= 2")
        if not 0 <= self.elite_count <= min(self.hall_of_fame_size, self.population_size - 2):
            raise ValueError("elite_count must lie in [0, min(hall_of_fame_size, population_size - 2)]")
        if self.max_generations < 0 or self.patience < 1:
            raise ValueError("max_generations must be >= 0 and patience >= 1")


@dataclass(frozen=True)
class GenerationRecord:
    """One logbook line: deterministic, identical for identical runs."""

    generation: int
    best_fitness: float
    """Best fitness found so far (the hall of fame's first)."""
    mean_fitness: float
    """Mean over the current population (non-finite values left out)."""
    evaluations: int
    """Fitness evaluations made in this generation."""


@dataclass(frozen=True)
class GenerationReport:
    """What the per-generation callback receives."""

    record: GenerationRecord
    best_individual: tuple[float, ...]
    evaluations_per_second: float


@dataclass(frozen=True)
class GAResult:
    best_individual: tuple[float, ...]
    best_fitness: float
    hall_of_fame: tuple[tuple[tuple[float, ...], float], ...]
    """(individual, fitness) pairs, best first."""
    history: tuple[GenerationRecord, ...]
    generations: int
    evaluations: int
    stop_reason: StopReason
    resumed_from: int | None = None
    """Generation of the checkpoint this call resumed from, or None for a fresh run."""


@dataclass
class _RunState:
    generation: int
    population: list[Any]
    hall_of_fame: tools.HallOfFame
    logbook: list[GenerationRecord]
    random_state: Any
    stall: int
    evaluations: int
    stop_reason: StopReason | None = None


RUN_LOCK = threading.RLock()
"""Held while a run's generator state is installed in ``random`` and while DEAP's classes are
created: runs in several threads of a process stay those of one thread."""


def deep_copied_individual(individual: Any, memo: dict[int, Any]) -> Any:
    """``copy.deepcopy`` of a DEAP individual (a list of immutable genes with attributes, e.g. its
    fitness) without the generic machinery, which took about a third of a run's own CPU (DEAP clones
    every parent and each hall-of-fame entry): the same class and genes, each attribute deep-copied."""
    duplicate = individual.__class__.__new__(individual.__class__)
    memo[id(individual)] = duplicate
    duplicate.extend(individual)
    duplicate.__dict__.update({name: copy.deepcopy(value, memo) for name, value in individual.__dict__.items()})
    return duplicate


def ensure_creator_classes() -> tuple[type, type]:
    """Create (once per process) the DEAP fitness and individual classes; return them."""
    with RUN_LOCK:
        if not hasattr(creator, _FITNESS_CLASS):
            creator.create(_FITNESS_CLASS, base.Fitness, weights=(-1.0,))
        if not hasattr(creator, _INDIVIDUAL_CLASS):
            creator.create(_INDIVIDUAL_CLASS, list, fitness=getattr(creator, _FITNESS_CLASS),
                           __deepcopy__=deep_copied_individual)
        return getattr(creator, _FITNESS_CLASS), getattr(creator, _INDIVIDUAL_CLASS)


def _build_toolbox(bounds: Bounds, config: GAConfig) -> base.Toolbox:
    low, up = list(bounds.lower), list(bounds.upper)
    indpb = config.gene_mutation_probability or 1.0 / bounds.size
    toolbox = base.Toolbox()
    toolbox.register("mate", tools.cxSimulatedBinaryBounded, eta=config.crossover_eta, low=low, up=up)
    toolbox.register(
        "mutate", tools.mutPolynomialBounded, eta=config.mutation_eta, low=low, up=up, indpb=indpb
    )
    toolbox.register("select", tools.selTournament, tournsize=config.tournament_size)
    return toolbox


@contextlib.contextmanager
def _run_random(state: _RunState) -> Iterator[None]:
    """Install the run's generator state in ``random`` for the block, then put the caller's back
    (holding ``RUN_LOCK``: no other thread's run draws in between)."""
    with RUN_LOCK:
        outer = random.getstate()
        random.setstate(state.random_state)
        try:
            yield
        finally:
            state.random_state = random.getstate()
            random.setstate(outer)


def _fingerprint(bounds: Bounds, config: GAConfig, seed: int, problem_key: str,
                 initial: tuple[tuple[float, ...], ...]) -> str:
    text = repr((asdict(bounds), asdict(config), seed, problem_key) + ((initial,) if initial else ()))
    return hashlib.sha256(text.encode()).hexdigest()


def _individual(individual_class: type, genes: Sequence[float], fitness: float | None) -> Any:
    individual = individual_class(float(g) for g in genes)
    if fitness is not None:
        individual.fitness.values = (fitness,)
    return individual


def _plain(individuals: Sequence[Any]) -> list[tuple[tuple[float, ...], float | None]]:
    return [
        (tuple(ind), ind.fitness.values[0] if ind.fitness.valid else None) for ind in individuals
    ]


def _previous_path(path: Path) -> Path:
    return path.with_name(path.name + ".prev")


def _checksum(payload: dict[str, Any]) -> str:
    """SHA-256 of the payload's canonical JSON (sorted keys, no spaces)."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def write_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` (JSON data) with its checksum to ``path`` atomically (heeltoe_ros.atomic_file's
    guarantee), keeping the former file as ``<path>.prev``; readable by this user only."""
    path = Path(path)
    text = json.dumps({"sha256": _checksum(payload), "checkpoint": payload}, sort_keys=True)
    write_atomically(path, text, mode=0o600, keep_previous=_previous_path(path))


def read_checkpoint(path: Path) -> dict[str, Any] | None:
    """The newest readable checkpoint at ``path`` (else its ``.prev``), or None if neither exists.

    A file that is not JSON (a torn write, or an old pickle) falls back to ``.prev``; a
    JSON file whose checksum does not match its content was modified and raises
    CheckpointError at once, without looking further.
    """
    path = Path(path)
    failures = []
    for candidate in (path, _previous_path(path)):
        if not candidate.exists():
            continue
        try:
            document = json.loads(candidate.read_bytes())
        except (OSError, UnicodeDecodeError, ValueError) as error:
            failures.append(f"{candidate}: not a JSON checkpoint (pickles of heeltoe < 2 are not loaded): {error}")
            continue
        payload = document.get("checkpoint") if isinstance(document, dict) else None
        if not isinstance(payload, dict):
            failures.append(f"{candidate}: not a {CHECKPOINT_FORMAT}")
            continue
        if document.get("sha256") != _checksum(payload):
            raise CheckpointError(f"{candidate}: checksum mismatch: the checkpoint was modified after it was "
                                  "written; refused (delete it to start the run afresh)")
        if payload.get("format") == CHECKPOINT_FORMAT:
            return payload
        failures.append(f"{candidate}: not a {CHECKPOINT_FORMAT}")
    if failures:
        raise CheckpointError("no readable checkpoint: " + "; ".join(failures))
    return None


def _checkpoint_payload(state: _RunState, fingerprint: str) -> dict[str, Any]:
    return {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "fingerprint": fingerprint,
        "generation": state.generation,
        "population": _plain(state.population),
        "hall_of_fame": _plain(state.hall_of_fame.items),
        "logbook": [asdict(record) for record in state.logbook],
        "random_state": state.random_state,
        "stall": state.stall,
        "evaluations": state.evaluations,
        "stop_reason": state.stop_reason,
    }


def _random_state(value: Any) -> tuple[int, tuple[int, ...], float | None]:
    """``random.getstate()`` from its JSON form [version, [625 ints], gauss_next], checked."""
    version, internal, gauss_next = value
    state = (int(version), tuple(int(word) for word in internal),
             None if gauss_next is None else float(gauss_next))
    random.Random().setstate(state)  # raises ValueError/TypeError for a malformed state
    return state


def _checked_individuals(entries: Any, bounds: Bounds, what: str) -> list[tuple[list[float], float | None]]:
    checked = []
    for genes, fitness in entries:
        genes = [float(g) for g in genes]
        if len(genes) != bounds.size or not all(lo <= g <= up for g, lo, up in zip(genes, bounds.lower, bounds.upper)):
            raise ValueError(f"{what}: an individual lies outside the bounds")
        if fitness is not None and math.isnan(float(fitness)):
            raise ValueError(f"{what}: a NaN fitness")
        checked.append((genes, None if fitness is None else float(fitness)))
    return checked


def _restore(payload: dict[str, Any], bounds: Bounds, config: GAConfig, individual_class: type) -> _RunState:
    """The run state a checkpoint holds; CheckpointError if any value has the wrong type or range."""
    try:
        population = _checked_individuals(payload["population"], bounds, "population")
        fame = _checked_individuals(payload["hall_of_fame"], bounds, "hall_of_fame")
        stop_reason = payload["stop_reason"]
        if stop_reason is not None and stop_reason not in tuple(StopReason):
            raise ValueError(f"unknown stop_reason {str(stop_reason)[:40]!r}")
        hall_of_fame = tools.HallOfFame(config.hall_of_fame_size)
        hall_of_fame.update([_individual(individual_class, g, f) for g, f in fame])
        return _RunState(
            generation=int(payload["generation"]),
            population=[_individual(individual_class, g, f) for g, f in population],
            hall_of_fame=hall_of_fame,
            logbook=[GenerationRecord(int(r["generation"]), float(r["best_fitness"]), float(r["mean_fitness"]),
                                      int(r["evaluations"])) for r in payload["logbook"]],
            random_state=_random_state(payload["random_state"]),
            stall=int(payload["stall"]),
            evaluations=int(payload["evaluations"]),
            stop_reason=None if stop_reason is None else StopReason(stop_reason),
        )
    except (KeyError, TypeError, ValueError, IndexError) as error:
        raise CheckpointError(f"checkpoint content is malformed: {error}") from None


def _evaluate(evaluator: BatchEvaluator, individuals: list[Any]) -> float:
    """Give each individual lacking one its fitness; return the evaluations per second."""
    pending = [ind for ind in individuals if not ind.fitness.valid]
    if not pending:
        return 0.0
    start = time.perf_counter()
    values = list(evaluator([list(ind) for ind in pending]))
    elapsed = time.perf_counter() - start
    if len(values) != len(pending):
        raise ValueError(f"evaluator returned {len(values)} values for {len(pending)} vectors")
    for ind, fitness in zip(pending, values):
        if isinstance(fitness, tuple):
            raise TypeError(f"evaluator returned {len(fitness)} objectives for {list(ind)}; this GA minimises one")
        value = float(fitness)
        if math.isnan(value):
            raise ValueError(f"evaluator returned NaN for {list(ind)}")
        ind.fitness.values = (value,)
    return len(pending) / elapsed if elapsed > 0 else math.inf


def _record(state: _RunState, evaluations: int) -> GenerationRecord:
    values = [ind.fitness.values[0] for ind in state.population]
    finite = [v for v in values if math.isfinite(v)]
    return GenerationRecord(
        generation=state.generation,
        best_fitness=state.hall_of_fame[0].fitness.values[0],
        mean_fitness=math.fsum(finite) / len(finite) if finite else math.inf,
        evaluations=evaluations,
    )


def _result(state: _RunState, resumed_from: int | None) -> GAResult:
    best = state.hall_of_fame[0]
    assert state.stop_reason is not None
    return GAResult(
        best_individual=tuple(best),
        best_fitness=best.fitness.values[0],
        hall_of_fame=tuple((tuple(ind), ind.fitness.values[0]) for ind in state.hall_of_fame),
        history=tuple(state.logbook),
        generations=state.generation,
        evaluations=state.evaluations,
        stop_reason=state.stop_reason,
        resumed_from=resumed_from,
    )


def run_ga(
    evaluator: BatchEvaluator,
    bounds: Bounds,
    config: GAConfig = GAConfig(),
    seed: int = 0,
    *,
    checkpoint_path: Path | str | None = None,
    problem_key: str = "",
    repair: Repair | None = None,
    initial: Sequence[Sequence[float]] = (),
    on_generation: Callable[[GenerationReport], None] | None = None,
    should_cancel: Callable[[], bool] | None = None,
    progress: bool = True,
) -> GAResult:
    """Minimise the evaluator's fitness over ``bounds``; resume from ``checkpoint_path`` if present.

    ``problem_key`` names what the evaluator computes (e.g. objective, speed, model
    fingerprint); a checkpoint whose seed, bounds, config or key differ is refused.
    ``repair`` may edit a new individual in place (e.g. order two genes) and must
    keep it inside the bounds.  ``initial`` individuals (at most the population, inside
    the bounds) replace the first random ones of generation 0, which are drawn all the
    same so the generator's sequence does not depend on them.  ``should_cancel`` is polled before each generation;
    a cancelled run returns its best so far and leaves a checkpoint to resume.
    Progress and ETA go to stderr unless ``progress`` is False.
    """
    _, individual_class = ensure_creator_classes()
    toolbox = _build_toolbox(bounds, config)
    seeds = tuple(tuple(float(g) for g in genes) for genes in initial)
    if len(seeds) > config.population_size or any(
            len(genes) != bounds.size or not all(lo <= g <= up for g, lo, up in zip(genes, bounds.lower, bounds.upper))
            for genes in seeds):
        raise ValueError(f"initial individuals must be at most {config.population_size} vectors inside the bounds")
    fingerprint = _fingerprint(bounds, config, seed, problem_key, seeds)
    path = Path(checkpoint_path) if checkpoint_path is not None else None

    payload = read_checkpoint(path) if path is not None else None
    resumed_from = None
    if payload is not None:
        if payload.get("version") != CHECKPOINT_VERSION or payload.get("fingerprint") != fingerprint:
            raise CheckpointError(f"{path} belongs to a different run (seed, bounds, config or problem)")
        state = _restore(payload, bounds, config, individual_class)
        resumed_from = state.generation
        if state.stop_reason is not None:
            return _result(state, resumed_from)
    else:
        state = _RunState(
            generation=0,
            population=[],
            hall_of_fame=tools.HallOfFame(config.hall_of_fame_size),
            logbook=[],
            random_state=random.Random(seed).getstate(),
            stall=0,
            evaluations=0,
        )
        with _run_random(state):
            state.population = [
                individual_class(random.uniform(lo, up) for lo, up in zip(bounds.lower, bounds.upper))
                for _ in range(config.population_size)
            ]
        for index, genes in enumerate(seeds):
            state.population[index] = individual_class(genes)
        if repair is not None:
            for ind in state.population:
                repair(ind)

    bar = tqdm(
        total=config.max_generations,
        initial=state.generation,
        desc="GA",
        unit="gen",
        file=sys.stderr,
        disable=not progress,
    )
    try:
        if not state.logbook:
            rate = _evaluate(evaluator, state.population)
            state.evaluations += config.population_size
            state.hall_of_fame.update(state.population)
            _finish_generation(state, config.population_size, rate, fingerprint, path, on_generation)
        while True:
            if state.generation >= config.max_generations:
                state.stop_reason = StopReason.MAX_GENERATIONS
            elif state.stall >= config.patience:
                state.stop_reason = StopReason.CONVERGED
            elif should_cancel is not None and should_cancel():
                state.stop_reason = StopReason.CANCELLED
                return _result(state, resumed_from)
            if state.stop_reason is not None:
                if path is not None:
                    write_checkpoint(path, _checkpoint_payload(state, fingerprint))
                return _result(state, resumed_from)

            previous_best = state.hall_of_fame[0].fitness.values[0]
            with _run_random(state):
                parents = toolbox.select(state.population, config.population_size - config.elite_count)
                offspring = algorithms.varAnd(
                    parents, toolbox, config.crossover_probability, config.mutation_probability
                )
            if repair is not None:
                for ind in offspring:
                    if not ind.fitness.valid:
                        repair(ind)
            evaluations = sum(1 for ind in offspring if not ind.fitness.valid)
            rate = _evaluate(evaluator, offspring)
            elites = [toolbox.clone(ind) for ind in state.hall_of_fame[: config.elite_count]]
            state.population = elites + offspring
            state.hall_of_fame.update(state.population)
            state.generation += 1
            state.evaluations += evaluations
            improved = previous_best - state.hall_of_fame[0].fitness.values[0] > config.tolerance
            state.stall = 0 if improved else state.stall + 1
            _finish_generation(state, evaluations, rate, fingerprint, path, on_generation)
            bar.update(1)
            bar.set_postfix(best=f"{state.hall_of_fame[0].fitness.values[0]:.6g}", evals_s=f"{rate:.0f}")
    finally:
        bar.close()


def _finish_generation(
    state: _RunState,
    evaluations: int,
    rate: float,
    fingerprint: str,
    path: Path | None,
    on_generation: Callable[[GenerationReport], None] | None,
) -> None:
    record = _record(state, evaluations)
    state.logbook.append(record)
    if path is not None:
        write_checkpoint(path, _checkpoint_payload(state, fingerprint))
    if on_generation is not None:
        on_generation(GenerationReport(record, tuple(state.hall_of_fame[0]), rate))
