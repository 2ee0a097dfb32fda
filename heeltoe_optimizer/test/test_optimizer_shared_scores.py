"""Memoised evaluation (evaluators.MemoisedEvaluator) and the scores the runs at one speed share
(shared_scores): repeats are not evaluated again, and every run is the one without them, to the bit."""

from __future__ import annotations

import dataclasses
import json
import math
import struct
import threading
from dataclasses import dataclass

import pytest

from heeltoe_optimizer.evaluation import Constraints, EvaluationSettings, GaitFitness
from heeltoe_optimizer.evaluators import MemoisedEvaluator, SerialEvaluator, memoised, vector_key
from heeltoe_optimizer.genetic import Bounds, GAConfig, run_ga
from heeltoe_optimizer.pareto import ParetoConfig, ParetoFitness, ReferencePoint, run_nsga2
from heeltoe_optimizer.reproduction.records import KMH
from heeltoe_optimizer.reproduction.studies import run_velocity_sweep
from heeltoe_optimizer.search_space import REFERENCE_GENOMES, TABLE3_GENOME
from heeltoe_optimizer.shared_scores import GaitScores, ScoreBook
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective

SQUARE = Bounds(names=("x0", "x1"), lower=(0.0, 0.0), upper=(1.0, 1.0))


class CountingBatches:
    """A batch evaluator of sum(x) that records every batch it is given."""

    def __init__(self) -> None:
        self.batches: list[list[list[float]]] = []

    def __call__(self, vectors: list[list[float]]) -> list[float]:
        self.batches.append([list(v) for v in vectors])
        return [math.fsum(v) for v in vectors]


def _bits(values) -> list[bytes]:
    """Each float's 8 bytes: equality of these is equality to the bit (NaN included)."""
    return [struct.pack("<d", v) for v in values]


def test_each_distinct_vector_is_evaluated_once_and_repeats_get_its_value():
    inner = CountingBatches()
    memo = MemoisedEvaluator(inner)
    assert memo([[1.0, 2.0], [3.0, 4.0], [1.0, 2.0]]) == [3.0, 7.0, 3.0]
    assert inner.batches == [[[1.0, 2.0], [3.0, 4.0]]]  # the repeat within the batch is not sent
    assert memo([[3.0, 4.0], [0.5, 0.5], [1.0, 2.0]]) == [7.0, 1.0, 3.0]
    assert inner.batches[1] == [[0.5, 0.5]]
    assert memo([[1.0, 2.0]]) == [3.0] and len(inner.batches) == 2  # nothing new: nothing sent
    assert (memo.requested, memo.computed) == (7, 3)


def test_vectors_differing_in_any_bit_are_different_vectors():
    inner = CountingBatches()
    memo = MemoisedEvaluator(inner)
    nearby = math.nextafter(0.1, 1.0)
    memo([[0.1, 0.0], [nearby, 0.0], [0.1, -0.0]])
    assert len(inner.batches[0]) == 3
    assert vector_key([0.1, 0.0]) != vector_key([0.1, -0.0]) and vector_key((1, 2)) == vector_key([1.0, 2.0])


def test_a_failed_batch_raises_and_is_not_remembered():
    calls = []

    def flaky(vectors):
        calls.append(len(vectors))
        if len(calls) == 1:
            raise RuntimeError("worker lost")
        return [float(len(v)) for v in vectors]

    memo = MemoisedEvaluator(flaky)
    with pytest.raises(RuntimeError, match="worker lost"):
        memo([[1.0], [2.0]])
    assert memo([[1.0], [2.0]]) == [1.0, 1.0] and calls == [2, 2]


def test_a_vector_another_thread_is_evaluating_is_waited_for_not_sent_again():
    started, release = threading.Event(), threading.Event()
    sent = []

    def slow(vectors):
        sent.append([list(v) for v in vectors])
        started.set()
        assert release.wait(30)
        return [v[0] * 2.0 for v in vectors]

    memo = MemoisedEvaluator(slow)
    first: list[float] = []
    worker = threading.Thread(target=lambda: first.extend(memo([[1.0], [2.0]])))
    worker.start()
    assert started.wait(30)
    second: list[float] = []
    waiter = threading.Thread(target=lambda: second.extend(memo([[2.0], [3.0]])))
    waiter.start()
    for _ in range(3000):  # until the second batch has looked its vectors up (at most 30 s)
        if memo.requested == 4:
            break
        threading.Event().wait(0.01)
    release.set()
    worker.join(30)
    waiter.join(30)
    assert first == [2.0, 4.0] and second == [4.0, 6.0]
    assert sent == [[[1.0], [2.0]], [[3.0]]]  # [2.0] once, though both batches asked for it


def test_memoised_wraps_once():
    memo = memoised(CountingBatches())
    assert isinstance(memo, MemoisedEvaluator) and memoised(memo) is memo


@dataclass(frozen=True)
class Coarse:
    """A fitness on a grid of 1/8: many children land on a genome already evaluated."""

    def __call__(self, x: list[float]) -> float:
        return (round(8 * x[0]) / 8 - 0.3) ** 2 + (round(8 * x[1]) / 8 - 0.6) ** 2


def test_a_ga_run_is_the_same_with_and_without_memoisation():
    config = GAConfig(population_size=20, max_generations=25, patience=25)
    plain = run_ga(SerialEvaluator(Coarse()), SQUARE, config, seed=1, progress=False)
    memo = MemoisedEvaluator(SerialEvaluator(Coarse()))
    remembered = run_ga(memo, SQUARE, config, seed=1, progress=False)
    assert remembered == plain
    assert memo.requested == plain.evaluations and memo.computed < memo.requested  # repeats were skipped


@dataclass(frozen=True)
class CoarseTradeOff:
    def __call__(self, x: list[float]) -> tuple[float, float, float]:
        return x[0], math.sqrt(x[0]) - x[1], max(0.0, 0.2 - x[1])


def test_a_front_search_is_the_same_with_and_without_memoisation():
    config = ParetoConfig(population_size=20, max_generations=15, patience=15,
                          reference=ReferencePoint(energy_per_metre=1.0, stability_margin_mm=0.0))
    plain = run_nsga2(SerialEvaluator(CoarseTradeOff()), SQUARE, config, seed=2, progress=False)
    memo = MemoisedEvaluator(SerialEvaluator(CoarseTradeOff()))
    assert run_nsga2(memo, SQUARE, config, seed=2, progress=False) == plain
    assert memo.requested == plain.evaluations and memo.computed < memo.requested


GENOMES = [
    list(TABLE3_GENOME),
    *[list(g) for g in REFERENCE_GENOMES],
    [0.6, 0.45, 0.45, 0.8, 0.8, 0.0, 0.0, 0.0],  # long and crouched: outside the joint limits
    [0.1, 0.0, 0.0, 0.98, 0.98, 0.436, 0.436, -0.26],  # a shuffle at the box's corners
    [0.35, 0.2, 0.3, 0.85, 0.95, 0.1, 0.3, 0.1],
]


@pytest.mark.parametrize("constraints", [Constraints.REALISABLE, Constraints.PAPER])
def test_gait_scores_are_each_runs_own_fitness_to_the_bit(constraints):
    settings = EvaluationSettings(constraints=constraints)
    for speed in (0.5 * KMH, 1.5 * KMH):
        scores = GaitScores(speed, settings)
        for genome in GENOMES:
            row = scores(genome)
            expected = [GaitFitness(speed, dataclasses.replace(settings, objective=o))(genome) for o in OBJECTIVES]
            expected += list(ParetoFitness(speed, settings)(genome))
            assert _bits(row) == _bits(expected), genome


def _record(run) -> str:
    return json.dumps(dataclasses.replace(run, wall_time_s=0.0).to_json(), sort_keys=True)


def test_sweep_runs_sharing_scores_are_the_runs_without_and_share_the_first_generation():
    config = GAConfig(population_size=8, max_generations=3, patience=3)
    settings = EvaluationSettings()
    book = ScoreBook()
    shared = run_velocity_sweep([1.0], OBJECTIVES, settings, config, seed=0, progress=False, scores=book)
    alone = run_velocity_sweep([1.0], OBJECTIVES, settings, config, seed=0, processes=1, progress=False)
    assert [_record(r) for r in shared] == [_record(r) for r in alone]
    memo = book.at(1.0 * KMH, dataclasses.replace(settings, objective=Objective.MAX_STABILITY)).memo
    assert memo.requested == sum(r.evaluations for r in alone)
    assert memo.computed <= memo.requested - config.population_size  # generation 0 evaluated once for both
    assert book.at(1.0 * KMH, settings) is book.at(1.0 * KMH, dataclasses.replace(settings, objective="max_stability"))
    assert book.at(1.5 * KMH, settings) is not book.at(1.0 * KMH, settings)
