"""The GA on an analytic function: convergence, reproducibility, evaluators, checkpoints."""

from __future__ import annotations

import contextlib
import copy
import functools
import json
import math
import os
import pickle
import random
import signal
import subprocess
import sys
import textwrap
import time
import types
from dataclasses import dataclass
from pathlib import Path

import pytest

from heeltoe_optimizer.evaluators import (
    DaskEvaluator,
    PoolEvaluator,
    SerialEvaluator,
    WorkerLoadError,
    local_dask_cluster,
)
from heeltoe_optimizer.genetic import (
    Bounds,
    CheckpointError,
    GAConfig,
    GenerationReport,
    ensure_creator_classes,
    read_checkpoint,
    run_ga,
    write_checkpoint,
)

BOUNDS = Bounds(
    names=tuple(f"x{i}" for i in range(8)),
    lower=(-1.0, 0.0, -2.0, 0.5, -1.0, -1.0, 0.0, -3.0),
    upper=(1.0, 2.0, 0.0, 1.5, 1.0, 1.0, 0.3, 3.0),
)
OPTIMUM = (0.3, 1.2, -0.4, 0.9, -0.7, 0.0, 0.1, 2.0)
SMALL = GAConfig(population_size=40, max_generations=40, patience=8, tolerance=1e-9)


@dataclass(frozen=True)
class ShiftedSphere:
    """sum((x - centre)^2), each term scaled to the box width; minimum 0 at ``centre``."""

    centre: tuple[float, ...]

    def __call__(self, vector: list[float]) -> float:
        return math.fsum(
            ((x - c) / (up - lo)) ** 2
            for x, c, lo, up in zip(vector, self.centre, BOUNDS.lower, BOUNDS.upper)
        )


SPHERE = ShiftedSphere(OPTIMUM)
DISTANCE = functools.partial(math.dist, OPTIMUM)
"""Euclidean distance to the optimum: built from the standard library only, so pool workers
can unpickle it whatever name the test runner gives this module."""


def _history(result):
    return [(r.generation, r.best_fitness, r.mean_fitness, r.evaluations) for r in result.history]


def test_converges_near_the_known_optimum():
    config = GAConfig(population_size=60, max_generations=150, patience=30, tolerance=1e-10)
    result = run_ga(SerialEvaluator(SPHERE), BOUNDS, config, seed=3, progress=False)
    assert result.best_fitness < 1e-3
    for x, c, lo, up in zip(result.best_individual, OPTIMUM, BOUNDS.lower, BOUNDS.upper):
        assert abs(x - c) < 0.03 * (up - lo)
    assert all(lo <= x <= up for x, lo, up in zip(result.best_individual, BOUNDS.lower, BOUNDS.upper))
    bests = [r.best_fitness for r in result.history]
    assert bests == sorted(bests, reverse=True)  # elitism: the best never gets worse


class _PlainIndividual(list):  # type: ignore[type-arg]
    """An individual without ``deep_copied_individual``: ``copy.deepcopy``'s generic path."""


@pytest.mark.parametrize("individual_class", ["ga", "pareto"])
def test_an_individual_copies_as_the_generic_deepcopy_does(individual_class):
    from heeltoe_optimizer import pareto

    cls = ensure_creator_classes()[1] if individual_class == "ga" else pareto._individual_class()
    original = cls([0.1, -2.5, 3.0])
    original.fitness.values = (1.5,) if individual_class == "ga" else (70.0, 12.0)
    if individual_class == "pareto":
        original.fitness.violation = 0.25
    original.fitness.crowding_dist = 0.7  # the fitness's own __deepcopy__ decides what carries over
    plain = _PlainIndividual(original)
    plain.fitness = original.fitness
    fast, generic = copy.deepcopy(original), copy.deepcopy(plain)
    assert type(fast) is cls and list(fast) == list(generic) == list(original)
    assert fast.fitness is not original.fitness and type(fast.fitness) is type(generic.fitness)
    assert vars(fast.fitness) == vars(generic.fitness) and fast.fitness.valid
    fast[0] = 9.0
    fast.fitness.values = (0.0,) if individual_class == "ga" else (0.0, 0.0)
    assert original[0] == 0.1 and original.fitness.values == plain.fitness.values
    shared = [original, original]
    twice = copy.deepcopy(shared)
    assert twice[0] is twice[1] and twice[0] is not original  # the memo keeps shared references shared


def test_same_seed_same_run_and_other_seed_other_run():
    first = run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=11, progress=False)
    second = run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=11, progress=False)
    other = run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=12, progress=False)
    assert first.best_individual == second.best_individual
    assert _history(first) == _history(second)
    assert first.best_individual != other.best_individual


def test_global_random_state_neither_disturbs_nor_is_disturbed():
    def noisy_evaluator(vectors):
        random.random()  # the caller's code drawing numbers between generations
        return [SPHERE(v) for v in vectors]

    random.seed(99)
    expected_next = random.random()
    random.seed(99)
    noisy = run_ga(noisy_evaluator, BOUNDS, SMALL, seed=5, progress=False)
    clean = run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=5, progress=False)
    assert noisy.best_individual == clean.best_individual
    draws = len(noisy.history)
    random.seed(99)
    for _ in range(draws):
        random.random()
    expected_after = random.random()
    random.seed(99)
    run_ga(noisy_evaluator, BOUNDS, SMALL, seed=5, progress=False)
    assert random.random() == expected_after != expected_next


@pytest.mark.slow  # starts a process pool and a dask cluster
def test_serial_pool_and_dask_give_the_same_run():
    from distributed import Client, LocalCluster

    serial = run_ga(SerialEvaluator(DISTANCE), BOUNDS, SMALL, seed=7, progress=False)
    with PoolEvaluator(DISTANCE, processes=2) as pool:
        pooled = run_ga(pool, BOUNDS, SMALL, seed=7, progress=False)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client, DaskEvaluator(DISTANCE, client) as dask:
            distributed_run = run_ga(dask, BOUNDS, SMALL, seed=7, progress=False)
    assert serial.best_individual == pooled.best_individual == distributed_run.best_individual
    assert _history(serial) == _history(pooled) == _history(distributed_run)


@pytest.mark.slow  # starts a dask cluster
def test_lean_dask_workers_stop_sampling_and_give_the_same_values():
    from distributed import Client, LocalCluster

    vectors = [[0.1 * i] * 8 for i in range(5)]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            def profiling(dask_worker):  # cloudpickle sends it by value
                return sorted(set(dask_worker.periodic_callbacks) & {"profile", "profile-cycle"})

            assert list(client.run(profiling).values()) == [["profile", "profile-cycle"]]  # as Dask starts it
            with DaskEvaluator(DISTANCE, client, lean_workers=True) as dask:
                assert dask(vectors) == SerialEvaluator(DISTANCE)(vectors)
            assert list(client.run(profiling).values()) == [[]]


@pytest.mark.slow  # starts a dask cluster of two worker processes
def test_local_dask_cluster_keeps_house_less_often_and_each_chunk_runs_on_its_own_worker():
    from distributed import Client

    with local_dask_cluster(2) as cluster, Client(cluster) as client:
        def housekeeping(dask_worker):  # cloudpickle sends it by value
            callbacks = dask_worker.periodic_callbacks
            return "profile" in callbacks, [callbacks[name].callback_time for name in ("tick", "memory_monitor", "monitor")]

        assert list(client.run(housekeeping).values()) == [(False, [1000, 1000, 5000])] * 2  # Dask: True, 20, 100, 500 ms
        assert cluster.scheduler.periodic_callbacks["tick"].callback_time == 1000
        assert [nanny.periodic_callbacks["memory_monitor"].callback_time for nanny in cluster.workers.values()] == [1000] * 2
        pids = client.run(os.getpid)  # worker address: its process id

        def worker_pid(vector):
            return os.getpid()

        with DaskEvaluator(worker_pid, client) as dask:
            for _ in range(5):  # chunk k (vectors k, k + 2, ...) on the k-th worker by address, every batch
                assert dask([[float(i)] * 8 for i in range(6)]) == [pids[a] for a in sorted(pids)] * 3


def test_a_fitness_the_workers_cannot_load_fails_instead_of_hanging():
    with PoolEvaluator(_fitness_from_nowhere(), processes=1) as pool:
        with pytest.raises(WorkerLoadError, match="could not load"):
            pool([[0.0] * 8])


def _fitness_from_nowhere():
    """A picklable fitness whose module the workers cannot import."""
    module = types.ModuleType("heeltoe_module_only_in_the_parent")
    exec("def fitness(vector):\n    return 0.0\n", module.__dict__)
    sys.modules[module.__name__] = module
    return module.fitness


def test_stops_on_convergence_before_max_generations():
    flat = run_ga(lambda vs: [1.0] * len(vs), BOUNDS, SMALL, seed=1, progress=False)
    assert flat.stop_reason == "converged"
    assert flat.generations == SMALL.patience
    capped = run_ga(SerialEvaluator(SPHERE), BOUNDS, GAConfig(population_size=20, max_generations=3),
                    seed=1, progress=False)
    assert capped.stop_reason == "max_generations" and capped.generations == 3


def test_callback_reports_and_repair_applies():
    reports: list[GenerationReport] = []

    def order_first_two(individual):
        individual[0], individual[1] = sorted(individual[:2])

    seen = []

    def evaluator(vectors):
        seen.extend(vectors)
        return [SPHERE(v) for v in vectors]

    result = run_ga(evaluator, BOUNDS, SMALL, seed=2, repair=order_first_two,
                    on_generation=reports.append, progress=False)
    assert [r.record.generation for r in reports] == list(range(result.generations + 1))
    assert all(r.evaluations_per_second > 0 for r in reports)
    assert reports[-1].record.best_fitness == result.best_fitness
    assert all(v[0] <= v[1] for v in seen)


def test_cancelled_run_resumes_to_the_uninterrupted_result(tmp_path):
    uninterrupted = run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=4, progress=False)
    checkpoint = tmp_path / "ga.json"
    polls = iter(range(100))
    cancelled = run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=4, checkpoint_path=checkpoint,
                       should_cancel=lambda: next(polls) >= 5, progress=False)
    assert cancelled.stop_reason == "cancelled" and cancelled.generations == 5
    resumed = run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=4, checkpoint_path=checkpoint,
                     progress=False)
    assert resumed.resumed_from == 5
    assert resumed.best_individual == uninterrupted.best_individual
    assert _history(resumed) == _history(uninterrupted)
    again = run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=4, checkpoint_path=checkpoint,
                   progress=False)
    assert again.best_individual == uninterrupted.best_individual  # a finished run is not redone


def test_checkpoint_keeps_the_previous_one_and_falls_back_to_it(tmp_path):
    path = tmp_path / "ga.json"
    run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=4, checkpoint_path=path, progress=False)
    latest = read_checkpoint(path)
    previous = json.loads((tmp_path / "ga.json.prev").read_bytes())["checkpoint"]
    assert previous["generation"] == latest["generation"]  # the last write only marked it finished
    assert latest["stop_reason"] is not None and previous["stop_reason"] is None
    path.write_bytes(b"torn write")
    assert read_checkpoint(path)["stop_reason"] is None
    assert not list(tmp_path.glob("*.tmp"))


def test_checkpoint_of_another_run_is_refused(tmp_path):
    path = tmp_path / "ga.json"
    run_ga(SerialEvaluator(SPHERE), BOUNDS, GAConfig(population_size=10, max_generations=2),
           seed=4, checkpoint_path=path, progress=False)
    with pytest.raises(CheckpointError, match="different run"):
        run_ga(SerialEvaluator(SPHERE), BOUNDS, GAConfig(population_size=10, max_generations=2),
               seed=5, checkpoint_path=path, progress=False)
    write_checkpoint(path, {"format": "something else"})
    (tmp_path / "ga.json.prev").unlink()
    with pytest.raises(CheckpointError, match="no readable checkpoint"):
        read_checkpoint(path)


class _PlantedCode:
    """Unpickling this creates the file ``marker``: proof that loading ran code."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_planted_pickle_checkpoint_is_not_executed(tmp_path):
    path, marker = tmp_path / "ga.json", tmp_path / "code_ran"
    path.write_bytes(pickle.dumps({"format": "heeltoe-ga-checkpoint", "payload": _PlantedCode(marker)}))
    pickle.loads(path.read_bytes())  # the plant works: unpickling it does run code
    assert marker.exists()
    marker.unlink()
    with pytest.raises(CheckpointError, match="not a JSON checkpoint"):
        run_ga(SerialEvaluator(SPHERE), BOUNDS, SMALL, seed=4, checkpoint_path=path, progress=False)
    assert not marker.exists()


@pytest.mark.parametrize("edit", ["gene", "random_state", "checksum_recomputed_but_out_of_bounds"])
def test_a_modified_checkpoint_is_refused_with_the_reason(tmp_path, edit):
    from heeltoe_optimizer import genetic

    path = tmp_path / "ga.json"
    config = GAConfig(population_size=10, max_generations=3)
    run_ga(SerialEvaluator(SPHERE), BOUNDS, config, seed=4, checkpoint_path=path, progress=False)
    document = json.loads(path.read_text())
    payload = document["checkpoint"]
    if edit == "gene":
        payload["population"][0][0][0] += 1e-3
    elif edit == "random_state":
        payload["random_state"][1][5] += 1
    else:  # someone who recomputes the checksum still cannot smuggle in a value outside the box
        payload["population"][0][0][0] = 1e9
        document["sha256"] = genetic._checksum(payload)
    path.write_text(json.dumps(document))
    reason = "outside the bounds" if edit.startswith("checksum") else "checksum mismatch"
    with pytest.raises(CheckpointError, match=reason):
        run_ga(SerialEvaluator(SPHERE), BOUNDS, config, seed=4, checkpoint_path=path, progress=False)


def test_concurrent_writers_of_one_checkpoint_never_collide(tmp_path):
    import threading

    path, errors = tmp_path / "ga.json", []
    payload = {"format": "heeltoe-ga-checkpoint", "generation": 1}

    def write_many():
        try:
            for _ in range(200):
                write_checkpoint(path, payload)
        except OSError as error:
            errors.append(error)

    writers = [threading.Thread(target=write_many) for _ in range(4)]
    for writer in writers:
        writer.start()
    for writer in writers:
        writer.join()
    assert errors == [] and read_checkpoint(path) == payload
    assert not list(tmp_path.glob("*.tmp"))


_RUNNER = textwrap.dedent(
    """
    import json, math, sys, time
    from heeltoe_optimizer.evaluators import SerialEvaluator
    from heeltoe_optimizer.genetic import Bounds, GAConfig, run_ga

    def slow_sphere(vector):
        time.sleep(0.002)
        return math.fsum((x - 0.25 * i) ** 2 for i, x in enumerate(vector))

    bounds = Bounds(tuple("abcdefgh"), (-1.0,) * 8, (2.0,) * 8)
    config = GAConfig(population_size=20, max_generations=30, patience=30)
    result = run_ga(SerialEvaluator(slow_sphere), bounds, config, seed=21,
                    checkpoint_path=sys.argv[1], progress=False)
    history = [[r.generation, r.best_fitness, r.mean_fitness, r.evaluations] for r in result.history]
    json.dump({"best": list(result.best_individual), "fitness": result.best_fitness,
               "history": history, "resumed_from": result.resumed_from}, open(sys.argv[2], "w"))
    """
)


def _runner_command(tmp_path: Path, name: str) -> list[str]:
    script = tmp_path / "runner.py"
    script.write_text(_RUNNER)
    return [sys.executable, str(script), str(tmp_path / f"{name}.checkpoint.json"), str(tmp_path / f"{name}.json")]


@pytest.mark.slow  # three GA runner processes
def test_sigkilled_run_resumes_to_the_uninterrupted_result(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    subprocess.run(_runner_command(tmp_path, "whole"), env=env, check=True, timeout=60)
    whole = json.loads((tmp_path / "whole.json").read_text())

    command = _runner_command(tmp_path, "killed")
    process = subprocess.Popen(command, env=env)
    deadline = time.monotonic() + 30
    checkpoint = tmp_path / "killed.checkpoint.json"
    generation = -1
    try:
        while generation < 8 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.01)
            with contextlib.suppress(CheckpointError, TypeError):
                generation = read_checkpoint(checkpoint)["generation"]
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait()
    assert process.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    killed_at = read_checkpoint(checkpoint)["generation"]
    assert 8 <= killed_at < 30
    assert not (tmp_path / "killed.json").exists()

    subprocess.run(command, env=env, check=True, timeout=60)
    resumed = json.loads((tmp_path / "killed.json").read_text())
    assert resumed["resumed_from"] >= killed_at
    assert resumed["best"] == whole["best"]
    assert resumed["fitness"] == whole["fitness"]
    assert resumed["history"] == whole["history"]


@pytest.mark.slow  # starts a process pool
def test_one_worker_pool_serves_several_fitness_functions_warmed_up_in_one_task_per_worker():
    from heeltoe_optimizer.evaluators import WorkerPool
    from heeltoe_testing.pool_fitness import OffsetSum, SumAndProcess

    vectors = [[float(i), 0.5 * i, -0.25] for i in range(11)]  # 11: chunks of unequal length
    with WorkerPool(processes=2) as pool:
        for offset in (1.0, -3.0):  # a second fitness on the same, already running, workers
            with pool.evaluator(OffsetSum(offset)) as evaluator:
                values = evaluator(vectors)
            assert values == [OffsetSum(offset)(v) + 1000.0 for v in vectors]  # in order, each worker warmed up
        points = pool.evaluator(SumAndProcess())(vectors)
        assert pool.evaluator(SumAndProcess())([]) == []
        # the pool outlives the evaluators closed above: the same two workers, one task each
        assert [p[0] for p in points] == [math.fsum(v) for v in vectors]
        workers = [p[1] for p in points]
        assert os.getpid() not in workers and len(set(workers)) <= 2
        assert all(workers[k] == workers[k % 2] for k in range(len(workers)))  # interleaved chunks
