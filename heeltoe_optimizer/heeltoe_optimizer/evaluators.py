"""Batch evaluators: how a generation's parameter vectors become fitness values.

A batch evaluator is any callable ``(vectors: list[list[float]]) -> Sequence[float]``
returning one fitness per vector, in order (or, for the multi-objective search in
``pareto``, one tuple of floats per vector).  The GA only sees that callable, so a
ROS service loop, a process pool or a Dask cluster plug in alike.  The per-vector
fitness handed to the pool and Dask evaluators must be picklable (a top-level
function, or an instance of a top-level class holding frozen settings) and pure:
the same vector always gives the same value, so every evaluator gives the same
GA run for the same seed.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any

from heeltoe_ros.choices import Choice


class EvaluationMode(Choice):
    """Where the optimiser node evaluates a generation (its ``evaluation`` parameter's strings)."""

    SERVICE_LOOP = "service_loop"
    """Through the planner's and the dynamics node's batch services."""
    IN_PROCESS = "in_process"
    """In the optimiser's own process, or a pool of them (``open_evaluator``)."""


Fitness = float | tuple[float, ...]
"""One vector's value: a fitness, or a tuple of objective values."""
FitnessFunction = Callable[[Sequence[float]], Fitness]
BatchEvaluator = Callable[[list[list[float]]], Sequence[Fitness]]


def plain_fitness(value: Any) -> Fitness:
    """``value`` as a float, or as a tuple of floats when it is a sequence."""
    if isinstance(value, (tuple, list)):
        return tuple(float(v) for v in value)
    return float(value)


class SerialEvaluator:
    """Evaluates the vectors one after the other in this process."""

    def __init__(self, fitness: FitnessFunction) -> None:
        self.fitness = fitness

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        return [plain_fitness(self.fitness(vector)) for vector in vectors]

    def __enter__(self) -> SerialEvaluator:
        return self

    def __exit__(self, *exc_info: object) -> None:
        return None


class PoolEvaluator:
    """Evaluates the vectors on a ``multiprocessing`` pool (all cores by default).

    The pool starts with ``forkserver`` (``spawn`` where unavailable): forking a
    process that runs threads (an executor, a Dask client) is unsafe.  The fitness is
    pickled once here and loaded by each worker at start; a fitness a worker cannot
    load (e.g. defined in a module the workers cannot import) raises
    ``WorkerLoadError`` on the first batch instead of hanging the pool.  Use as a
    context manager, or call ``close()``.
    """

    def __init__(self, fitness: FitnessFunction, processes: int | None = None) -> None:
        self.fitness = fitness
        self.processes = processes or os.cpu_count() or 1
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        payload = pickle.dumps(fitness)
        self._pool = context.Pool(self.processes, initializer=_load_worker_fitness, initargs=(payload,))

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        chunksize = max(1, len(vectors) // (4 * self.processes))
        plain = [[float(x) for x in vector] for vector in vectors]
        return [plain_fitness(v) for v in self._pool.map(_worker_fitness_of, plain, chunksize=chunksize)]

    def close(self) -> None:
        """Stop the worker processes."""
        self._pool.close()
        self._pool.join()

    def __enter__(self) -> PoolEvaluator:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:  # e.g. Ctrl-C: do not wait for the queued evaluations
            self._pool.terminate()
            self._pool.join()


class WorkerLoadError(RuntimeError):
    """A pool worker could not load the fitness function."""


_worker_fitness: FitnessFunction | None = None
_worker_load_failure = ""


def _load_worker_fitness(payload: bytes) -> None:
    """Pool initializer: unpickle the fitness, remembering why if that fails."""
    global _worker_fitness, _worker_load_failure
    try:
        _worker_fitness = pickle.loads(payload)
    except Exception as error:  # any import or unpickling failure: reported per task below
        _worker_load_failure = f"{type(error).__name__}: {error}"


def _worker_fitness_of(vector: list[float]) -> Fitness:
    if _worker_fitness is None:
        raise WorkerLoadError(f"a pool worker could not load the fitness function ({_worker_load_failure})")
    return _worker_fitness(vector)


class DaskEvaluator:
    """Evaluates the vectors on a Dask cluster.

    ``scheduler`` is a scheduler address (``"tcp://host:8786"``; the evaluator
    then owns the client and closes it) or an existing ``distributed.Client``.
    The fitness is sent to every worker once (scattered, broadcast), and a batch goes
    out as a few chunks per worker (``chunks_per_worker``), each task evaluating one
    chunk: a task per vector would cost Dask's per-task overhead (about a millisecond)
    per evaluation of about the same duration.
    """

    def __init__(self, fitness: FitnessFunction, scheduler: Any, chunks_per_worker: int = 4) -> None:
        from distributed import Client

        self.fitness = fitness
        self.chunks_per_worker = chunks_per_worker
        self._owns_client = isinstance(scheduler, str)
        # distributed ships py.typed, but Client.__init__ has no annotations:
        self.client = Client(scheduler) if self._owns_client else scheduler  # type: ignore[no-untyped-call]
        self._fitness_future = self.client.scatter(fitness, broadcast=True, hash=False)

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        chunk = max(1, -(-len(vectors) // (self.chunks_per_worker * workers)))
        chunks = [[[float(x) for x in vector] for vector in vectors[start : start + chunk]]
                  for start in range(0, len(vectors), chunk)]
        futures = self.client.map(_evaluate_chunk, chunks, fitness=self._fitness_future, pure=False)
        return [plain_fitness(v) for values in self.client.gather(futures) for v in values]

    def close(self) -> None:
        """Close the client if this evaluator opened it."""
        if self._owns_client:
            self.client.close()

    def __enter__(self) -> DaskEvaluator:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


def _evaluate_chunk(vectors: list[list[float]], fitness: FitnessFunction) -> list[Fitness]:
    """One Dask task: the fitness of each vector of a chunk, in order."""
    return [fitness(vector) for vector in vectors]


def open_evaluator(
    fitness: FitnessFunction, processes: int | None = None, scheduler_address: str | None = None
) -> SerialEvaluator | PoolEvaluator | DaskEvaluator:
    """The default evaluator for ``fitness``: Dask if a scheduler address is given, serial
    for ``processes == 1``, else a pool of ``processes`` (default all cores).  Close it
    (``with``) when it is a pool or Dask evaluator."""
    if scheduler_address:
        return DaskEvaluator(fitness, scheduler_address)
    if processes == 1:
        return SerialEvaluator(fitness)
    return PoolEvaluator(fitness, processes)
