"""The Pareto study: fronts per speed and seed, their hypervolume, and the single-objective optima against them.

``python -m heeltoe_optimizer.reproduction.studies pareto --output DIR [--speeds-kmh ...] [--seeds 0 1 2]``
runs, for every (speed, seed), NSGA-II (``pareto``) and the single-objective GA for both
objectives with the same population, generation cap and evaluator, and records:

- each front (members' genome, parameters, energy J/m, margin mm) and its hypervolume
  and size per generation, against the stated reference point;
- the end-point comparison: by how much the front's least energy lies below the
  min-energy GA optimum's energy (``energy_gap``, J/m; positive: the optimum lies behind
  the front's end) and the front's largest margin above the max-stability optimum's
  margin (``margin_gap``, mm), and whether each optimum is weakly dominated by a member;
- the spread over seeds at each speed: hypervolume, least energy and largest margin per
  seed, their means and ranges;
- evaluations per second of each run (wall clock, same evaluator).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from heeltoe_optimizer.evaluation import EvaluationSettings
from heeltoe_optimizer.evaluators import WorkerPool
from heeltoe_optimizer.genetic import GAConfig
from heeltoe_optimizer.optimisation import RunOptions, optimise_gait, problem_key
from heeltoe_optimizer.pareto import GaitFront, ParetoConfig, optimise_front
from heeltoe_optimizer.reproduction.concurrent_runs import Cancelled, run_concurrently
from heeltoe_optimizer.reproduction.records import (
    KMH,
    EndPointComparison,
    EnergyMarginPoint,
    FrontMemberRecord,
    FrontRecord,
    PaperOptimum,
    ParetoFile,
    ParetoOutcome,
    SeedSpread,
    SingleObjectiveRecord,
    Spread,
    SweepFile,
    SweepRun,
    json_number,
    read_study,
)
from heeltoe_optimizer.shared_scores import ScoreBook
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective, PatternStore


def single_objective_config(config: ParetoConfig) -> GAConfig:
    """The GA with the front search's population, generation cap, variation and patience."""
    return GAConfig(population_size=config.population_size, crossover_probability=config.crossover_probability,
                    mutation_probability=config.mutation_probability, max_generations=config.max_generations,
                    patience=config.patience, crossover_eta=config.crossover_eta, mutation_eta=config.mutation_eta,
                    gene_mutation_probability=config.gene_mutation_probability)


GARunKey = tuple[str, GAConfig, int]
"""Everything that decides a single-objective GA run's result: its problem
(``optimisation.problem_key``: speed, settings with the objective, robot physics), GA settings, seed."""


def ga_run_key(speed: float, settings: EvaluationSettings, config: GAConfig, seed: int) -> GARunKey:
    """The key of a GA run at ``speed`` (m/s) under ``settings`` (its objective included)."""
    return problem_key(speed, settings), config, seed


def front_record(front: GaitFront, seed: int, wall_time: float) -> FrontRecord:
    """The record of ``optimise_front``'s ``front`` (seed ``seed``, ``wall_time`` s)."""
    result = front.result
    return FrontRecord(
        speed_kmh=front.speed / KMH, speed=front.speed, seed=seed,
        members=tuple(FrontMemberRecord(member.genome, params, member.energy_per_metre, member.stability_margin_mm)
                      for member, params in zip(result.front, front.parameters)),
        history=result.history, hypervolume=result.history[-1].hypervolume, front_size=len(result.front),
        generations=result.generations, evaluations=result.evaluations, stop_reason=result.stop_reason,
        wall_time_s=wall_time, evaluations_per_second=result.evaluations / wall_time)


def _planned(value: float | None, what: str) -> float:
    if value is None:
        raise ValueError(f"the {what} could not be planned: no end-point comparison")
    return value


def end_point_comparison(front: FrontRecord, min_energy: EnergyMarginPoint, max_stability: EnergyMarginPoint
                         ) -> EndPointComparison:
    """How far the single-objective optima lie behind (positive) or beyond (negative) the front's ends."""
    points = [(m.energy_per_metre, m.stability_margin_mm) for m in front.members]
    ga_min_energy = _planned(min_energy.energy_per_metre, "min-energy optimum")
    ga_max_margin = _planned(max_stability.stability_margin_mm, "max-stability optimum")

    def dominated(optimum: EnergyMarginPoint) -> bool:
        energy, margin = _planned(optimum.energy_per_metre, "optimum"), _planned(optimum.stability_margin_mm, "optimum")
        return any(e <= energy and m >= margin for e, m in points)

    return EndPointComparison(
        speed_kmh=front.speed_kmh, seed=front.seed,
        front_min_energy=min(e for e, _ in points), ga_min_energy=ga_min_energy,
        energy_gap=ga_min_energy - min(e for e, _ in points),
        front_max_margin=max(m for _, m in points), ga_max_margin=ga_max_margin,
        margin_gap=max(m for _, m in points) - ga_max_margin,
        min_energy_optimum_dominated=dominated(min_energy),
        max_stability_optimum_dominated=dominated(max_stability),
    )


def _spread(values: Sequence[float | None]) -> Spread:
    known = [v for v in values if v is not None]
    return Spread(tuple(values), float(np.mean(known)) if known else None, float(np.ptp(known)) if known else None)


def seed_spread(fronts: Sequence[FrontRecord]) -> list[SeedSpread]:
    """Per speed: hypervolume, least energy and largest margin of each seed's front, mean and range."""
    spread = []
    for speed in sorted({f.speed_kmh for f in fronts}):
        runs = sorted((f for f in fronts if f.speed_kmh == speed), key=lambda f: f.seed)
        spread.append(SeedSpread(
            speed_kmh=speed, seeds=tuple(f.seed for f in runs), hypervolume=_spread([f.hypervolume for f in runs]),
            min_energy=_spread([json_number(f.history[-1].min_energy) for f in runs]),
            max_margin=_spread([json_number(f.history[-1].max_margin) for f in runs]),
            front_size=_spread([f.front_size for f in runs])))
    return spread


def run_pareto_study(
    speeds_kmh: Sequence[float], seeds: Sequence[int], settings: EvaluationSettings, config: ParetoConfig,
    processes: int | None = None, progress: bool = True, single_objective: bool = True,
    on_run: Callable[[ParetoOutcome], None] | None = None, log: Callable[[str], None] = print,
    pool: WorkerPool | None = None, known_runs: Mapping[GARunKey, SweepRun] | None = None,
    scores: ScoreBook | None = None, concurrent: int = 1,
) -> ParetoOutcome:
    """Fronts (and, if ``single_objective``, both GA optima) for every speed (km/h) and seed,
    every run on ``pool`` if given (else a pool of ``processes`` per run), or through ``scores``
    if given (with the other runs at the speed, e.g. the sweep's: each genome evaluated once);
    ``concurrent`` (speed, seed) cases at a time (``concurrent_runs``; the same records, in order).

    A GA optimum whose ``ga_run_key`` is in ``known_runs`` (e.g. the velocity sweep's, same
    speed, settings, GA settings and seed) is taken from there instead of run again: the GA is
    deterministic, so the run would repeat it exactly.
    """
    ga_config = single_objective_config(config)
    cases = [(speed_kmh, seed) for speed_kmh in speeds_kmh for seed in seeds]

    def run(index: int, cancelled: Cancelled) -> _Case:
        speed_kmh, seed = cases[index]
        start = time.perf_counter()
        points = None if scores is None else scores.point_evaluator(speed_kmh * KMH, settings)
        options = RunOptions(pool=pool, processes=processes, should_cancel=cancelled, progress=progress)
        front = optimise_front(speed_kmh * KMH, settings, config, seed, dataclasses.replace(options, evaluator=points))
        record = front_record(front, seed, time.perf_counter() - start)
        log(f"front {speed_kmh:g} km/h seed {seed}: {record.front_size} members, hypervolume "
            f"{record.hypervolume:.6g}, {record.evaluations_per_second:.1f} evaluations/s"
            + ("" if points is None else f" ({points.computed} of {record.evaluations} evaluated, the others "
                                          "repeats or shared)"))
        case = _Case(record, [], None)
        if single_objective and record.members:
            optima: dict[Objective, SingleObjectiveRecord] = {}
            for objective in OBJECTIVES:
                run_settings = dataclasses.replace(settings, objective=objective)
                known = (known_runs or {}).get(ga_run_key(speed_kmh * KMH, run_settings, ga_config, seed))
                if known is not None:
                    log(f"    {speed_kmh:g} km/h seed {seed} {objective}: the sweep's identical run "
                        f"({known.evaluations} evaluations), reused")
                    optima[objective] = SingleObjectiveRecord.of(known)
                else:
                    evaluator = None if scores is None else scores.fitness_evaluator(speed_kmh * KMH, run_settings)
                    optima[objective] = SingleObjectiveRecord.of(_single_objective_run(
                        speed_kmh, seed, run_settings, ga_config, dataclasses.replace(options, evaluator=evaluator)))
                case.single_objective.append(optima[objective])
            case.end_points = end_point_comparison(record, optima[Objective.MIN_ENERGY],
                                                   optima[Objective.MAX_STABILITY])
            log(f"    {speed_kmh:g} km/h seed {seed} ends: energy gap {case.end_points.energy_gap:+.2f} J/m, "
                f"margin gap {case.end_points.margin_gap:+.1f} mm")
        return case

    finished: dict[int, _Case] = {}

    def outcome() -> ParetoOutcome:
        done = [finished[index] for index in sorted(finished)]
        fronts = [case.front for case in done]
        return ParetoOutcome(tuple(fronts), tuple(r for case in done for r in case.single_objective),
                             tuple(case.end_points for case in done if case.end_points is not None),
                             tuple(seed_spread(fronts)))

    def record_case(index: int, case: _Case) -> None:
        finished[index] = case
        if on_run is not None:
            on_run(outcome())

    run_concurrently([functools.partial(run, index) for index in range(len(cases))], concurrent, record_case)
    return outcome()


@dataclasses.dataclass
class _Case:
    """What one (speed, seed) of the study adds: its front, the GA optima beside it, their comparison."""

    front: FrontRecord
    single_objective: list[SingleObjectiveRecord]
    end_points: EndPointComparison | None


def _single_objective_run(speed_kmh: float, seed: int, settings: EvaluationSettings, config: GAConfig,
                          options: RunOptions) -> SweepRun:
    """One GA run of ``settings.objective`` at ``speed_kmh``, as the sweep records it."""
    start = time.perf_counter()
    optimum = optimise_gait(speed_kmh * KMH, settings, config, seed, options)
    wall_time = time.perf_counter() - start
    return SweepRun.of(speed_kmh, settings, seed, optimum, wall_time)


def paper_optima(sweep: SweepFile | None) -> list[PaperOptimum]:
    """The planned single-objective optima of a sweep (``studies sweep``; none without one) as plot points."""
    points = (PaperOptimum.of(run) for run in (sweep.runs if sweep is not None else ()))
    return [point for point in points if point is not None]


def _number(value: float | None, digits: int = 1) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def report_section(pareto: ParetoFile, figures: str = "") -> list[str]:
    """Markdown lines of a ``studies pareto`` file: fronts, end-point gaps, seed spread, figures
    (``figures``: the PNGs' folder relative to the report, '' for the same one)."""
    reference, config, settings = pareto.reference, pareto.config, pareto.settings
    outcome = pareto.outcome or ParetoOutcome()
    lines = [
        "## Energy-stability trade-off: Pareto fronts (NSGA-II)", "",
        f"`{pareto.command}`", "",
        f"NSGA-II over Table 5's genome, population {config.population_size}, at most "
        f"{config.max_generations} generations, split **{settings.split}**, constraints "
        f"**{settings.constraints or 'n/a'}** (\"paper\": the three printed penalties only, the "
        "paper's reading; \"realisable\": every realisability check); constraint-domination "
        "(gaits without violations first, then by total violation). Hypervolume in J/m x mm against the reference "
        f"point ({reference.energy_per_metre:g} J/m, {reference.stability_margin_mm:g} mm): members with a "
        "negative margin or more energy add nothing.", "",
        "| km/h | seed | members | hypervolume | least energy (J/m) | largest margin (mm) | generations | evaluations/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for f in outcome.fronts:
        last = f.history[-1]
        lines.append(f"| {f.speed_kmh:g} | {f.seed} | {f.front_size} | {f.hypervolume:.0f} | "
                     f"{_number(last.min_energy)} | {_number(last.max_margin)} | {f.generations} | "
                     f"{f.evaluations_per_second:.1f} |")
    if outcome.end_points:
        lines += ["", "Single-objective GA optima (same population, generations, seed and evaluator) against the "
                  "front's ends. Energy gap = GA min-energy optimum's energy minus the front's least energy; margin "
                  "gap = the front's largest margin minus the GA max-stability optimum's margin; positive: the "
                  "optimum lies behind the front's end.", "",
                  "| km/h | seed | GA min energy (J/m) | front least (J/m) | energy gap | GA max margin (mm) | "
                  "front largest (mm) | margin gap | dominated by a member (E / S) |", "|---|---|---|---|---|---|---|---|---|"]
        for e in outcome.end_points:
            lines.append(f"| {e.speed_kmh:g} | {e.seed} | {e.ga_min_energy:.2f} | {e.front_min_energy:.2f} | "
                         f"{e.energy_gap:+.2f} | {e.ga_max_margin:.1f} | {e.front_max_margin:.1f} | "
                         f"{e.margin_gap:+.1f} | {e.min_energy_optimum_dominated} / "
                         f"{e.max_stability_optimum_dominated} |")
    for s in outcome.seed_spread:
        if len(s.seeds) > 1:
            hypervolume = s.hypervolume
            lines += ["", f"Spread over seeds {', '.join(map(str, s.seeds))} at {s.speed_kmh:g} km/h: hypervolume "
                      f"{', '.join(f'{v:.0f}' for v in hypervolume.values if v is not None)} (range "
                      f"{_number(hypervolume.range, 0)}"
                      + (f", {hypervolume.range / hypervolume.mean:.1%} of the mean"
                         if hypervolume.mean and hypervolume.range is not None else "")
                      + f"); least energy {', '.join(_number(v) for v in s.min_energy.values)} J/m; "
                      f"largest margin {', '.join(_number(v) for v in s.max_margin.values)} mm; members "
                      f"{', '.join(map(str, s.front_size.values))}."]
    return lines + ["", f"![Pareto fronts]({figures}pareto_fronts.png) "
                        f"![Hypervolume and front size per generation]({figures}pareto_hypervolume.png)", ""]


@dataclass(frozen=True)
class StoredFront:
    """A front of a pattern store as the figures plot it: speed (km/h and m/s), seed, the store's
    front id and hypervolume (J/m x mm), its members by increasing energy."""

    speed_kmh: float
    speed: float
    seed: int
    front_id: int
    hypervolume: float
    members: tuple[StoredMember, ...]


@dataclass(frozen=True)
class StoredMember:
    """A stored front member: pattern id, energy (J/m) and margin (mm)."""

    pattern_id: int
    energy_per_metre: float
    stability_margin_mm: float


def stored_front_records(store: PatternStore) -> list[StoredFront]:
    """Every front of a pattern store, for ``study_figures.fronts_figure`` in a report of what a
    run stored (e.g. the main job's)."""
    return [StoredFront(speed_kmh=front.speed / KMH, speed=front.speed, seed=front.seed, front_id=front.id,
                        hypervolume=front.hypervolume,
                        members=tuple(StoredMember(m.id, m.energy_per_metre, m.stability_margin_mm)
                                      for m in store.front_members(front.id)))
            for front in store.fronts()]


def main(argv: list[str] | None = None) -> int:
    """``python -m heeltoe_optimizer.reproduction.pareto_study DIR [DIR ...] --output FILE.md``: the Pareto
    sections of the ``studies pareto`` results in each DIR, as one Markdown page."""
    parser = argparse.ArgumentParser(prog="python -m heeltoe_optimizer.reproduction.pareto_study", description=main.__doc__)
    parser.add_argument("results", type=Path, nargs="+", help="folders holding a pareto.json")
    parser.add_argument("--output", type=Path, required=True, help="Markdown file to write")
    arguments = parser.parse_args(argv)
    missing = [folder for folder in arguments.results if not (folder / "pareto.json").exists()]
    if missing:
        print(f"pareto_study: no pareto.json in {', '.join(map(str, missing))}", file=sys.stderr)
        return 2
    lines = ["# Energy-stability trade-off", ""]
    for folder in arguments.results:
        relative = os.path.relpath(folder, arguments.output.parent)
        lines += report_section(read_study(folder / "pareto.json", ParetoFile), f"{relative}/")
    arguments.output.write_text("\n".join(lines) + "\n")
    print(arguments.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
