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

import contextlib
import multiprocessing
import os
import pickle
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from heeltoe_optimizer.process_memory import retain_freed_memory
from heeltoe_ros.choices import Choice
from heeltoe_ros.closing import ClosedOnExit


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


class SerialEvaluator(ClosedOnExit):
    """Evaluates the vectors one after the other in this process (which keeps its freed
    heap memory from then on: ``process_memory``)."""

    def __init__(self, fitness: FitnessFunction) -> None:
        self.fitness = fitness
        retain_freed_memory()

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        return [plain_fitness(self.fitness(vector)) for vector in vectors]


def _chunks(vectors: list[list[float]], count: int) -> list[np.ndarray]:
    """``vectors`` as ``count`` interleaved (vectors[k::count]) float arrays (rows, genes): cheap
    (unplannable) and costly genomes spread alike over the chunks, so the workers finish together."""
    array = np.asarray(vectors, dtype=float).reshape(len(vectors), -1)
    return [array[k::count] for k in range(min(count, len(vectors)))]


def _interleaved(chunk_values: Sequence[np.ndarray], count: int) -> list[Fitness]:
    """The per-vector fitness of ``_chunks``' chunks back in the order of the batch (``count`` vectors)."""
    values: list[Fitness] = [0.0] * count
    for k, chunk in enumerate(chunk_values):
        values[k::len(chunk_values)] = [plain_fitness(v) for v in chunk.tolist()]
    return values


def _evaluate_rows(rows: np.ndarray, fitness: FitnessFunction) -> np.ndarray:
    """The fitness of each row of ``rows`` as one float array: (rows,) or (rows, objectives)."""
    return np.asarray([plain_fitness(fitness(row)) for row in rows.tolist()], dtype=float)


def warm_up(fitness: FitnessFunction) -> None:
    """Call ``fitness.warm_up()`` if it has one (e.g. ``GaitFitness``: load the robot model and
    the compiled kernels once, so a worker's first batch does not pay for them), after making
    the worker process keep its freed heap memory (``process_memory``)."""
    retain_freed_memory()
    method = getattr(fitness, "warm_up", None)
    if callable(method):
        method()


class WorkerPool(ClosedOnExit):
    """Worker processes that evaluate batches for any number of fitness functions in turn.

    One pool serves every run of a study (``evaluator(fitness)`` per run), so the workers
    start, import the kernels and load the robot model once.  Processes start with
    ``forkserver`` (``spawn`` where unavailable; forking a process that runs threads, an
    executor or a Dask client, is unsafe) on the first batch.  A batch goes out as one task
    per worker (interleaved chunks of the vectors as a float array) and comes back as one
    float array per task.  A fitness is pickled once per evaluator and sent with each task
    (a few hundred bytes: settings, never the robot model, which each worker loads itself);
    a worker unpickles it once and calls its ``warm_up()`` if it has one.  A fitness a
    worker cannot load (e.g. defined in a module the workers cannot import) raises
    ``WorkerLoadError`` instead of hanging the pool.  Use as a context manager, or call
    ``close()``.
    """

    def __init__(self, processes: int | None = None) -> None:
        self.processes = processes or os.cpu_count() or 1
        self._pool: Any = None

    def evaluator(self, fitness: FitnessFunction) -> PoolEvaluator:
        """A batch evaluator of ``fitness`` on these workers (closing it leaves them running)."""
        return PoolEvaluator(fitness, pool=self)

    def map_chunks(self, payload: bytes, chunks: list[np.ndarray]) -> list[np.ndarray]:
        """Each chunk's fitness array, by the fitness pickled as ``payload``; one task per chunk."""
        if self._pool is None:
            methods = multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
            self._pool = context.Pool(self.processes, initializer=_load_worker_fitness, initargs=(payload,))
        values: list[np.ndarray] = self._pool.starmap(_evaluate_in_worker, [(payload, chunk) for chunk in chunks],
                                                      chunksize=1)
        return values

    def close(self) -> None:
        """Stop the worker processes once their tasks are done."""
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None

    def terminate(self) -> None:
        """Stop the worker processes now, dropping queued tasks (e.g. after Ctrl-C or any exception)."""
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None


class PoolEvaluator(ClosedOnExit):
    """Evaluates the vectors on a ``WorkerPool`` (its own of ``processes``, all cores by default,
    or a shared ``pool``, which closing this evaluator leaves running)."""

    def __init__(self, fitness: FitnessFunction, processes: int | None = None, *,
                 pool: WorkerPool | None = None) -> None:
        self.fitness = fitness
        self._owns_pool = pool is None
        self.pool = WorkerPool(processes) if pool is None else pool
        self.processes = self.pool.processes
        self._payload = pickle.dumps(fitness)

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        if not vectors:
            return []
        return _interleaved(self.pool.map_chunks(self._payload, _chunks(vectors, self.processes)), len(vectors))

    def close(self) -> None:
        """Stop the worker processes if this evaluator started them."""
        if self._owns_pool:
            self.pool.close()

    def terminate(self) -> None:
        """Stop the worker processes now if this evaluator started them."""
        if self._owns_pool:
            self.pool.terminate()


class WorkerLoadError(RuntimeError):
    """A pool worker could not load the fitness function."""


_worker_payload = b""
_worker_fitness: FitnessFunction | None = None
_worker_load_failure = ""


def _load_worker_fitness(payload: bytes) -> None:
    """Unpickle and warm up the fitness of ``payload`` unless it is the one loaded (also the pool's
    initializer, with the first batch's fitness); remember why if that fails."""
    global _worker_payload, _worker_fitness, _worker_load_failure
    if payload == _worker_payload:
        return
    _worker_payload, _worker_fitness = payload, None
    try:
        _worker_fitness = pickle.loads(payload)
    except Exception as error:  # any import or unpickling failure: reported per task below
        _worker_load_failure = f"{type(error).__name__}: {error}"
        return
    warm_up(_worker_fitness)


def _evaluate_in_worker(payload: bytes, rows: np.ndarray) -> np.ndarray:
    _load_worker_fitness(payload)
    if _worker_fitness is None:
        raise WorkerLoadError(f"a pool worker could not load the fitness function ({_worker_load_failure})")
    return _evaluate_rows(rows, _worker_fitness)


class DaskEvaluator(ClosedOnExit):
    """Evaluates the vectors on a Dask cluster.

    ``scheduler`` is a scheduler address (``"tcp://host:8786"``; the evaluator
    then owns the client and closes it) or an existing ``distributed.Client``.
    The fitness is sent to every worker once (scattered, broadcast) and warmed up there
    (``warm_up``), and a batch goes out as ``chunks_per_worker`` interleaved chunks per
    worker (float arrays; each task returns one float array): a task per vector would cost
    Dask's per-task overhead (about a millisecond) per evaluation of about the same duration.
    """

    def __init__(self, fitness: FitnessFunction, scheduler: Any, chunks_per_worker: int = 1) -> None:
        from distributed import Client

        self.fitness = fitness
        self.chunks_per_worker = chunks_per_worker
        self._owns_client = isinstance(scheduler, str)
        # distributed ships py.typed, but Client.__init__ has no annotations:
        self.client = Client(scheduler) if self._owns_client else scheduler  # type: ignore[no-untyped-call]
        self._fitness_future = self.client.scatter(fitness, broadcast=True, hash=False)
        self.client.run(warm_up, fitness)

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        if not vectors:
            return []
        workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        chunks = _chunks(vectors, self.chunks_per_worker * workers)
        futures = self.client.map(_evaluate_rows, chunks, fitness=self._fitness_future, pure=False)
        return _interleaved(self.client.gather(futures), len(vectors))

    def close(self) -> None:
        """Close the client if this evaluator opened it (after an exception too)."""
        if self._owns_client:
            self.client.close()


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


def open_worker_pool(processes: int | None = None) -> contextlib.AbstractContextManager[WorkerPool | None]:
    """A ``WorkerPool`` of ``processes`` (default all cores) for several runs to share, or None
    (as a context) for ``processes == 1``: the runs then evaluate serially."""
    return contextlib.nullcontext(None) if processes == 1 else WorkerPool(processes)
