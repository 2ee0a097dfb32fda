"""Batch evaluators: how a generation's parameter vectors become fitness values.

A batch evaluator is any callable ``(vectors: list[list[float]]) -> Sequence[float]``
returning one fitness per vector, in order (or, for the multi-objective search in
``pareto``, one tuple of floats per vector).  The GA only sees that callable, so a
ROS service loop, a process pool or a Dask cluster plug in alike.  The per-vector
fitness handed to the pool and Dask evaluators must be picklable (a top-level
function, or an instance of a top-level class holding frozen settings) and pure:
the same vector always gives the same value, so every evaluator gives the same
GA run for the same seed.  That purity also lets ``MemoisedEvaluator`` answer a vector
asked for again from memory: the GA asks again for about 4 % of its genomes (children equal to
a parent: crossover of two copies, a mutation that moved no gene), identical by the bytes.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import multiprocessing
import os
import pickle
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any

import numpy as np

from heeltoe_ros.choices import Choice
from heeltoe_ros.closing import ClosedOnExit
from heeltoe_ros.process_memory import retain_freed_memory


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


def vector_key(vector: Sequence[float]) -> bytes:
    """A vector's identity for memoising: its exact float64 bytes (two vectors share a key only
    if every gene is the same double; 0.0 and -0.0 differ, which only costs a repeat)."""
    return np.asarray(vector, dtype=np.float64).tobytes()


class _Pending:
    """A vector's place in a batch being evaluated: the batch's values, once known, at ``index``."""

    __slots__ = ("batch", "index")

    def __init__(self, batch: Future[list[Fitness]], index: int) -> None:
        self.batch = batch
        self.index = index

    def value(self) -> Fitness:
        return self.batch.result()[self.index]


class MemoisedEvaluator:
    """A batch evaluator that sends each distinct vector (``vector_key``) to ``evaluator`` once
    and answers every later request for it with the value it gave (the fitness is pure, so
    this is the value a new evaluation would give, to the bit).

    A vector's first occurrence in a batch is sent, in batch order; repeats within a batch and
    of earlier batches are not.  Thread-safe: a vector that another thread's batch is being
    evaluated for waits for that batch's values instead of being sent again (one future per
    batch, not per vector: a run's own CPU is the workers' loss).  ``requested`` and
    ``computed`` count the vectors asked for and those sent to ``evaluator``.
    """

    memoised = True
    """Marks an evaluator that already memoises (``memoised`` leaves it as it is)."""

    def __init__(self, evaluator: BatchEvaluator) -> None:
        self.evaluator = evaluator
        self.requested = 0
        self.computed = 0
        self._values: dict[bytes, Fitness] = {}
        self._pending: dict[bytes, _Pending] = {}
        self._lock = threading.Lock()

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        return self.evaluate(vectors)[0]

    def evaluate(self, vectors: list[list[float]]) -> tuple[list[Fitness], int]:
        """The value of each vector and how many of them this call sent to be evaluated."""
        keys = [vector_key(vector) for vector in vectors]
        answers: list[Fitness | _Pending] = []
        batch: Future[list[Fitness]] = Future()
        mine: dict[bytes, list[float]] = {}
        with self._lock:
            self.requested += len(vectors)
            for key, vector in zip(keys, vectors):
                if key in self._values:
                    answers.append(self._values[key])
                    continue
                if key not in self._pending:
                    self._pending[key] = _Pending(batch, len(mine))
                    mine[key] = vector
                answers.append(self._pending[key])
            self.computed += len(mine)
        if mine:
            self._compute(mine, batch)
        return [answer.value() if isinstance(answer, _Pending) else answer for answer in answers], len(mine)

    def _compute(self, mine: dict[bytes, list[float]], batch: Future[list[Fitness]]) -> None:
        """Evaluate the vectors of ``mine`` as one batch and publish their values (or the error)."""
        try:
            values = list(self.evaluator(list(mine.values())))
            if len(values) != len(mine):
                raise ValueError(f"evaluator returned {len(values)} values for {len(mine)} vectors")
        except BaseException as error:  # every waiter sees the failure, none waits for ever
            with self._lock:
                for key in mine:
                    del self._pending[key]
            batch.set_exception(error)
            raise
        with self._lock:
            for key, value in zip(mine, values):
                self._values[key] = value
                del self._pending[key]
        batch.set_result(values)


def memoised(evaluator: BatchEvaluator) -> BatchEvaluator:
    """``evaluator`` answering repeated vectors from memory (``MemoisedEvaluator``), unless it
    already does (``memoised`` attribute)."""
    return evaluator if getattr(evaluator, "memoised", False) else MemoisedEvaluator(evaluator)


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
    a worker unpickles it once and calls its ``warm_up()`` if it has one, and keeps the last
    ``WORKER_FITNESSES`` it loaded (runs evaluating in turn, e.g. concurrently from several
    threads, do not load theirs again).  A fitness a worker cannot load (e.g. defined in a
    module the workers cannot import) raises ``WorkerLoadError`` instead of hanging the pool.
    Batches may come from several threads at once; a thread waiting for a batch when the pool
    is terminated gets ``WorkerPoolStopped``.  Use as a context manager, or call ``close()``.
    """

    def __init__(self, processes: int | None = None) -> None:
        self.processes = processes or os.cpu_count() or 1
        self._pool: Any = None
        self._lock = threading.Lock()

    def evaluator(self, fitness: FitnessFunction) -> PoolEvaluator:
        """A batch evaluator of ``fitness`` on these workers (closing it leaves them running)."""
        return PoolEvaluator(fitness, pool=self)

    def map_chunks(self, payload: bytes, chunks: list[np.ndarray]) -> list[np.ndarray]:
        """Each chunk's fitness array, by the fitness pickled as ``payload``; one task per chunk."""
        with self._lock:
            if self._pool is None:
                methods = multiprocessing.get_all_start_methods()
                context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
                self._pool = context.Pool(self.processes, initializer=_load_worker_fitness, initargs=(payload,))
            pool = self._pool
        result = pool.starmap_async(_evaluate_in_worker, [(payload, chunk) for chunk in chunks], chunksize=1)
        while True:  # a terminated pool never answers: notice it instead of waiting for ever
            try:
                values: list[np.ndarray] = result.get(timeout=_STOP_POLL_S)
                return values
            except multiprocessing.TimeoutError:
                if self._pool is not pool and not result.ready():
                    raise WorkerPoolStopped("the worker pool was stopped while a batch was out") from None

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


class WorkerPoolStopped(RuntimeError):
    """The pool was terminated while a batch was being evaluated."""


_STOP_POLL_S = 0.5
"""How often a thread waiting for a batch checks that its pool still runs (s)."""
WORKER_FITNESSES = 8
"""Fitness functions a pool worker keeps loaded, the most recently used."""
_worker_fitnesses: dict[bytes, FitnessFunction] = {}
"""A worker's loaded fitness functions by their pickle, least recently used first."""
_worker_load_failure = ""


def _load_worker_fitness(payload: bytes) -> None:
    """Unpickle and warm up the fitness of ``payload`` unless it is loaded (also the pool's
    initializer, with the first batch's fitness); remember why if that fails."""
    global _worker_load_failure
    if payload in _worker_fitnesses:
        _worker_fitnesses[payload] = _worker_fitnesses.pop(payload)  # now the most recent
        return
    try:
        fitness = pickle.loads(payload)
    except Exception as error:  # any import or unpickling failure: reported per task below
        _worker_load_failure = f"{type(error).__name__}: {error}"
        return
    warm_up(fitness)
    _worker_fitnesses[payload] = fitness
    while len(_worker_fitnesses) > WORKER_FITNESSES:
        del _worker_fitnesses[next(iter(_worker_fitnesses))]


def _evaluate_in_worker(payload: bytes, rows: np.ndarray) -> np.ndarray:
    _load_worker_fitness(payload)
    fitness = _worker_fitnesses.get(payload)
    if fitness is None:
        raise WorkerLoadError(f"a pool worker could not load the fitness function ({_worker_load_failure})")
    return _evaluate_rows(rows, fitness)


WORKER_COUNT_AGE_S = 10.0
"""How long a ``DaskEvaluator`` trusts its list of the cluster's worker threads (s)."""


class DaskEvaluator(ClosedOnExit):
    """Evaluates the vectors on a Dask cluster.

    ``scheduler`` is a scheduler address (``"tcp://host:8786"``; the evaluator
    then owns the client and closes it) or an existing ``distributed.Client``.
    The fitness is sent to every worker once (scattered, broadcast) and warmed up there
    (``warm_up``), and a batch goes out as ``chunks_per_worker`` interleaved chunks per
    worker thread (float arrays; each task returns one float array): a task per vector would
    cost Dask's per-task overhead (a scheduler round trip: 8-45 ms per batch on this 2-core
    machine under load, against about 1 ms for a ``WorkerPool``) per evaluation of a few
    milliseconds.  Chunk k is pinned to the k-th worker thread's worker (``workers=``, loose, so
    a chunk whose worker left runs elsewhere): left to itself, the scheduler put both chunks of
    a batch on one worker of two now and then (in 1 of 8 batches of 200 evaluations, measured),
    where, one thread per worker, they run one after the other.  The workers are asked for at
    most every ``WORKER_COUNT_AGE_S``.  With ``lean_workers`` (the default) every worker is made
    lean first (``lean_dask_worker``: no sampling profiler, no eager malloc trimming), which
    otherwise cost it about a quarter more CPU per evaluation than a pool worker.  The
    scheduler's and the workers' own housekeeping is cut where the cluster is made
    (``local_dask_cluster``).
    """

    def __init__(self, fitness: FitnessFunction, scheduler: Any, chunks_per_worker: int = 1,
                 lean_workers: bool = True) -> None:
        from distributed import Client

        self.fitness = fitness
        self.chunks_per_worker = chunks_per_worker
        self._owns_client = isinstance(scheduler, str)
        # distributed ships py.typed, but Client.__init__ has no annotations:
        self.client = Client(scheduler) if self._owns_client else scheduler  # type: ignore[no-untyped-call]
        if lean_workers:
            self.client.run(lean_dask_worker)
        self._fitness_future = self.client.scatter(fitness, broadcast=True, hash=False)
        self.client.run(warm_up, fitness)
        self._slots: list[str] = []
        self._counted_at = -math.inf

    def _worker_slots(self) -> list[str]:
        """One worker address per worker thread (sorted), asked of the scheduler at most every
        ``WORKER_COUNT_AGE_S`` (a round trip, about 4 ms here, that every batch paid)."""
        if not self._slots or time.monotonic() - self._counted_at > WORKER_COUNT_AGE_S:
            threads: dict[str, int] = self.client.nthreads()
            self._slots = [address for address, count in sorted(threads.items()) for _ in range(count)]
            self._counted_at = time.monotonic()
            if not self._slots:
                raise RuntimeError("the Dask cluster has no workers to evaluate on")
        return self._slots

    def __call__(self, vectors: list[list[float]]) -> list[Fitness]:
        if not vectors:
            return []
        slots = self._worker_slots()
        chunks = _chunks(vectors, self.chunks_per_worker * len(slots))
        futures = [self.client.submit(_evaluate_rows, chunk, fitness=self._fitness_future, pure=False,
                                      workers=[slots[k % len(slots)]], allow_other_workers=True)
                   for k, chunk in enumerate(chunks)]
        return _interleaved(self.client.gather(futures), len(vectors))

    def close(self) -> None:
        """Close the client if this evaluator opened it (after an exception too)."""
        if self._owns_client:
            self.client.close()


M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
"""glibc ``mallopt`` parameters (malloc.h)."""
LEAN_MMAP_THRESHOLD = 32 * 2**20
LEAN_TRIM_THRESHOLD = 2 * LEAN_MMAP_THRESHOLD
"""Where glibc's own adaptive thresholds end up in a long-running 64-bit process (bytes)."""


def lean_dask_worker(dask_worker: Any) -> None:
    """Make a Dask worker process spend its CPU on evaluations (``client.run`` passes the worker).

    Stops its sampling profiler (a stack sample of the running task every 10 ms, kept for the
    dashboard) and undoes its nanny's eager memory trimming: workers start with
    ``MALLOC_TRIM_THRESHOLD_=65536``, which also fixes glibc's mmap threshold at 128 kB, so the
    evaluation's short-lived numpy arrays go back to the kernel and fault in again (about 1 ms
    of system CPU per evaluation, none in a pool worker).  The thresholds are set where glibc's
    adaptive ones settle by themselves (``LEAN_*``); other C libraries are left alone.
    """
    for name in ("profile", "profile-cycle"):
        callback = dask_worker.periodic_callbacks.pop(name, None)
        if callback is not None:
            callback.stop()
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6")
        except OSError:  # not glibc (e.g. musl): nothing to undo
            return
        libc.mallopt(M_MMAP_THRESHOLD, LEAN_MMAP_THRESHOLD)
        libc.mallopt(M_TRIM_THRESHOLD, LEAN_TRIM_THRESHOLD)


LEAN_DASK_CONFIG: dict[str, object] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings under which ``local_dask_cluster`` makes its scheduler, nannies and workers
(Dask's defaults in brackets): no sampling profiler (a stack sample every 10 ms); the event-loop
latency probe every 1 s (20 ms), the host monitor for the dashboard every 5 s (500 ms), the
nanny's and the worker's memory check every 1 s (100 ms: spilling, pausing and the nanny's
restart of a worker near its memory limit react that much later)."""


def local_dask_cluster(workers: int | None = None) -> Any:
    """A Dask ``LocalCluster`` on this machine for ``DaskEvaluator``: ``workers`` worker processes
    (default all cores) of one thread each, no dashboard, its periodic housekeeping cut
    (``LEAN_DASK_CONFIG``).  Its scheduler and nannies run in this process's event loop thread.
    Close it (``with``)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(LEAN_DASK_CONFIG):
        # distributed ships py.typed, but LocalCluster.__init__ has no annotations:
        return LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,  # type: ignore[no-untyped-call]
                            processes=True, dashboard_address=None)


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
