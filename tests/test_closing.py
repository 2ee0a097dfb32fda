"""heeltoe_ros.closing.ClosedOnExit: what leaving a ``with`` block releases, and how."""

from __future__ import annotations

import sqlite3

import pytest

from heeltoe_optimizer.evaluators import SerialEvaluator, WorkerPool
from heeltoe_patterns.pattern_store import PatternStore
from heeltoe_ros.closing import ClosedOnExit
from heeltoe_testing.pool_fitness import OffsetSum


class Recorded(ClosedOnExit):
    def __init__(self) -> None:
        self.calls: list[str] = []

    def close(self) -> None:
        self.calls.append("close")


class Urgent(Recorded):
    def terminate(self) -> None:
        self.calls.append("terminate")


def test_a_block_that_ends_closes_and_one_that_raises_terminates():
    with Urgent() as urgent:
        assert isinstance(urgent, Urgent)  # the object itself
    assert urgent.calls == ["close"]
    with pytest.raises(KeyError), Urgent() as failed:
        raise KeyError("x")
    assert failed.calls == ["terminate"]
    with pytest.raises(KeyError), Recorded() as plain:  # terminate() defaults to close()
        raise KeyError("x")
    assert plain.calls == ["close"]


def test_the_store_and_the_pool_are_released_on_leaving_the_block(tmp_path):
    with PatternStore(tmp_path / "patterns.sqlite3", "fingerprint") as store:
        assert store.list() == []
    with pytest.raises(sqlite3.ProgrammingError):  # the connection is closed
        store.list()
    with pytest.raises(RuntimeError), WorkerPool(1) as pool:
        assert pool.evaluator(OffsetSum(0.5))([[1.0, 2.0]]) == [1003.5]  # the worker started and warmed up
        workers = pool._pool
        raise RuntimeError("stop")
    assert pool._pool is None and workers._state == "TERMINATE"  # stopped at once, not drained
    with SerialEvaluator(sum) as evaluator:
        assert evaluator([[-2.0, 1.0]]) == [-1.0]
