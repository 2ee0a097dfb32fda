"""Runs two at a time on one worker pool (reproduction.concurrent_runs): each run is the one it
would be alone, records come back in order, a failure stops the others, and the pool serves
several threads and stops cleanly under them."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import threading
from dataclasses import dataclass

import pytest

from heeltoe_optimizer.evaluation import EvaluationSettings
from heeltoe_optimizer.evaluators import SerialEvaluator, WorkerPool, WorkerPoolStopped
from heeltoe_optimizer.genetic import Bounds, GAConfig, run_ga
from heeltoe_optimizer.pareto import ParetoConfig, ReferencePoint, run_nsga2
from heeltoe_optimizer.reproduction import studies
from heeltoe_optimizer.reproduction.concurrent_runs import run_concurrently
from heeltoe_optimizer.reproduction.pareto_study import run_pareto_study
from heeltoe_optimizer.reproduction.studies import run_velocity_sweep
from heeltoe_optimizer.shared_scores import ScoreBook
from heeltoe_patterns.pattern_store import OBJECTIVES

SQUARE = Bounds(names=("x0", "x1", "x2"), lower=(0.0, 0.0, -1.0), upper=(1.0, 1.0, 1.0))


def test_results_come_back_in_task_order_and_each_as_it_finishes():
    release_first = threading.Event()
    seen = []

    def first(cancelled):
        assert release_first.wait(30)
        return "first"

    def second(cancelled):
        release_first.set()  # the first finishes only once the second has run: both ran at once
        return "second"

    results = run_concurrently([first, second], 2, lambda index, result: seen.append((index, result)))
    assert results == ["first", "second"] and sorted(seen) == [(0, "first"), (1, "second")]
    assert run_concurrently([lambda c: 1, lambda c: 2, lambda c: 3], 1) == [1, 2, 3]


def test_a_failing_run_cancels_the_other_and_is_raised():
    other_cancelled = threading.Event()

    def failing(cancelled):
        raise ValueError("run broke")

    def patient(cancelled):
        for _ in range(3000):  # a run polling should_cancel before each generation (at most 30 s)
            if cancelled():
                other_cancelled.set()
                return "cancelled"
            threading.Event().wait(0.01)
        return "never cancelled"

    with pytest.raises(ValueError, match="run broke"):
        run_concurrently([patient, failing], 2)
    assert other_cancelled.wait(30)


@dataclass(frozen=True)
class Bowl:
    centre: float

    def __call__(self, x: list[float]) -> float:
        return math.fsum((v - self.centre) ** 2 for v in x)


@dataclass(frozen=True)
class TradeOff:
    def __call__(self, x: list[float]) -> tuple[float, float, float]:
        return x[0], math.sqrt(x[0]) - x[1], max(0.0, 0.2 - x[1])


class YieldingEvaluator(SerialEvaluator):
    """Serial, but lets the other threads run in the middle of every batch, as a pool does."""

    def __call__(self, vectors):
        threading.Event().wait(0.001)
        return super().__call__(vectors)


def test_ga_and_front_runs_in_threads_are_the_runs_alone():
    """With the interpreter switching threads every microsecond, two GA runs and two front searches
    at once each draw only from their own random state (genetic.RUN_LOCK)."""
    config = GAConfig(population_size=16, max_generations=30, patience=30)
    front_config = ParetoConfig(population_size=16, max_generations=20, patience=20,
                                reference=ReferencePoint(energy_per_metre=1.0, stability_margin_mm=0.0))
    tasks = [
        lambda c: run_ga(YieldingEvaluator(Bowl(0.25)), SQUARE, config, seed=1, progress=False),
        lambda c: run_nsga2(YieldingEvaluator(TradeOff()), SQUARE, front_config, seed=2, progress=False),
        lambda c: run_ga(YieldingEvaluator(Bowl(0.75)), SQUARE, config, seed=3, progress=False),
        lambda c: run_nsga2(YieldingEvaluator(TradeOff()), SQUARE, front_config, seed=4, progress=False),
    ]
    alone = [task(lambda: False) for task in tasks]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        together = run_concurrently(tasks, 2)
    finally:
        sys.setswitchinterval(interval)
    assert together == alone


@pytest.mark.slow  # starts a process pool
def test_one_pool_keeps_several_fitnesses_loaded_and_serves_threads_at_once():
    from heeltoe_testing.pool_fitness import CountedWarmUps

    with WorkerPool(processes=1) as pool:
        evaluators = [pool.evaluator(CountedWarmUps(name)) for name in ("a", "b", "a", "b")]
        assert [evaluator([[0.0]]) for evaluator in evaluators] == [[1.0]] * 4  # each warmed up once
        values = run_concurrently([lambda c, e=e: e([[0.0]] * 5) for e in evaluators], 2)
        assert values == [[1.0] * 5] * 4


@pytest.mark.slow  # starts a process pool
def test_a_thread_waiting_for_a_batch_of_a_terminated_pool_gets_an_error_not_a_hang():
    from heeltoe_testing.pool_fitness import SlowSum

    pool = WorkerPool(processes=1)
    evaluator = pool.evaluator(SlowSum(5.0))
    pool.evaluator(SlowSum(0.0))([[1.0]])  # the workers run
    failure: list[BaseException] = []
    sent = threading.Event()

    def wait_for_batch():
        sent.set()
        try:
            evaluator([[1.0], [2.0]])
        except WorkerPoolStopped as error:
            failure.append(error)

    waiter = threading.Thread(target=wait_for_batch)
    waiter.start()
    assert sent.wait(30)
    threading.Event().wait(0.5)  # the batch is out
    pool.terminate()
    waiter.join(30)
    assert not waiter.is_alive() and len(failure) == 1


def _records(runs) -> list[str]:
    return [json.dumps(dataclasses.replace(run, wall_time_s=0.0).to_json(), sort_keys=True) for run in runs]


def _front_records(outcome) -> str:
    payload = outcome.to_json()
    for record in payload["fronts"] + payload["single_objective"]:
        record.pop("wall_time_s"), record.pop("evaluations_per_second")
    return json.dumps(payload, sort_keys=True)


@pytest.mark.slow  # starts a process pool
def test_a_sweep_and_fronts_two_at_a_time_on_shared_scores_are_the_plain_ones():
    """The study as ``studies`` runs it (one pool, shared scores, two runs at a time) against each
    run alone and serial, as on main: the same records in the same order."""
    settings = EvaluationSettings()
    config = GAConfig(population_size=8, max_generations=3, patience=3)
    front_config = ParetoConfig(population_size=8, max_generations=3, patience=3)
    speeds = [0.75, 1.5]
    alone = run_velocity_sweep(speeds, OBJECTIVES, settings, config, seed=0, processes=1, progress=False)
    saved = []
    with WorkerPool(processes=2) as pool:
        book = ScoreBook(pool)
        together = run_velocity_sweep(speeds, OBJECTIVES, settings, config, seed=0, progress=False, pool=pool,
                                      scores=book, concurrent=2, on_run=lambda runs: saved.append(len(runs)))
        fronts = run_pareto_study(speeds, [0], settings, front_config, progress=False, log=lambda line: None,
                                  pool=pool, scores=book, concurrent=2)
    assert _records(together) == _records(alone) and saved == [1, 2, 3, 4]
    plain_fronts = run_pareto_study(speeds, [0], settings, front_config, processes=1, progress=False,
                                    log=lambda line: None)
    assert _front_records(fronts) == _front_records(plain_fronts)
    assert len(fronts.fronts) == 2


def _study_files(folder) -> dict[str, object]:
    """The study's results files without what records how they were run (wall times, rates, command, processes)."""
    def plain(value: object) -> object:
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items() if k not in ("wall_time_s", "evaluations_per_second", "command", "processes")}
        return [plain(v) for v in value] if isinstance(value, list) else value
    return {name: plain(json.loads((folder / name).read_text())) for name in ("sweep.json", "surface.json", "pareto.json")}


@pytest.mark.slow  # starts a process pool and runs three studies twice
def test_studies_beside_the_pool_write_what_they_write_in_turn(tmp_path, monkeypatch):
    """``studies.main`` on a pool runs the surface (in-process) and the sweep's figures in a thread
    beside the pool's studies: the same files as one study after the other in one process."""
    threads = []
    surface = studies.run_surface

    def recorded(*args, **kwargs):
        threads.append(threading.current_thread().name)
        return surface(*args, **kwargs)

    monkeypatch.setattr(studies, "run_surface", recorded)
    argv = ["sweep", "surface", "pareto", "--quick", "--speeds-kmh", "1.0", "--no-progress", "--step-deg", "10"]
    assert studies.main([*argv, "--processes", "2", "--output", str(tmp_path / "pool")]) == 0
    assert threads and all(name.startswith("beside") for name in threads)
    assert studies.main([*argv, "--processes", "1", "--output", str(tmp_path / "serial")]) == 0
    assert threads[-1] == threading.main_thread().name
    assert _study_files(tmp_path / "pool") == _study_files(tmp_path / "serial")
    assert sorted(p.name for p in (tmp_path / "pool").glob("*.png")) == sorted(
        p.name for p in (tmp_path / "serial").glob("*.png")) != []
