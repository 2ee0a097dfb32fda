"""A study's runs, two at a time on one worker pool, each the run it would be alone.

A GA or front search alternates between its parent's work (selection, variation, sorting)
and a batch on the workers, and a batch ends with the slower chunk: the workers wait for the
parent and for each other once per generation.  Two runs in two threads of the parent keep
the workers fed: while one run's parent works or waits for its last chunk, the workers
evaluate the other's batch.  Each run still gets exactly its own result: the evaluation is
pure, and ``genetic.RUN_LOCK`` keeps each run's random draws its own.  Per-run wall times
then include the time the workers spent on the other run.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, as_completed
from typing import TypeVar

T = TypeVar("T")
Cancelled = Callable[[], bool]
"""Polled by a run before each generation (``RunOptions.should_cancel``)."""

CONCURRENT_RUNS = 2
"""Runs at a time on a pool: two keep the workers busy through each other's gaps."""


def run_concurrently(tasks: Sequence[Callable[[Cancelled], T]], slots: int,
                     on_result: Callable[[int, T], None] | None = None) -> list[T]:
    """Each task's result, in the tasks' order, running up to ``slots`` of them at a time in
    threads, started in order (``slots`` <= 1: one after the other in this thread).

    A task is called with a ``Cancelled`` that turns true once another task has failed or this
    call was interrupted (the run then stops at its next generation); the first failure is
    raised.  ``on_result(index, result)`` runs in this thread as each task finishes.
    """
    if slots <= 1:
        results = []
        for index, task in enumerate(tasks):
            results.append(task(lambda: False))
            if on_result is not None:
                on_result(index, results[-1])
        return results
    stop = threading.Event()
    executor = ThreadPoolExecutor(max_workers=slots, thread_name_prefix="study-run")
    finished: dict[int, T] = {}
    try:
        futures: dict[Future[T], int] = {executor.submit(task, stop.is_set): i for i, task in enumerate(tasks)}
        for future in as_completed(futures):
            finished[futures[future]] = future.result()
            if on_result is not None:
                on_result(futures[future], finished[futures[future]])
    except BaseException:  # a failed run or Ctrl-C: stop the others, do not wait for them
        stop.set()
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    executor.shutdown()
    return [finished[index] for index in range(len(tasks))]
