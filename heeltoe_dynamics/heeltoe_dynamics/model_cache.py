"""Values derived from a robot model, cached per model object.

A ``RobotModel`` is a frozen dataclass of nested tuples: hashing it (what
``functools.lru_cache`` does on every call) costs tens of microseconds, more than most
of the per-evaluation work it would save.  ``per_model`` caches by the model's identity
instead, which is sound because a model never changes, and keeps the few models a
process uses alive, so an identity is never reused while its entry exists.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

from heeltoe_planner.gait import alike_feet, alike_legs
from heeltoe_planner.robot_model import RobotModel

Value = TypeVar("Value")

_ENTRIES_PER_FUNCTION = 16
"""Most cached (model, arguments) entries of one function; the oldest is dropped first."""


def per_model(function: Callable[..., Value]) -> Callable[..., Value]:
    """``function(model, *arguments)`` (arguments hashable) computed once per model object and
    arguments.  Cached values are shared by every caller: return read-only arrays."""
    cache: dict[tuple[int, tuple[Hashable, ...]], tuple[RobotModel, Value]] = {}

    @functools.wraps(function)
    def cached(model: RobotModel, *arguments: Any) -> Value:
        key = (id(model), arguments)
        entry = cache.get(key)
        if entry is not None and entry[0] is model:
            return entry[1]
        value = function(model, *arguments)
        if len(cache) >= _ENTRIES_PER_FUNCTION:
            del cache[next(iter(cache))]
        cache[key] = (model, value)
        return value

    return cached


feet_alike: Callable[[RobotModel], bool] = per_model(alike_feet)
"""``heeltoe_planner.gait.alike_feet`` of a model, compared once per model object."""
legs_alike: Callable[[RobotModel], bool] = per_model(alike_legs)
"""``heeltoe_planner.gait.alike_legs`` of a model, compared once per model object."""
