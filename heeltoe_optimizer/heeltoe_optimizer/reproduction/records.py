"""The typed records the reproduction studies write: a gait's metrics, a sweep run, a split row, an x_am case.

Each record has one ``to_json`` (the JSON object the study files hold: SI units, the margin
in mm, a value that could not be computed as null) and, where a study reads it back, one
``from_json`` that also reads files written before a field existed (its default then).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from heeltoe_optimizer.evaluation import EvaluationSettings, GaitMetrics
from heeltoe_optimizer.genetic import StopReason
from heeltoe_optimizer.optimisation import GaitOptimum
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES

KMH = 1.0 / 3.6
"""One km/h in m/s."""


def json_number(value: float) -> float | None:
    """``value`` as a JSON number, or None if it is not finite."""
    value = float(value)
    return value if math.isfinite(value) else None


def json_numbers(values: Iterable[float]) -> list[float | None]:
    return [json_number(v) for v in values]


def parameters_record(params: GaitParameters) -> dict[str, float]:
    """Every field of ``params`` (SI units, timing as ratios)."""
    return dataclasses.asdict(params)


def parameters_from_record(record: Mapping[str, float]) -> GaitParameters:
    """Inverse of ``parameters_record``."""
    return GaitParameters(**record)


@dataclass(frozen=True)
class StudyMetrics:
    """A scored gait as the study files keep it: energies J/m, margin mm, peaks N m and W per
    joint name, None where the gait could not be planned; ``violations`` the broken constraints'
    kinds, ``checks`` the realisability checks (``CheckResult.to_dict``)."""

    energy_per_metre: float | None
    energy_per_metre_absolute: float | None
    net_work_per_metre: float | None
    stability_margin_mm: float | None
    peak_torque: Mapping[str, float | None]
    peak_power: Mapping[str, float | None]
    feasible: bool
    violations: tuple[str, ...]
    reasons: tuple[str, ...]
    double_support_split: str
    constraints: str | None = None
    """None in files written before it was recorded (as are ``realisable`` False and no checks)."""
    realisable: bool = False
    checks: tuple[Mapping[str, Any], ...] = ()

    @classmethod
    def of(cls, metrics: GaitMetrics) -> StudyMetrics:
        return cls(
            energy_per_metre=json_number(metrics.energy_per_metre),
            energy_per_metre_absolute=json_number(metrics.energy_per_metre_absolute),
            net_work_per_metre=json_number(metrics.net_work_per_metre),
            stability_margin_mm=json_number(metrics.stability_margin_mm),
            peak_torque=dict(zip(JOINT_NAMES, json_numbers(metrics.peak_torque))),
            peak_power=dict(zip(JOINT_NAMES, json_numbers(metrics.peak_power))),
            feasible=metrics.feasible,
            violations=tuple(str(v.kind) for v in metrics.violations),
            reasons=tuple(metrics.reasons),
            double_support_split=metrics.double_support_split,
            constraints=metrics.constraints,
            realisable=metrics.realisable,
            checks=() if metrics.realisability is None else tuple(metrics.realisability.to_dicts()),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "energy_per_metre": self.energy_per_metre,
            "energy_per_metre_absolute": self.energy_per_metre_absolute,
            "net_work_per_metre": self.net_work_per_metre,
            "stability_margin_mm": self.stability_margin_mm,
            "peak_torque": dict(self.peak_torque),
            "peak_power": dict(self.peak_power),
            "feasible": self.feasible,
            "violations": list(self.violations),
            "reasons": list(self.reasons),
            "double_support_split": self.double_support_split,
            **({} if self.constraints is None else {"constraints": self.constraints,
                                                    "realisable": self.realisable,
                                                    "checks": [dict(check) for check in self.checks]}),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> StudyMetrics:
        return cls(
            energy_per_metre=data["energy_per_metre"],
            energy_per_metre_absolute=data["energy_per_metre_absolute"],
            net_work_per_metre=data["net_work_per_metre"],
            stability_margin_mm=data["stability_margin_mm"],
            peak_torque=dict(data["peak_torque"]),
            peak_power=dict(data["peak_power"]),
            feasible=bool(data["feasible"]),
            violations=tuple(data["violations"]),
            reasons=tuple(data["reasons"]),
            double_support_split=str(data["double_support_split"]),
            constraints=data.get("constraints"),
            realisable=bool(data.get("realisable", False)),
            checks=tuple(dict(check) for check in data.get("checks", ())),
        )


@dataclass(frozen=True)
class SweepRun:
    """One GA run of the velocity sweep: speed (km/h and m/s), objective, seed, the best genome,
    its fitness and decoded parameters, their metrics, and the GA's outcome; wall time s."""

    speed_kmh: float
    speed: float
    objective: str
    seed: int
    best_genome: tuple[float, ...]
    best_fitness: float
    parameters: GaitParameters
    metrics: StudyMetrics
    generations: int
    stop_reason: StopReason
    evaluations: int
    resumed_from: int | None
    best_fitness_history: tuple[float, ...]
    wall_time_s: float
    split: str
    first_realisable_generation: int | None = None
    """None in files written before it was recorded."""

    @classmethod
    def of(cls, speed_kmh: float, settings: EvaluationSettings, seed: int, optimum: GaitOptimum,
           wall_time_s: float) -> SweepRun:
        """The record of ``optimise_gait``'s ``optimum`` at ``speed_kmh`` under ``settings``."""
        result = optimum.result
        return cls(
            speed_kmh=speed_kmh, speed=speed_kmh * KMH, objective=settings.objective, seed=seed,
            best_genome=tuple(result.best_individual), best_fitness=result.best_fitness,
            parameters=optimum.parameters, metrics=StudyMetrics.of(optimum.metrics),
            generations=result.generations, stop_reason=result.stop_reason, evaluations=result.evaluations,
            resumed_from=result.resumed_from, best_fitness_history=tuple(r.best_fitness for r in result.history),
            wall_time_s=wall_time_s, split=settings.split,
            first_realisable_generation=optimum.first_realisable_generation)

    def to_json(self) -> dict[str, Any]:
        return {
            "speed_kmh": self.speed_kmh, "speed": self.speed, "objective": self.objective, "seed": self.seed,
            "best_genome": list(self.best_genome), "best_fitness": self.best_fitness,
            "parameters": parameters_record(self.parameters), "metrics": self.metrics.to_json(),
            "generations": self.generations, "stop_reason": self.stop_reason, "evaluations": self.evaluations,
            "resumed_from": self.resumed_from, "best_fitness_history": list(self.best_fitness_history),
            "wall_time_s": self.wall_time_s, "split": self.split,
            **({} if self.first_realisable_generation is None
               else {"first_realisable_generation": self.first_realisable_generation}),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SweepRun:
        return cls(
            speed_kmh=float(data["speed_kmh"]), speed=float(data["speed"]), objective=str(data["objective"]),
            seed=int(data["seed"]), best_genome=tuple(data["best_genome"]), best_fitness=data["best_fitness"],
            parameters=parameters_from_record(data["parameters"]), metrics=StudyMetrics.from_json(data["metrics"]),
            generations=int(data["generations"]), stop_reason=StopReason(data["stop_reason"]),
            evaluations=int(data["evaluations"]), resumed_from=data["resumed_from"],
            best_fitness_history=tuple(data["best_fitness_history"]), wall_time_s=float(data["wall_time_s"]),
            split=str(data["split"]), first_realisable_generation=data.get("first_realisable_generation"),
        )


def sweep_runs(sweep: Mapping[str, Any]) -> list[SweepRun]:
    """The runs of a sweep file's payload."""
    return [SweepRun.from_json(run) for run in sweep.get("runs", [])]


@dataclass(frozen=True)
class SplitRow:
    """One gait of the split study: its metrics under each split, and the relative change of each
    energy measure from the pseudoinverse to the constrained split (None where undefined)."""

    label: str
    speed_kmh: float
    parameters: GaitParameters
    metrics: Mapping[str, StudyMetrics]
    relative_change: Mapping[str, float | None]

    def to_json(self) -> dict[str, Any]:
        return {"label": self.label, "speed_kmh": self.speed_kmh, "parameters": parameters_record(self.parameters),
                "metrics": {split: m.to_json() for split, m in self.metrics.items()},
                "relative_change": dict(self.relative_change)}


@dataclass(frozen=True)
class SwingMidCase:
    """Table 3's gait at one speed (km/h) and x_am / D_c ratio: its metrics and, when it could be
    planned, the single-support margin (mm) and the ZMP's offset from the support foot's middle
    (m; min, mean, max)."""

    speed_kmh: float
    swing_mid_x_ratio: float
    swing_mid_x: float
    metrics: StudyMetrics
    single_support_margin_mm: float | None = None
    single_support_zmp_offset: Mapping[str, float] | None = None

    def to_json(self) -> dict[str, Any]:
        return {"speed_kmh": self.speed_kmh, "swing_mid_x_ratio": self.swing_mid_x_ratio,
                "swing_mid_x": self.swing_mid_x, "metrics": self.metrics.to_json(),
                **({} if self.single_support_margin_mm is None else {
                    "single_support_margin_mm": self.single_support_margin_mm,
                    "single_support_zmp_offset": dict(self.single_support_zmp_offset or {})})}


@dataclass(frozen=True)
class SurfacePoint:
    """A grid point of a surface (angles rad) with its energy (J/m, the settings' measure) and margin (mm)."""

    q_ff: float
    q_fb: float
    energy_per_metre: float
    stability_margin_mm: float

    def to_json(self) -> dict[str, float]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SurfaceResult:
    """A gait's energy and margin over a q_ff x q_fb grid (rad), grids indexed ``[i_fb][i_ff]``,
    None where the gait could not be planned; ``violations`` the broken constraints' kinds per
    point; the energy's argmin over feasible and over planned points (None if there is none);
    ``settings`` the ``studies.settings_record`` of the settings that scored it."""

    label: str
    speed: float
    speed_kmh: float
    base_parameters: GaitParameters
    q_ff: tuple[float, ...]
    q_fb: tuple[float, ...]
    energy_per_metre: tuple[tuple[float | None, ...], ...]
    energy_per_metre_absolute: tuple[tuple[float | None, ...], ...]
    stability_margin_mm: tuple[tuple[float | None, ...], ...]
    feasible: tuple[tuple[bool, ...], ...]
    violations: tuple[tuple[tuple[str, ...], ...], ...]
    infeasible_count: int
    violation_counts: Mapping[str, int]
    argmin_energy_feasible: SurfacePoint | None
    argmin_energy_planned: SurfacePoint | None
    settings: Mapping[str, Any]

    def to_json(self) -> dict[str, Any]:
        def grid(rows: Sequence[Sequence[Any]]) -> list[list[Any]]:
            return [list(row) for row in rows]

        return {
            "label": self.label, "speed": self.speed, "speed_kmh": self.speed_kmh,
            "base_parameters": parameters_record(self.base_parameters),
            "q_ff": list(self.q_ff), "q_fb": list(self.q_fb),
            "energy_per_metre": grid(self.energy_per_metre),
            "energy_per_metre_absolute": grid(self.energy_per_metre_absolute),
            "stability_margin_mm": grid(self.stability_margin_mm),
            "feasible": grid(self.feasible),
            "violations": [[list(kinds) for kinds in row] for row in self.violations],
            "infeasible_count": self.infeasible_count,
            "violation_counts": dict(self.violation_counts),
            "argmin_energy_feasible": None if self.argmin_energy_feasible is None else self.argmin_energy_feasible.to_json(),
            "argmin_energy_planned": None if self.argmin_energy_planned is None else self.argmin_energy_planned.to_json(),
            "settings": dict(self.settings),
        }
