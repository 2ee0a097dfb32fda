"""per_model caches by the model object, not its value: counted calls of a wrapped function."""

from __future__ import annotations

import copy

from heeltoe_dynamics.model_cache import per_model
from heeltoe_planner.robot_model import load_robot_model


def test_one_computation_per_model_object_and_arguments_and_the_oldest_dropped_first() -> None:
    calls: list[tuple[int, float]] = []

    @per_model
    def table(model, friction: float) -> tuple[int, float]:
        calls.append((id(model), friction))
        return id(model), friction

    model = load_robot_model()
    twin = copy.deepcopy(model)  # equal by value, another object: its own entry
    assert twin == model and twin is not model
    assert table(model, 0.6) == table(model, 0.6) == (id(model), 0.6)
    assert table(twin, 0.6) == (id(twin), 0.6)
    assert table(model, 0.25) == (id(model), 0.25)
    assert calls == [(id(model), 0.6), (id(twin), 0.6), (id(model), 0.25)]
    for friction in range(14):  # 17 entries for a cache of 16: (model, 0.6), the oldest, is dropped
        table(model, float(friction))
    calls.clear()
    table(twin, 0.6)
    table(model, 0.6)
    assert calls == [(id(model), 0.6)]
