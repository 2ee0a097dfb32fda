"""Reproduction studies of Sections 5-6: velocity sweep, q_ff x q_fb surfaces, x_am, split.

One command per study, each writing PNG figures and a JSON results file into ``--output``::

    python -m heeltoe_optimizer.reproduction.studies sweep   --output DIR   # Fig. 10-11: GA per speed and objective
    python -m heeltoe_optimizer.reproduction.studies surface --output DIR   # Fig. 12-13: grid over q_ff x q_fb
    python -m heeltoe_optimizer.reproduction.studies swing-mid --output DIR # x_am = D_c/2 (printed) vs D_c
    python -m heeltoe_optimizer.reproduction.studies split   --output DIR   # pseudoinverse vs constrained split
    python -m heeltoe_optimizer.reproduction.studies ablation --output DIR  # Fig. 12-13 moving one modelling choice at a time
    python -m heeltoe_optimizer.reproduction.studies all     --output DIR   # the five above, in that order
    python -m heeltoe_optimizer.reproduction.studies pareto  --output DIR   # fronts per speed and seed (pareto_study)
    python -m heeltoe_optimizer.reproduction.studies sweep surface pareto --output DIR  # several, in turn, one pool

Every study runs the realisable setting (constrained split, every realisability check a
constraint) unless ``--paper-setting`` asks for the paper's literal reading (pseudoinverse
split, only the three printed penalties); ``ablation`` always starts from the paper setting.

``surface`` and ``split`` also use the sweep's optima when ``DIR/sweep.json`` exists (the
surface around the 1 km/h min-energy optimum, the split of every optimum).

The sweep runs the DEAP GA of ``genetic`` over Table 5's genome (``search_space``) once per
(speed, objective), all with the same seed, evaluated on a ``WorkerPool`` over every
core by default, one pool for every run of the command (its workers start and warm up once),
two runs at a time (``concurrent_runs``; ``--concurrent-runs``), and every run at one speed
sharing one evaluation of each genome (``shared_scores``: the two objectives' GA runs and the
front search there start from the same generation).  Neither changes a result.
GA defaults (``genetic.GAConfig``): Eq. 19's population 100, crossover 0.8, mutation 0.2; the paper gives no generation count, so a run stops when its best fitness has not
improved by more than 1e-6 for 15 generations ("converged") or at 100 generations ("max_generations").
Each (speed, objective) result is written to the JSON as soon as it is known, and a run
given ``--checkpoint-dir`` resumes after a kill.

JSON conventions: SI units (m, rad, m/s, J/m, N m, W) except the stability margin, in mm as
Eq. 18 defines it, and speeds also given in km/h as the paper plots them; a value that
could not be computed (unplannable gait) is null.  Every file records the split, energy
measure and penalty limits that produced it, and the command line that made it.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import functools
import json
import math
import os
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TypeVar

import numpy as np

from heeltoe_dynamics.contacts import SPLITS, Split
from heeltoe_optimizer.evaluation import (
    Constraints,
    EvaluationSettings,
    cached_model,
    evaluate_gait,
    evaluate_with_dynamics,
)
from heeltoe_optimizer.evaluators import WorkerPool, open_worker_pool
from heeltoe_optimizer.genetic import GAConfig
from heeltoe_optimizer.objectives import ENERGY_MEASURES, EnergyMeasure, support_margin
from heeltoe_optimizer.optimisation import RunOptions, optimise_gait
from heeltoe_optimizer.pareto import ParetoConfig
from heeltoe_optimizer.realisability import RealisabilityLimits
from heeltoe_optimizer.reproduction import pareto_study, study_figures
from heeltoe_optimizer.reproduction.concurrent_runs import CONCURRENT_RUNS, Cancelled, run_concurrently
from heeltoe_optimizer.reproduction.records import (
    KMH,
    AblationFile,
    AblationVariant,
    ParetoFile,
    ParetoOutcome,
    SplitFile,
    SplitRow,
    StudyFile,
    StudyMetrics,
    StudySettings,
    SurfaceFile,
    SurfacePoint,
    SurfaceResult,
    SweepFile,
    SweepRun,
    SwingMidCase,
    SwingMidFile,
    ZmpOffset,
    ZmpTrace,
    json_number,
    json_numbers,
    read_study,
    write_study,
)
from heeltoe_optimizer.search_space import decode
from heeltoe_optimizer.shared_scores import ScoreBook, ScoreView
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective
from heeltoe_planner.foot_trajectory import FootInterpolation, PitchInterpolation, SwingInterpolation
from heeltoe_planner.gait_parameters import GaitParameters, without_zero_rolls
from heeltoe_planner.phases import FootPhase

DEFAULT_SPEEDS_KMH: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0)
SURFACE_SPEED_KMH = 1.0
"""Speed of the paper's Fig. 12-13 surfaces."""
DEFAULT_GA = GAConfig()
"""genetic's defaults: Eq. 19's population, crossover and mutation, its generation cap and convergence."""
QUICK_GA = GAConfig(population_size=8, max_generations=2, patience=2, elite_count=2, hall_of_fame_size=4)
QUICK_SPEEDS_KMH: tuple[float, ...] = (0.75, 1.5)
QUICK_PARETO = ParetoConfig(population_size=8, max_generations=2, patience=2)
QUICK_SURFACE_STEP_DEG = 10.0
PRINTED_SWING_MID_X_RATIO = 0.5
"""x_am / D_c as printed (a quarter of the 2*D_c swing stride)."""
MID_STRIDE_SWING_MID_X_RATIO = 1.0
"""x_am / D_c if the print means D_c (mid-stride)."""
FILES = {"sweep": "sweep.json", "surface": "surface.json", "swing-mid": "swing_mid.json", "split": "split.json",
         "pareto": "pareto.json", "ablation": "ablation.json"}


def _log(message: str) -> None:
    """One line to stderr, written whole (concurrent runs log from two threads)."""
    sys.stderr.write(message + "\n")
    sys.stderr.flush()


# --- a. velocity sweep ---------------------------------------------------------------------


def run_velocity_sweep(
    speeds_kmh: Sequence[float],
    objectives: Sequence[Objective],
    settings: EvaluationSettings,
    config: GAConfig,
    seed: int,
    processes: int | None = None,
    checkpoint_dir: Path | None = None,
    progress: bool = True,
    on_run: Callable[[list[SweepRun]], None] | None = None,
    pool: WorkerPool | None = None,
    scores: ScoreBook | None = None,
    concurrent: int = 1,
) -> list[SweepRun]:
    """One GA per (speed in km/h, objective); ``settings.objective`` is replaced per run,
    every run on ``pool`` if given (else a pool of ``processes`` per run), or through
    ``scores`` if given (the runs at one speed then evaluate each genome once between them);
    ``concurrent`` runs at a time (``concurrent_runs``; the same records, in the same order).

    Returns one record per run: speed, best genome, decoded parameters, metrics, GA
    outcome (generations, stop reason, evaluations, best-so-far history), wall time (s)
    and split.  ``on_run`` receives the records finished so far, in order, after every run.
    """
    cases = [(speed_kmh, objective) for speed_kmh in speeds_kmh for objective in objectives]

    def run(index: int, cancelled: Cancelled) -> SweepRun:
        speed_kmh, objective = cases[index]
        run_settings = dataclasses.replace(settings, objective=objective)
        checkpoint = None
        if checkpoint_dir is not None:
            checkpoint_dir.mkdir(parents=True, exist_ok=True)
            checkpoint = checkpoint_dir / f"ga_{objective}_{speed_kmh:.3f}kmh_seed{seed}.json"
        _log(f"[{index + 1}/{len(cases)}] {speed_kmh:g} km/h {objective}")
        start = time.perf_counter()
        evaluator = None if scores is None else scores.fitness_evaluator(speed_kmh * KMH, run_settings)
        optimum = optimise_gait(
            speed_kmh * KMH,
            run_settings,
            config,
            seed,
            RunOptions(evaluator=evaluator, pool=pool, processes=processes, checkpoint_path=checkpoint,
                       should_cancel=cancelled, progress=progress),
        )
        wall_time = time.perf_counter() - start
        result = optimum.result
        m = optimum.metrics
        _log(
            f"    [{index + 1}/{len(cases)}] {speed_kmh:g} km/h {objective}: {result.stop_reason} after "
            f"{result.generations} generations, {result.evaluations} evaluations{_computed(evaluator)}, "
            f"{wall_time:.1f} s: {m.energy_per_metre:.2f} J/m, {m.stability_margin_mm:.1f} mm"
            + ("" if m.feasible else f", INFEASIBLE ({'; '.join(m.reasons)})")
            + ("" if m.realisable else ", NOT REALISABLE")
        )
        return SweepRun.of(speed_kmh, run_settings, seed, optimum, wall_time)

    finished: dict[int, SweepRun] = {}

    def record(index: int, sweep_run: SweepRun) -> None:
        finished[index] = sweep_run
        if on_run is not None:
            on_run([finished[i] for i in sorted(finished)])

    return run_concurrently([functools.partial(run, index) for index in range(len(cases))], concurrent, record)


def _computed(evaluator: ScoreView | None) -> str:
    """How many of a run's genomes were evaluated for it (the rest were repeats or shared)."""
    return "" if evaluator is None else f" ({evaluator.computed} evaluated, the others repeats or shared)"


# --- b. q_ff x q_fb surfaces -----------------------------------------------------------------


def surface_parameters(base: GaitParameters, q_ff: float, q_fb: float) -> GaitParameters:
    """``base`` with heel-strike pitch ``q_ff`` and toe-roll pitch ``q_fb`` (rad).

    An angle of 0 removes that motion and its rolling interval (``variant``), as the GA's
    ``decode`` does; a non-zero angle on a base without that motion restores Table 3's
    rolling ratios (T_dm1 = 0.3 T_d, T_dm2 = 0.7 T_d).
    """
    table3 = GaitParameters()
    params = dataclasses.replace(
        base,
        q_ff=q_ff,
        q_fb=q_fb,
        heel_roll_ratio=base.heel_roll_ratio or table3.heel_roll_ratio,
        toe_roll_start_ratio=base.toe_roll_start_ratio if base.toe_roll_start_ratio < 1.0
        else table3.toe_roll_start_ratio,
    )
    return without_zero_rolls(params)


def run_surface(
    base: GaitParameters,
    q_ff_values: Sequence[float],
    q_fb_values: Sequence[float],
    settings: EvaluationSettings,
    label: str,
) -> SurfaceResult:
    """Energy per metre and margin of ``base`` over a q_ff x q_fb grid (rad).

    Arrays are indexed ``[i_fb][i_ff]``; a point with any violation is infeasible (its
    planned values are still stored, null when it could not be planned) and its violation
    kinds are counted.  The argmin of the settings' energy measure is taken over feasible
    points, and separately over every planned point.
    """
    model = cached_model(settings.urdf_path)
    shape = (len(q_fb_values), len(q_ff_values))
    energy, energy_absolute, margin = np.full(shape, np.nan), np.full(shape, np.nan), np.full(shape, np.nan)
    feasible = np.zeros(shape, dtype=bool)
    reasons: list[list[tuple[str, ...]]] = [[() for _ in q_ff_values] for _ in q_fb_values]
    counts: collections.Counter[str] = collections.Counter()
    for i, q_fb in enumerate(q_fb_values):
        for j, q_ff in enumerate(q_ff_values):
            metrics = evaluate_gait(surface_parameters(base, q_ff, q_fb), model, settings)
            energy[i, j] = metrics.energy(settings.energy_measure)
            energy_absolute[i, j] = metrics.energy_per_metre_absolute
            margin[i, j] = metrics.stability_margin_mm
            feasible[i, j] = metrics.feasible
            reasons[i][j] = tuple(str(v.kind) for v in metrics.violations)
            counts.update(reasons[i][j])

    def argmin(mask: np.ndarray) -> SurfacePoint | None:
        if not mask.any():
            return None
        i, j = (int(index) for index in np.unravel_index(np.argmin(np.where(mask, energy, np.inf)), shape))
        return SurfacePoint(float(q_ff_values[j]), float(q_fb_values[i]), float(energy[i, j]), float(margin[i, j]))

    def grid(values: np.ndarray) -> tuple[tuple[float | None, ...], ...]:
        return tuple(tuple(json_numbers(row)) for row in values)

    return SurfaceResult(
        label=label, speed=base.speed, speed_kmh=base.speed / KMH, base_parameters=base,
        q_ff=tuple(float(v) for v in q_ff_values), q_fb=tuple(float(v) for v in q_fb_values),
        energy_per_metre=grid(energy), energy_per_metre_absolute=grid(energy_absolute),
        stability_margin_mm=grid(margin), feasible=tuple(tuple(bool(v) for v in row) for row in feasible),
        violations=tuple(tuple(row) for row in reasons), infeasible_count=int((~feasible).sum()),
        violation_counts=dict(sorted(counts.items())), argmin_energy_feasible=argmin(feasible),
        argmin_energy_planned=argmin(np.isfinite(energy)), settings=StudySettings.of(settings),
    )


def angle_grid(low_deg: float, high_deg: float, step_deg: float) -> list[float]:
    """Angles from ``low_deg`` to ``high_deg`` inclusive every ``step_deg``, in rad."""
    count = math.floor((high_deg - low_deg) / step_deg + 1e-9) + 1
    return [math.radians(low_deg + k * step_deg) for k in range(count)]


def checked_sweep_runs(sweep: SweepFile | None, settings: EvaluationSettings, config: GAConfig
                       ) -> dict[pareto_study.GARunKey, SweepRun]:
    """The runs of a sweep (``studies sweep``) that ``settings`` and ``config`` would repeat, by
    ``pareto_study.ga_run_key``: none unless the file records the same settings and GA
    settings; each run's best genome decoded and scored again (one evaluation) must give the
    recorded parameters and metrics, else that run is left out (another model or code)."""
    if sweep is None or sweep.settings != StudySettings.of(settings) or sweep.ga != config:
        return {}
    model = cached_model(settings.urdf_path)
    checked = {}
    for run in sweep.runs:
        run_settings = dataclasses.replace(settings, objective=Objective(run.objective))
        parameters = decode(run.best_genome, run.speed, model, settings.base)
        rescored = StudyMetrics.of(evaluate_gait(parameters, model, run_settings)).to_json()
        if parameters == run.parameters and json.loads(json.dumps(rescored)) == run.metrics.to_json():
            checked[pareto_study.ga_run_key(run.speed, run_settings, config, run.seed)] = run
    return checked


def optimum_at(sweep: SweepFile, objective: Objective, speed_kmh: float) -> SweepRun | None:
    """The sweep run of ``objective`` at ``speed_kmh``, or None."""
    for run in sweep.runs:
        if run.objective == objective and math.isclose(run.speed_kmh, speed_kmh):
            return run
    return None


# --- c. x_am = D_c/2 or D_c ------------------------------------------------------------------


def single_support_mask(phase: np.ndarray) -> np.ndarray:
    """Samples (N,) at which exactly one foot is in contact, from phases (N, 2)."""
    swinging = np.asarray(phase) == FootPhase.SWING
    return swinging.sum(axis=1) == 1


def run_swing_mid(
    speeds_kmh: Sequence[float], ratios: Sequence[float], settings: EvaluationSettings
) -> tuple[list[SwingMidCase], list[ZmpTrace]]:
    """Table 3's gait at each speed with each x_am / D_c ratio: ZMP in single support, margin, energy.

    Per case: metrics (all energies, overall margin mm), the single-support margin (mm) and
    the ZMP's offset (m) from the middle of the support foot's sole interval in single
    support (min, mean, max); and at the figure speed the ZMP and support interval traces.
    """
    model = cached_model(settings.urdf_path)
    cases: list[SwingMidCase] = []
    traces: list[ZmpTrace] = []
    for speed_kmh in speeds_kmh:
        for ratio in ratios:
            params = dataclasses.replace(GaitParameters.table3(model, speed_kmh * KMH), swing_mid_x_ratio=ratio)
            metrics, dynamics = evaluate_with_dynamics(params, model, settings)
            case = SwingMidCase(speed_kmh, ratio, params.swing_mid_x, StudyMetrics.of(metrics))
            if dynamics is not None:
                single = single_support_mask(dynamics.phase)
                offset = dynamics.zmp_kinematic - dynamics.support_interval.mean(axis=1)
                case = dataclasses.replace(
                    case,
                    single_support_margin_mm=float(1000.0 * support_margin(dynamics.zmp_kinematic[single],
                                                                           dynamics.support_interval[single]).min()),
                    single_support_zmp_offset=ZmpOffset(float(offset[single].min()), float(offset[single].mean()),
                                                        float(offset[single].max())))
                if math.isclose(speed_kmh, SURFACE_SPEED_KMH):
                    traces.append(ZmpTrace(ratio, tuple(dynamics.time.tolist()), tuple(dynamics.zmp_kinematic.tolist()),
                                           tuple((rear, front) for rear, front in dynamics.support_interval.tolist())))
            cases.append(case)
    return cases, traces


# --- d. split sensitivity --------------------------------------------------------------------


def run_split(gaits: Sequence[tuple[str, GaitParameters]], settings: EvaluationSettings) -> list[SplitRow]:
    """Each labelled gait's metrics under every double-support split (``SPLITS``).

    Per gait and split the metrics; per gait the relative change of each energy measure
    from the pseudoinverse (Eq. 14) to the constrained split.
    """
    model = cached_model(settings.urdf_path)
    rows: list[SplitRow] = []
    for label, params in gaits:
        by_split = {split: evaluate_gait(params, model, dataclasses.replace(settings, split=split)) for split in SPLITS}
        change: dict[EnergyMeasure, float | None] = {}
        for measure in ENERGY_MEASURES[:2]:
            reference, other = by_split[Split.PSEUDOINVERSE].energy(measure), by_split[Split.CONSTRAINED].energy(measure)
            change[measure] = json_number((other - reference) / reference) if reference else None
        rows.append(SplitRow(label, params.speed / KMH, params,
                             {split: StudyMetrics.of(m) for split, m in by_split.items()}, change))
    return rows


# --- command line ----------------------------------------------------------------------------


def _settings(arguments: argparse.Namespace) -> EvaluationSettings:
    """The realisable setting, or with --paper-setting the paper's literal reading
    (pseudoinverse split, only the three printed penalties); --split overrides the split."""
    return EvaluationSettings(
        split=arguments.split or (Split.PSEUDOINVERSE if arguments.paper_setting else Split.CONSTRAINED),
        constraints=Constraints.PAPER if arguments.paper_setting else Constraints.REALISABLE,
        energy_measure=arguments.energy_measure,
        limits=RealisabilityLimits(power_limit=arguments.power_limit),
        base=GaitParameters(swing_mid_x_ratio=arguments.swing_mid_x_ratio),
    )


def _command(argv: Sequence[str]) -> str:
    """The command line that made a results file."""
    return "python -m heeltoe_optimizer.reproduction.studies " + shlex.join(argv)


def _speeds(arguments: argparse.Namespace) -> list[float]:
    if arguments.speeds_kmh:
        return list(arguments.speeds_kmh)
    return list(QUICK_SPEEDS_KMH if arguments.quick else DEFAULT_SPEEDS_KMH)


SearchConfig = TypeVar("SearchConfig", GAConfig, ParetoConfig)


def _search_config(arguments: argparse.Namespace, config: SearchConfig) -> SearchConfig:
    """``config`` with the population, generation cap and patience the command line gives."""
    return dataclasses.replace(
        config,
        population_size=arguments.population or config.population_size,
        max_generations=arguments.max_generations if arguments.max_generations is not None else config.max_generations,
        patience=arguments.patience or config.patience,
    )


def _concurrent_runs(arguments: argparse.Namespace) -> int:
    """Runs at a time: ``--concurrent-runs``, by default ``CONCURRENT_RUNS`` on a worker pool and
    one when evaluating in this process (threads would only share its one core)."""
    if arguments.concurrent_runs:
        return int(arguments.concurrent_runs)
    return 1 if arguments.pool is None else CONCURRENT_RUNS


def _sweep(arguments: argparse.Namespace, argv: Sequence[str]) -> SweepFile:
    output: Path = arguments.output
    settings = _settings(arguments)
    config = _search_config(arguments, QUICK_GA if arguments.quick else DEFAULT_GA)
    sweep = SweepFile(command=_command(argv), quick=arguments.quick, speeds_kmh=tuple(_speeds(arguments)),
                      objectives=tuple(arguments.objectives), ga=config, seed=arguments.seed,
                      processes=arguments.processes or os.cpu_count() or 1, settings=StudySettings.of(settings))
    start = time.perf_counter()

    def save(runs: list[SweepRun]) -> None:
        nonlocal sweep
        sweep = dataclasses.replace(sweep, runs=tuple(runs), wall_time_s=time.perf_counter() - start)
        write_study(output / FILES["sweep"], sweep)

    runs = run_velocity_sweep(sweep.speeds_kmh, arguments.objectives, settings, config, arguments.seed,
                              arguments.processes, arguments.checkpoint_dir, not arguments.no_progress, save,
                              arguments.pool, arguments.scores, _concurrent_runs(arguments))
    save(runs)
    arguments.ga_runs = {pareto_study.ga_run_key(run.speed, dataclasses.replace(settings, objective=run.objective),
                                                 config, run.seed): run for run in runs}
    _beside(arguments, study_figures.sweep_figures, sweep, output)
    return sweep


def table3_gait(settings: EvaluationSettings, speed_kmh: float) -> GaitParameters:
    """Table 3's gait at ``speed_kmh`` on the settings' robot, with the settings' x_am / D_c."""
    return dataclasses.replace(GaitParameters.table3(cached_model(settings.urdf_path), speed_kmh * KMH),
                               swing_mid_x_ratio=settings.base.swing_mid_x_ratio)


def _sweep_at(path: Path) -> SweepFile | None:
    """The sweep results file at ``path`` (``studies sweep``'s), None if there is none."""
    return read_study(path, SweepFile) if path.exists() else None


def _surface(arguments: argparse.Namespace, argv: Sequence[str]) -> SurfaceFile:
    output: Path = arguments.output
    settings = _settings(arguments)
    step = arguments.step_deg or (QUICK_SURFACE_STEP_DEG if arguments.quick else 1.0)
    grid = angle_grid(arguments.low_deg, arguments.high_deg, step)
    bases = [("table3", table3_gait(settings, SURFACE_SPEED_KMH))]
    sweep = _sweep_at(output / FILES["sweep"])
    run = None if sweep is None else optimum_at(sweep, Objective.MIN_ENERGY, SURFACE_SPEED_KMH)
    if run is not None:
        bases.append(("min_energy_optimum", run.parameters))
    start = time.perf_counter()
    surfaces = []
    for label, base in bases:
        _log(f"surface around {label}: {len(grid)} x {len(grid)} points")
        surfaces.append(run_surface(base, grid, grid, settings, label))
    surface = SurfaceFile(_command(argv), arguments.quick, tuple(surfaces), wall_time_s=time.perf_counter() - start)
    write_study(output / FILES["surface"], surface)
    study_figures.surface_figures(surface, output)
    return surface


def _swing_mid(arguments: argparse.Namespace, argv: Sequence[str]) -> SwingMidFile:
    output: Path = arguments.output
    start = time.perf_counter()
    speeds = sorted(set(_speeds(arguments)) | {SURFACE_SPEED_KMH})
    ratios, settings = (PRINTED_SWING_MID_X_RATIO, MID_STRIDE_SWING_MID_X_RATIO), _settings(arguments)
    cases, traces = run_swing_mid(speeds, ratios, settings)
    swing_mid = SwingMidFile(_command(argv), arguments.quick, ratios, tuple(speeds), tuple(cases), tuple(traces),
                             StudySettings.of(settings), wall_time_s=time.perf_counter() - start)
    write_study(output / FILES["swing-mid"], swing_mid)
    study_figures.swing_mid_figure(swing_mid, output)
    return swing_mid


def _split(arguments: argparse.Namespace, argv: Sequence[str]) -> SplitFile:
    output: Path = arguments.output
    settings = _settings(arguments)
    gaits = [(f"table3 {v:g} km/h", table3_gait(settings, v)) for v in _speeds(arguments)]
    sweep = _sweep_at(output / FILES["sweep"])
    gaits += [(f"{run.objective} {run.speed_kmh:g} km/h", run.parameters) for run in (sweep.runs if sweep else ())]
    start = time.perf_counter()
    rows = run_split(gaits, settings)
    split = SplitFile(_command(argv), arguments.quick, SPLITS, tuple(rows), StudySettings.of(settings),
                      wall_time_s=time.perf_counter() - start)
    write_study(output / FILES["split"], split)
    study_figures.split_figure(split, output)
    return split


def _pareto(arguments: argparse.Namespace, argv: Sequence[str]) -> ParetoFile:
    output: Path = arguments.output
    settings = _settings(arguments)
    config = _search_config(arguments, QUICK_PARETO if arguments.quick else ParetoConfig())
    speeds = list(arguments.speeds_kmh) if arguments.speeds_kmh else [SURFACE_SPEED_KMH]
    seeds = list(arguments.seeds) if arguments.seeds else [arguments.seed]
    sweep = _sweep_at(arguments.paper_sweep or output / FILES["sweep"])
    optima = pareto_study.paper_optima(sweep)
    known_runs = arguments.ga_runs or checked_sweep_runs(sweep, settings, pareto_study.single_objective_config(config))
    pareto = ParetoFile(command=_command(argv), quick=arguments.quick, speeds_kmh=tuple(speeds), seeds=tuple(seeds),
                        config=config, reference=config.reference, settings=StudySettings.of(settings),
                        paper_optima=tuple(optima))
    start = time.perf_counter()

    def save(outcome: ParetoOutcome) -> None:
        nonlocal pareto
        pareto = dataclasses.replace(pareto, outcome=outcome, wall_time_s=time.perf_counter() - start)
        write_study(output / FILES["pareto"], pareto)

    outcome = pareto_study.run_pareto_study(speeds, seeds, settings, config, arguments.processes,
                                            not arguments.no_progress, not arguments.no_single_objective, save, _log,
                                            arguments.pool, known_runs, arguments.scores, _concurrent_runs(arguments))
    save(outcome)
    study_figures.fronts_figure(outcome.fronts, output, optima, pareto.reference)
    study_figures.hypervolume_figure(outcome.fronts, output)
    return pareto


ANTHROPOMETRIC_COM_FRACTION = 0.433
"""Thigh and shank centre of mass as a fraction of the segment length from its proximal joint
(Winter's anthropometric tables), the ablation's alternative to the URDF's mid-length."""


def anthropometric_urdf(text: str, thigh_length: float, shank_length: float) -> str:
    """The shipped URDF with thigh and shank centres of mass moved from mid-length to
    ``ANTHROPOMETRIC_COM_FRACTION`` of the segment from the proximal joint."""
    for length in sorted({thigh_length, shank_length}):
        text = text.replace(f'<origin xyz="0 0 {-length / 2:g}" rpy="0 0 0"/>\n      <mass',
                            f'<origin xyz="0 0 {-ANTHROPOMETRIC_COM_FRACTION * length:.6g}" rpy="0 0 0"/>\n      <mass')
    return text


def run_ablation(base: GaitParameters, grid: Sequence[float], variants: Sequence[tuple[str, EvaluationSettings]]
                 ) -> list[AblationVariant]:
    """The q_ff x q_fb surface around ``base`` under each (name, settings) variant, each one
    modelling choice away from the first (the baseline)."""
    return [AblationVariant(name, run_surface(base, grid, grid, settings, name)) for name, settings in variants]


INTERPOLATION_VARIANTS: tuple[tuple[str, FootInterpolation], ...] = (
    ("foot pitch: quintic at rest at every knot", FootInterpolation(pitch=PitchInterpolation.REST_QUINTIC)),
    ("foot pitch: shape-preserving quintic", FootInterpolation(pitch=PitchInterpolation.SHAPE_PRESERVING)),
    ("swing ankle: quintic, apex at the mid knot", FootInterpolation(swing=SwingInterpolation.APEX_QUINTIC)),
)
"""The ablation's alternatives to the planner's clamped splines between the paper's knots
(the paper asks only for "appropriate spline curves" with continuous speed and acceleration)."""


def _ablation(arguments: argparse.Namespace, argv: Sequence[str]) -> AblationFile:
    """Fig. 12's argmin and Fig. 13's margin slope, moving one modelling choice at a time away
    from the paper setting: the split, x_am, the link centres of mass, the interpolation of
    foot pitch and swing between the knots.  Each variant's record names its ``choice``."""
    output: Path = arguments.output
    baseline = dataclasses.replace(_settings(arguments), split=Split.PSEUDOINVERSE, constraints=Constraints.PAPER)
    model = cached_model(baseline.urdf_path)
    urdf = output / "ablation_anthropometric_com.urdf"
    urdf.write_text(anthropometric_urdf(model.urdf_text, model.right.thigh_length, model.right.shank_length))
    step = arguments.step_deg or (QUICK_SURFACE_STEP_DEG if arguments.quick else 1.0)
    grid = angle_grid(arguments.low_deg, arguments.high_deg, step)
    variants = [
        ("paper setting", "baseline", baseline),
        ("constrained split", "split", dataclasses.replace(baseline, split=Split.CONSTRAINED)),
        *[(f"x_am = {ratio:g} D_c", "x_am",
           dataclasses.replace(baseline, base=dataclasses.replace(baseline.base, swing_mid_x_ratio=ratio)))
          for ratio in (0.3, 0.7)],
        (f"thigh/shank CoM at {ANTHROPOMETRIC_COM_FRACTION:g} length", "centre of mass",
         dataclasses.replace(baseline, urdf_path=str(urdf))),
        *[(name, "interpolation", dataclasses.replace(baseline, interpolation=interpolation))
          for name, interpolation in INTERPOLATION_VARIANTS],
    ]
    start = time.perf_counter()
    runs: list[AblationVariant] = []
    for name, choice, settings in variants:
        base = table3_gait(settings, SURFACE_SPEED_KMH)
        _log(f"ablation {name}: {len(grid)} x {len(grid)} points")
        runs += [dataclasses.replace(run, choice=choice) for run in run_ablation(base, grid, [(name, settings)])]
    ablation = AblationFile(_command(argv), arguments.quick, tuple(runs), StudySettings.of(baseline),
                            wall_time_s=time.perf_counter() - start)
    write_study(output / FILES["ablation"], ablation)
    return ablation


STUDIES: dict[str, Callable[[argparse.Namespace, Sequence[str]], StudyFile]] = {
    "sweep": _sweep, "surface": _surface, "swing-mid": _swing_mid, "split": _split, "ablation": _ablation,
    "pareto": _pareto}
ALL_STUDIES = ("sweep", "surface", "swing-mid", "split", "ablation")
"""What ``all`` runs: the paper's studies and their ablation (the Pareto study goes beyond the paper)."""
IN_PROCESS_STUDIES = frozenset({"surface", "swing-mid", "split", "ablation"})
"""The studies that evaluate in this process, not on the worker pool (``main`` runs them beside it)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m heeltoe_optimizer.reproduction.studies", description=__doc__.split("\n")[0])
    parser.add_argument("study", nargs="+", choices=[*STUDIES, "all"],
                        help="one or more studies, run in turn in this process on one worker pool")
    parser.add_argument("--output", type=Path, default=Path("output/studies"), help="folder for PNGs and JSON")
    parser.add_argument("--quick", action="store_true",
                        help=f"test preset: speeds {QUICK_SPEEDS_KMH} km/h, population {QUICK_GA.population_size}, "
                             f"{QUICK_GA.max_generations} generations, surface every {QUICK_SURFACE_STEP_DEG:g} deg")
    parser.add_argument("--speeds-kmh", type=float, nargs="+", help=f"speeds (km/h); default {DEFAULT_SPEEDS_KMH}")
    parser.add_argument("--objectives", nargs="+", choices=OBJECTIVES, default=list(OBJECTIVES))
    parser.add_argument("--seed", type=int, default=0, help="GA seed, the same for every run")
    parser.add_argument("--seeds", type=int, nargs="+", help="pareto: seeds to run at every speed (default --seed)")
    parser.add_argument("--no-single-objective", action="store_true",
                        help="pareto: skip the single-objective GA runs of the end-point comparison")
    parser.add_argument("--paper-sweep", type=Path,
                        help="pareto: sweep.json whose optima the figure marks (default OUTPUT/sweep.json)")
    parser.add_argument("--population", type=int, help=f"default {DEFAULT_GA.population_size}")
    parser.add_argument("--max-generations", type=int, help=f"generation cap; default {DEFAULT_GA.max_generations}")
    parser.add_argument("--patience", type=int,
                        help=f"stop after this many generations without improvement; default {DEFAULT_GA.patience}")
    parser.add_argument("--processes", type=int, help="evaluation processes (default: all cores; 1: serial)")
    parser.add_argument("--checkpoint-dir", type=Path, help="GA checkpoints, to resume a killed sweep")
    parser.add_argument("--concurrent-runs", type=int, choices=range(1, 9), metavar="N",
                        help=f"GA and front runs at a time on the worker pool (default {CONCURRENT_RUNS}; 1 without a "
                             "pool); the results do not depend on it")
    parser.add_argument("--no-progress", action="store_true", help="no per-generation progress bar")
    parser.add_argument("--paper-setting", action="store_true",
                        help="the paper's literal reading: pseudoinverse split (not physically consistent), only the "
                             "three printed penalties; default: realisable gaits, constrained split")
    parser.add_argument("--split", type=Split, choices=SPLITS, help="double-support split (overrides the setting's)")
    parser.add_argument("--energy-measure", type=EnergyMeasure, choices=ENERGY_MEASURES[:2],
                        default=EnergyMeasure.POSITIVE)
    parser.add_argument("--power-limit", type=float, default=RealisabilityLimits().power_limit, help="W per joint")
    parser.add_argument("--swing-mid-x-ratio", type=float, default=PRINTED_SWING_MID_X_RATIO, help="x_am / D_c")
    parser.add_argument("--low-deg", type=float, default=0.0, help="surface grid start (deg)")
    parser.add_argument("--high-deg", type=float, default=20.0, help="surface grid end (deg)")
    parser.add_argument("--step-deg", type=float, help="surface grid step (deg); default 1")
    return parser


def _beside(arguments: argparse.Namespace, work: Callable[..., object], *args: object) -> None:
    """Do ``work(*args)`` in the thread beside the pool's studies if there is one (``main``), else now."""
    if arguments.beside is None:
        work(*args)
    else:
        arguments.beside_work.append(arguments.beside.submit(work, *args))


def _finish_beside(arguments: argparse.Namespace) -> None:
    """Wait for the work handed to the thread beside the pool's studies so far; raise its first failure."""
    while arguments.beside_work:
        arguments.beside_work.pop(0).result()


def _run_study(name: str, arguments: argparse.Namespace, argv: Sequence[str]) -> None:
    start = time.perf_counter()
    STUDIES[name](arguments, argv)
    _log(f"{name}: {time.perf_counter() - start:.1f} s -> {arguments.output / FILES[name]}")


def main(argv: list[str] | None = None) -> int:
    """Run the studies named in ``argv`` in turn on one worker pool.  With a pool, the studies that
    evaluate in this process (``IN_PROCESS_STUDIES``) and the sweep's figures run in one thread beside
    the pool's studies, in order, each after the studies before it in the command: the parent's one
    core of work (the sweep's figures, the surfaces) no longer leaves the workers idle.  A sweep waits
    for that thread first, as the others read its file.  No result depends on it."""
    argv = list(sys.argv[1:] if argv is None else argv)
    arguments = build_parser().parse_args(argv)
    arguments.output.mkdir(parents=True, exist_ok=True)
    names = [name for study in arguments.study for name in (ALL_STUDIES if study == "all" else [study])]
    started = time.perf_counter()
    with open_worker_pool(arguments.processes) as pool, ThreadPoolExecutor(1, thread_name_prefix="beside") as beside:
        arguments.pool = pool  # every GA run of every study evaluates on these workers
        arguments.scores = ScoreBook(pool)  # each genome once per speed, whichever run asks
        arguments.ga_runs = {}  # the sweep's runs by pareto_study.ga_run_key, for the pareto study to reuse
        arguments.beside = None if pool is None else beside
        arguments.beside_work = []
        try:
            for name in names:
                if name == "sweep":
                    _finish_beside(arguments)
                if name in IN_PROCESS_STUDIES:
                    _beside(arguments, _run_study, name, arguments, argv)
                else:
                    _run_study(name, arguments, argv)
            _finish_beside(arguments)
        except BaseException:
            beside.shutdown(wait=False, cancel_futures=True)
            raise
    if len(names) > 1:
        _log(f"{' + '.join(names)}: {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
