"""What one main-job run does (``RunSettings``, speeds in m/s) and how the job reports progress."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from heeltoe_dynamics.contacts import Split
from heeltoe_optimizer.evaluation import Constraints
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective

SERVICE_WAIT = 60.0
"""s to wait for a started node's services (the first run generates the dynamics code)."""


SERVED_CYCLES = 3
"""Gait cycles of the complete walk served to the sample controller and checked in MuJoCo."""


class InOutput:
    """A file or folder of that name in a run's output folder, read as a ``RunSettings`` attribute."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __get__(self, settings: RunSettings, owner: type[RunSettings]) -> Path:
        return settings.output / self.name


@dataclass(frozen=True)
class RunSettings:
    """What one run does; speeds in m/s."""

    output: Path
    speeds: tuple[float, ...]
    objectives: tuple[Objective, ...] = OBJECTIVES
    population_size: int = 16
    max_generations: int = 6
    seed: int = 1
    double_support_split: Split = Split.CONSTRAINED
    constraints: Constraints = Constraints.REALISABLE
    """REALISABLE, or PAPER (--paper-setting): see heeltoe_optimizer.evaluation."""
    single_process: bool = False
    served_speed: float = field(default=1.0 / 3.6)
    front_population: int = 24
    """NSGA-II population of the front at each speed (a multiple of 4); 0: no fronts."""
    front_generations: int = 18
    """NSGA-II generation cap of each front (fewer leave fronts of 2-9 members at the default speeds)."""
    paper_sweep: Path = Path("docs/reproduction/sweep.json")
    """The reproduction sweep whose paper-setting optima the fronts figure marks (if it exists)."""

    store_path = InOutput("patterns.sqlite3")
    bag_dir = InOutput("bag")
    report_dir = InOutput("report")
    results_file = InOutput("optimisation_results.jsonl")


def say(message: str) -> None:
    print(f"[heeltoe] {message}", flush=True)
