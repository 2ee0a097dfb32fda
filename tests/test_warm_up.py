"""heeltoe_testing.warm_up's scheduler: a task starts only after the tasks it needs, and a
task list whose needs cannot be met is an error, not a hang.  (That what the workers compile
reaches the calling process, so its own pass over the tasks compiles nothing, is measured by
bench/bench_warm_up.py: it counts the compilations left to the calling process.)"""

from __future__ import annotations

import time

import pytest

from heeltoe_testing import warm_up


def test_a_task_starts_after_the_tasks_it_needs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warm_up, "TASKS", (
        warm_up.Task("slow", time.sleep, (1.5,)),  # longer than a worker takes to start
        warm_up.Task("after slow", time.sleep, (0.0,), ("slow",)),
        warm_up.Task("independent", time.sleep, (0.0,)),
    ))
    finished = list(warm_up.run_tasks(2))  # in the order the tasks finished
    assert sorted(finished) == ["after slow", "independent", "slow"]
    assert finished.index("after slow") > finished.index("slow")  # a free worker did not take it early
    assert finished.index("independent") < finished.index("slow")  # the second worker ran it meanwhile


def test_a_need_no_task_meets_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warm_up, "TASKS", (warm_up.Task("orphan", time.sleep, (0.0,), ("no such task",)),))
    with pytest.raises(RuntimeError, match="orphan"):
        warm_up.run_tasks(2)
