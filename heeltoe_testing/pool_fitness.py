"""Fitness functions for the pool and Dask evaluator tests: importable by worker processes
(a test module is not: pytest imports it under a name of its own)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

_warmed_up: set[float] = set()
"""Offsets whose ``OffsetSum.warm_up`` ran in this process."""


@dataclass(frozen=True)
class OffsetSum:
    """``sum(vector) + offset``, plus 1000 once ``warm_up()`` has run in the evaluating process:
    a batch evaluated on workers that each warmed up this fitness first is 1000 above the sum."""

    offset: float

    def __call__(self, vector: Sequence[float]) -> float:
        return math.fsum(vector) + self.offset + (1000.0 if self.offset in _warmed_up else 0.0)

    def warm_up(self) -> None:
        _warmed_up.add(self.offset)


@dataclass(frozen=True)
class SumAndProcess:
    """(sum(vector), id of the evaluating process): which worker evaluated which vector."""

    def __call__(self, vector: Sequence[float]) -> tuple[float, float]:
        return math.fsum(vector), float(os.getpid())


_warm_ups: dict[str, int] = {}
"""``CountedWarmUps.warm_up`` calls in this process, by name."""


@dataclass(frozen=True)
class CountedWarmUps:
    """How many times this fitness (by ``name``) was warmed up in the evaluating process."""

    name: str

    def __call__(self, vector: Sequence[float]) -> float:
        return float(_warm_ups.get(self.name, 0))

    def warm_up(self) -> None:
        _warm_ups[self.name] = _warm_ups.get(self.name, 0) + 1


@dataclass(frozen=True)
class SlowSum:
    """``sum(vector)`` after sleeping ``seconds``: a batch that is still out when the test acts."""

    seconds: float

    def __call__(self, vector: Sequence[float]) -> float:
        time.sleep(self.seconds)
        return math.fsum(vector)
