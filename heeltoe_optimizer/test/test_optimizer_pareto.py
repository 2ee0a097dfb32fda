"""NSGA-II front search (heeltoe_optimizer.pareto): hypervolume, constraint-domination, fronts, resumption."""

from __future__ import annotations

import json
import math
import random
from dataclasses import dataclass

import moocore
import numpy as np
import pytest
from deap import tools

from heeltoe_optimizer import pareto
from heeltoe_optimizer.evaluation import EvaluationSettings, cached_model, evaluate_gait
from heeltoe_optimizer.evaluators import DaskEvaluator, PoolEvaluator, SerialEvaluator
from heeltoe_optimizer.genetic import Bounds, CheckpointError, read_checkpoint
from heeltoe_optimizer.optimisation import RunOptions
from heeltoe_optimizer.pareto import (
    ConstrainedFitness,
    MetricsLoopPoints,
    ParetoConfig,
    ParetoFitness,
    ReferencePoint,
    domination_matrix,
    hypervolume_2d,
    objective_point,
    optimise_front,
    run_nsga2,
    select_nsga2,
    sort_nondominated,
)
from heeltoe_optimizer.search_space import TABLE5_BOUNDS, decode

UNIT_SQUARE = Bounds(names=("x0", "x1"), lower=(0.0, 0.0), upper=(1.0, 1.0))
UNIT_REFERENCE = ReferencePoint(energy_per_metre=1.0, stability_margin_mm=0.0)
MIN_X1 = 0.2


@dataclass(frozen=True)
class ConstrainedTradeOff:
    """energy = x0, margin = sqrt(x0) - x1, allowed only for x1 >= MIN_X1 (violation MIN_X1 - x1).

    The true front is x1 = MIN_X1: margin = sqrt(energy) - MIN_X1; against ``UNIT_REFERENCE`` its
    hypervolume is the integral over margins m in [0, 1 - MIN_X1] of 1 - (m + MIN_X1)^2.
    """

    def __call__(self, x: list[float]) -> tuple[float, float, float]:
        return x[0], math.sqrt(x[0]) - x[1], max(0.0, MIN_X1 - x[1])


TRUE_HYPERVOLUME = (1.0 - MIN_X1) - (1.0 - MIN_X1**3) / 3.0
SMALL = ParetoConfig(population_size=40, max_generations=40, patience=40, reference=UNIT_REFERENCE)


def _history(result):
    return [tuple(vars(record).values()) for record in result.history]


def test_hypervolume_matches_moocore_on_random_sets():
    rng = np.random.default_rng(0)
    reference = ReferencePoint(energy_per_metre=300.0, stability_margin_mm=-20.0)
    for size in (1, 2, 5, 30):
        points = np.column_stack([rng.uniform(50.0, 350.0, size), rng.uniform(-80.0, 120.0, size)])
        inside = points[(points[:, 0] < 300.0) & (points[:, 1] > -20.0)]
        # moocore minimises every objective: (energy, -margin) against (E_ref, -m_ref).
        expected = (moocore.hypervolume(np.column_stack([inside[:, 0], -inside[:, 1]]), ref=[300.0, 20.0])
                    if len(inside) else 0.0)
        assert hypervolume_2d([tuple(p) for p in points], reference) == pytest.approx(expected, rel=1e-12)


def test_hypervolume_matches_a_grid_count():
    points = [(1.0, 3.0), (2.0, 5.0), (2.5, 4.0), (4.0, 6.0), (0.5, -1.0)]  # (2.5, 4) is dominated
    reference = ReferencePoint(energy_per_metre=5.0, stability_margin_mm=0.0)
    step = 0.01
    energy, margin = np.meshgrid(np.arange(0.0, 5.0, step) + step / 2, np.arange(0.0, 7.0, step) + step / 2)
    covered = np.zeros_like(energy, dtype=bool)
    for e, m in points:
        covered |= (energy >= e) & (margin <= m)
    assert hypervolume_2d(points, reference) == pytest.approx(covered.sum() * step * step, abs=1e-9)
    assert hypervolume_2d(points, reference) == pytest.approx(4 * 3 + 3 * 2 + 1 * 1)


def test_constraint_domination_is_debs_rule():
    def fitness(energy, margin, violation):
        value = ConstrainedFitness((energy, margin))
        value.violation = violation
        return value

    feasible_poor, infeasible_great = fitness(500.0, -50.0, 0.0), fitness(10.0, 200.0, 1e-3)
    assert feasible_poor.dominates(infeasible_great) and not infeasible_great.dominates(feasible_poor)
    assert fitness(900.0, -90.0, 1.0).dominates(fitness(10.0, 200.0, 2.0))
    assert fitness(100.0, 20.0, 0.0).dominates(fitness(110.0, 20.0, 0.0))
    a, b = fitness(100.0, 20.0, 0.0), fitness(110.0, 30.0, 0.0)
    assert not a.dominates(b) and not b.dominates(a)
    assert fitness(1.0, 2.0, 0.0) != fitness(1.0, 2.0, 0.5)  # grouped apart in non-dominated sorting


def _tied_population(rng: random.Random, size: int) -> list:
    """Individuals with few distinct objective values and violations, so ties, equal fitnesses
    (grouped by DEAP's sort), equal values with different violations, and plain duplicates abound."""
    individual_class = pareto._individual_class()
    population = []
    for index in range(size):
        individual = individual_class([float(index)])
        individual.fitness.values = (float(rng.randint(0, 4)), float(rng.randint(-2, 2)))
        individual.fitness.violation = rng.choice((0.0, 0.0, 0.0, 0.5, 1.0, 2.5))
        population.append(individual)
    return population + [population[i] for i in range(0, size, 7)]  # the same individual twice


def test_domination_matrix_is_the_fitness_pairwise_rule():
    rng = random.Random(5)
    fitnesses = [ind.fitness for ind in _tied_population(rng, 40)]
    expected = np.array([[a.dominates(b) for b in fitnesses] for a in fitnesses])
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(domination_matrix(fitnesses), expected)


@pytest.mark.parametrize("seed", range(12))
def test_sort_and_selection_are_deaps_individual_for_individual(seed):
    """DEAP's own sortNondominated and selNSGA2 are the truth: the same individuals (by identity),
    in the same order, with the same crowding distances, for every k."""
    rng = random.Random(seed)
    population = _tied_population(rng, rng.randint(0, 60))
    for k in sorted({0, 1, len(population) // 3, len(population) // 2, len(population)}):
        ours, deaps = sort_nondominated(population, k), tools.sortNondominated(population, k)
        assert [[id(ind) for ind in front] for front in ours] == [[id(ind) for ind in front] for front in deaps]
        deap_selection = tools.selNSGA2(population, k)
        deap_distances = [ind.fitness.crowding_dist for ind in deap_selection]
        selection = select_nsga2(population, k)
        assert [id(ind) for ind in selection] == [id(ind) for ind in deap_selection]
        assert [ind.fitness.crowding_dist for ind in selection] == deap_distances


def test_a_front_search_is_the_one_with_deaps_selection(monkeypatch):
    """A whole NSGA-II run gives exactly the same history and front as with DEAP's sort and selection."""
    config = ParetoConfig(population_size=24, max_generations=12, patience=12, reference=UNIT_REFERENCE)
    ours = run_nsga2(SerialEvaluator(ConstrainedTradeOff()), UNIT_SQUARE, config, seed=2, progress=False)
    monkeypatch.setattr(pareto, "sort_nondominated", tools.sortNondominated)
    monkeypatch.setattr(pareto, "select_nsga2", tools.selNSGA2)
    deaps = run_nsga2(SerialEvaluator(ConstrainedTradeOff()), UNIT_SQUARE, config, seed=2, progress=False)
    assert _history(ours) == _history(deaps) and ours.front == deaps.front and len(ours.front) > 5


def test_front_approaches_the_known_constrained_front():
    result = run_nsga2(SerialEvaluator(ConstrainedTradeOff()), UNIT_SQUARE, SMALL, seed=4, progress=False)
    assert len(result.front) >= 20
    for member in result.front:
        assert member.genome[1] >= MIN_X1  # only allowed points
        true_margin = math.sqrt(member.energy_per_metre) - MIN_X1
        assert true_margin - 0.02 <= member.stability_margin_mm <= true_margin + 1e-12
    hypervolumes = [r.hypervolume for r in result.history]
    # Not monotone: once the first front fills the population, crowding may drop a member.
    assert hypervolumes[-1] > 1.2 * hypervolumes[0]
    # A staircase of ~40 points misses about range_e * range_m / (2 * 40) ~ 2 % of the true area.
    assert 0.95 * TRUE_HYPERVOLUME < hypervolumes[-1] <= TRUE_HYPERVOLUME
    assert result.history[-1].front_size == len(result.front)


@dataclass(frozen=True)
class LateFeasibility:
    """``ConstrainedTradeOff`` behind a wall: every point violates while x1 < 0.97, so the first
    generations have an empty front (hypervolume 0) and the search must go on to find members."""

    def __call__(self, x: list[float]) -> tuple[float, float, float]:
        return x[0], math.sqrt(x[0]) - x[1], max(0.0, 0.97 - x[1])


def test_an_empty_front_is_not_converged():
    config = ParetoConfig(population_size=8, max_generations=12, patience=2, reference=UNIT_REFERENCE)
    result = run_nsga2(SerialEvaluator(LateFeasibility()), UNIT_SQUARE, config, seed=3, progress=False)
    sizes = [record.front_size for record in result.history]
    assert sizes[0] == 0  # the run starts with no member (else this test checks nothing)
    first_member = next((g for g, size in enumerate(sizes) if size > 0), None)
    if first_member is None:  # never found one: it ran to the cap instead of "converging" at 0
        assert result.stop_reason == "max_generations" and result.generations == config.max_generations
    else:  # patience counted from the first member on, never over the empty generations
        assert first_member > config.patience or result.generations > config.patience
        assert result.generations >= first_member


@pytest.mark.slow  # three NSGA-II runs
def test_same_seed_same_run_other_seed_other_run():
    first = run_nsga2(SerialEvaluator(ConstrainedTradeOff()), UNIT_SQUARE, SMALL, seed=1, progress=False)
    second = run_nsga2(SerialEvaluator(ConstrainedTradeOff()), UNIT_SQUARE, SMALL, seed=1, progress=False)
    other = run_nsga2(SerialEvaluator(ConstrainedTradeOff()), UNIT_SQUARE, SMALL, seed=2, progress=False)
    assert first.front == second.front and _history(first) == _history(second)
    assert first.front != other.front


def test_cancelled_run_resumes_to_the_uninterrupted_result(tmp_path):
    evaluator = SerialEvaluator(ConstrainedTradeOff())
    uninterrupted = run_nsga2(evaluator, UNIT_SQUARE, SMALL, seed=3, progress=False)
    path = tmp_path / "front.ckpt"
    polls = iter(range(1000))
    cancelled = run_nsga2(evaluator, UNIT_SQUARE, SMALL, seed=3, checkpoint_path=path, progress=False,
                          should_cancel=lambda: next(polls) == 12)
    assert cancelled.stop_reason == "cancelled" and cancelled.generations == 12
    payload = read_checkpoint(path)
    json.dumps(payload)  # plain data: numbers, strings and lists only
    random.seed(123)  # the caller's generator must not matter
    resumed = run_nsga2(evaluator, UNIT_SQUARE, SMALL, seed=3, checkpoint_path=path, progress=False)
    assert resumed.resumed_from == 12
    assert resumed.front == uninterrupted.front and _history(resumed) == _history(uninterrupted)
    with pytest.raises(CheckpointError):
        run_nsga2(evaluator, UNIT_SQUARE, SMALL, seed=4, checkpoint_path=path, progress=False)


def test_initial_individuals_start_the_first_generation():
    on_the_front = (0.25, MIN_X1)  # energy 0.25, margin 0.3: no allowed point dominates it
    result = run_nsga2(SerialEvaluator(ConstrainedTradeOff()), UNIT_SQUARE,
                       ParetoConfig(population_size=8, max_generations=0, reference=UNIT_REFERENCE), seed=0,
                       initial=[on_the_front], progress=False)
    assert on_the_front in [member.genome for member in result.front]
    with pytest.raises(ValueError, match="inside the bounds"):
        run_nsga2(SerialEvaluator(ConstrainedTradeOff()), UNIT_SQUARE, SMALL, initial=[(2.0, 0.0)], progress=False)


def test_config_refuses_a_population_the_tournament_cannot_pair():
    with pytest.raises(ValueError, match="multiple of 4"):
        ParetoConfig(population_size=30)


# --- on gaits ----------------------------------------------------------------------------------

SPEED = 1.0 / 3.6
TINY = ParetoConfig(population_size=4, max_generations=1)
PAPER = EvaluationSettings(split="pseudoinverse", constraints="paper")
"""The paper's setting: evaluations ~50 times cheaper than the realisable default's, for the paths' equality."""


def test_gait_front_members_are_realisable_non_dominated_and_rescored_alike():
    """Under the realisable default the reference gaits seed the first generation, so even a
    tiny run has realisable members."""
    front = optimise_front(SPEED, EvaluationSettings(), TINY, seed=0, options=RunOptions(processes=1, progress=False))
    assert front.result.front, "no realisable gait in the tiny run"
    points = [(m.energy_per_metre, m.stability_margin_mm) for m in front.result.front]
    for (energy, margin), metrics in zip(points, front.metrics):
        assert metrics.feasible and metrics.realisable
        assert (metrics.energy_per_metre, metrics.stability_margin_mm) == (energy, margin)
        assert not any(e <= energy and m >= margin and (e, m) != (energy, margin) for e, m in points)


class _InProcessLoop:
    """The service loop's ``evaluate`` done in this process: a second path to the same metrics."""

    def __init__(self, settings: EvaluationSettings) -> None:
        self.speed, self.settings, self.model = SPEED, settings, cached_model(None)

    def evaluate(self, gaits):
        return [evaluate_gait(g, self.model, self.settings) for g in gaits]


@pytest.mark.slow  # starts a process pool and a dask cluster
def test_serial_pool_dask_and_loop_adapter_give_the_same_front():
    from distributed import Client, LocalCluster

    settings = PAPER
    fitness = ParetoFitness(SPEED, settings)

    def run(evaluator):
        return run_nsga2(evaluator, TABLE5_BOUNDS, ParetoConfig(population_size=8, max_generations=2), seed=5,
                         progress=False)

    serial = run(SerialEvaluator(fitness))
    with PoolEvaluator(fitness, processes=2) as pool:
        pooled = run(pool)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client, DaskEvaluator(fitness, client) as dask:
            distributed_run = run(dask)
    looped = run(MetricsLoopPoints(_InProcessLoop(settings)))
    assert serial.front == pooled.front == distributed_run.front == looped.front
    assert _history(serial) == _history(pooled) == _history(distributed_run) == _history(looped)


def test_objective_point_of_an_unplannable_gait_carries_its_planning_violation():
    model = cached_model(None)
    genome = list(TABLE5_BOUNDS.upper)  # longest steps at the highest hips
    metrics = evaluate_gait(decode(genome, 2.0, model), model, PAPER)
    energy, margin, violation = objective_point(metrics)
    assert not metrics.feasible and metrics.violations[0].kind in ("inverse_kinematics", "invalid_parameters")
    assert violation > 0.0 and math.isfinite(energy) and math.isfinite(margin)
