"""The typed records of the reproduction studies: what their JSON files hold, record by record.

Each record has one ``to_json`` (the JSON object the study files hold: SI units, the margin
in mm, a value that could not be computed as null) and one ``from_json`` that also reads
files written before a field existed (its default then; such a field is written back only
when set, so an old file reads and writes back as it was).  These pairs are the only place
the files' keys are spelled: the studies write records, and the report, the figures and the
Pareto study read them.  ``read_study`` and ``write_study`` read and write a whole file.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol, Self, TypeVar

import numpy as np

from heeltoe_dynamics.contacts import Split
from heeltoe_optimizer.evaluation import Constraints, EvaluationSettings, GaitMetrics
from heeltoe_optimizer.genetic import GAConfig, StopReason
from heeltoe_optimizer.objectives import EnergyMeasure
from heeltoe_optimizer.optimisation import GaitOptimum
from heeltoe_optimizer.pareto import ParetoConfig, ParetoRecord, ReferencePoint
from heeltoe_patterns.pattern_store import Objective
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES
from heeltoe_ros.atomic_file import write_atomically

KMH = 1.0 / 3.6
"""One km/h in m/s."""


def json_number(value: float) -> float | None:
    """``value`` as a JSON number, or None if it is not finite."""
    value = float(value)
    return value if math.isfinite(value) else None


def json_numbers(values: Iterable[float]) -> list[float | None]:
    return [json_number(v) for v in values]


def number_or_nan(value: float | None) -> float:
    """A JSON number read back as a float: null (not computable) is NaN."""
    return math.nan if value is None else float(value)


def grid_array(values: Sequence[Sequence[float | None]]) -> np.ndarray:
    """A surface grid (``[i_fb][i_ff]``) as floats, NaN where the gait could not be planned."""
    return np.array([[number_or_nan(v) for v in row] for row in values], dtype=float)


class PlainRecord:
    """The JSON pair of a record whose fields are all JSON numbers, strings or booleans: the
    object ``dataclasses.asdict`` writes of it, its keys the field names."""

    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Self:
        return cls(**{attribute.name: data[attribute.name] for attribute in dataclasses.fields(cls)})


def parameters_record(params: GaitParameters) -> dict[str, float]:
    """Every field of ``params`` (SI units, timing as ratios)."""
    return dataclasses.asdict(params)


def parameters_from_record(record: Mapping[str, float]) -> GaitParameters:
    """Inverse of ``parameters_record``."""
    return GaitParameters(**record)


def ga_config_from_record(record: Mapping[str, Any]) -> GAConfig:
    """A GA configuration as ``dataclasses.asdict`` wrote it."""
    return GAConfig(**record)


def pareto_config_from_record(record: Mapping[str, Any]) -> ParetoConfig:
    """A front search's configuration as ``dataclasses.asdict`` wrote it (reference point nested)."""
    return ParetoConfig(**{**record, "reference": ReferencePoint(**record["reference"])})


class EnergyMarginPoint(Protocol):
    """A gait as a point of the energy-margin plane: energy J/m, margin mm (None: not plannable)."""

    @property
    def energy_per_metre(self) -> float | None: ...

    @property
    def stability_margin_mm(self) -> float | None: ...


# --- what decided the scores -----------------------------------------------------------------


@dataclass(frozen=True)
class StudySettings:
    """What, besides the gait, decided a study's scores: split, energy measure, friction,
    realisability limits (m, rad, W), x_am / D_c, sample rate (Hz), the feet's interpolation.

    ``constraints`` and ``zmp_margin`` are None in files written before they were recorded
    (those were made with the paper's penalties), the interpolations None in files written
    before they could be chosen."""

    split: Split
    energy_measure: EnergyMeasure
    friction_coefficient: float
    knee_min_angle: float
    power_limit: float
    ground_tolerance: float
    swing_mid_x_ratio: float
    sample_rate: float
    constraints: Constraints | None = None
    zmp_margin: float | None = None
    pitch_interpolation: str | None = None
    swing_interpolation: str | None = None

    @classmethod
    def of(cls, settings: EvaluationSettings) -> StudySettings:
        return cls(
            split=settings.split, energy_measure=settings.energy_measure,
            friction_coefficient=settings.friction_coefficient, knee_min_angle=settings.limits.knee_min_angle,
            power_limit=settings.limits.power_limit, ground_tolerance=settings.limits.ground_tolerance,
            swing_mid_x_ratio=settings.base.swing_mid_x_ratio, sample_rate=settings.base.sample_rate,
            constraints=settings.constraints, zmp_margin=settings.limits.zmp_margin,
            pitch_interpolation=settings.interpolation.pitch.value,
            swing_interpolation=settings.interpolation.swing.value,
        )

    @property
    def paper_setting(self) -> bool:
        """Whether the paper's penalties alone made the results (as every file without ``constraints``)."""
        return self.constraints in (None, Constraints.PAPER)

    def to_json(self) -> dict[str, Any]:
        return {
            "split": self.split,
            **({} if self.constraints is None else {"constraints": self.constraints, "zmp_margin": self.zmp_margin}),
            "energy_measure": self.energy_measure, "friction_coefficient": self.friction_coefficient,
            "knee_min_angle": self.knee_min_angle, "power_limit": self.power_limit,
            "ground_tolerance": self.ground_tolerance, "swing_mid_x_ratio": self.swing_mid_x_ratio,
            "sample_rate": self.sample_rate,
            **({} if self.pitch_interpolation is None else {"pitch_interpolation": self.pitch_interpolation,
                                                           "swing_interpolation": self.swing_interpolation}),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> StudySettings:
        return cls(
            split=Split(data["split"]), energy_measure=EnergyMeasure(data["energy_measure"]),
            friction_coefficient=data["friction_coefficient"], knee_min_angle=data["knee_min_angle"],
            power_limit=data["power_limit"], ground_tolerance=data["ground_tolerance"],
            swing_mid_x_ratio=data["swing_mid_x_ratio"], sample_rate=data["sample_rate"],
            constraints=None if data.get("constraints") is None else Constraints(data["constraints"]),
            zmp_margin=data.get("zmp_margin"), pitch_interpolation=data.get("pitch_interpolation"),
            swing_interpolation=data.get("swing_interpolation"),
        )


# --- a scored gait ---------------------------------------------------------------------------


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


# --- what every results file records --------------------------------------------------------


@dataclass(frozen=True)
class ResultsFile:
    """What every results file records besides its study's results: the command line that made
    it, whether with the quick preset, and the study's wall time (s; None until its first result)."""

    STUDY: ClassVar[str]
    """The file's ``study`` name."""
    command: str
    quick: bool
    wall_time_s: float | None = field(default=None, kw_only=True)

    def _header_json(self) -> dict[str, Any]:
        return {"study": self.STUDY, "command": self.command, "quick": self.quick}

    def _wall_time_json(self) -> dict[str, Any]:
        return {} if self.wall_time_s is None else {"wall_time_s": self.wall_time_s}

    @staticmethod
    def _header_from_json(data: Mapping[str, Any]) -> dict[str, Any]:
        """The constructor arguments of the header fields."""
        return {"command": data["command"], "quick": data["quick"], "wall_time_s": data.get("wall_time_s")}


# --- a. velocity sweep -----------------------------------------------------------------------


@dataclass(frozen=True)
class SweepRun:
    """One GA run of the velocity sweep: speed (km/h and m/s), objective, seed, the best genome,
    its fitness and decoded parameters, their metrics, and the GA's outcome; wall time s."""

    speed_kmh: float
    speed: float
    objective: Objective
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
    """None if no generation had a realisable gait, or in files written before it was recorded
    (with the metrics' realisability fields: ``metrics.constraints`` None)."""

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

    @property
    def objective_value(self) -> float | None:
        """What the GA optimised: energy (J/m) for min_energy, the margin (mm) for max_stability."""
        return self.metrics.energy_per_metre if self.objective == Objective.MIN_ENERGY else self.metrics.stability_margin_mm

    def to_json(self) -> dict[str, Any]:
        return {
            "speed_kmh": self.speed_kmh, "speed": self.speed, "objective": self.objective, "seed": self.seed,
            "best_genome": list(self.best_genome), "best_fitness": self.best_fitness,
            "parameters": parameters_record(self.parameters), "metrics": self.metrics.to_json(),
            "generations": self.generations, "stop_reason": self.stop_reason, "evaluations": self.evaluations,
            "resumed_from": self.resumed_from, "best_fitness_history": list(self.best_fitness_history),
            "wall_time_s": self.wall_time_s, "split": self.split,
            **({} if self.metrics.constraints is None and self.first_realisable_generation is None
               else {"first_realisable_generation": self.first_realisable_generation}),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SweepRun:
        return cls(
            speed_kmh=float(data["speed_kmh"]), speed=float(data["speed"]), objective=Objective(data["objective"]),
            seed=int(data["seed"]), best_genome=tuple(data["best_genome"]), best_fitness=data["best_fitness"],
            parameters=parameters_from_record(data["parameters"]), metrics=StudyMetrics.from_json(data["metrics"]),
            generations=int(data["generations"]), stop_reason=StopReason(data["stop_reason"]),
            evaluations=int(data["evaluations"]), resumed_from=data["resumed_from"],
            best_fitness_history=tuple(data["best_fitness_history"]), wall_time_s=float(data["wall_time_s"]),
            split=str(data["split"]), first_realisable_generation=data.get("first_realisable_generation"),
        )


@dataclass(frozen=True)
class SweepFile(ResultsFile):
    """``sweep.json``: one GA run per (speed km/h, objective), all with ``seed``, on ``processes`` processes."""

    STUDY: ClassVar[str] = "velocity_sweep"
    speeds_kmh: tuple[float, ...]
    objectives: tuple[Objective, ...]
    ga: GAConfig
    seed: int
    processes: int
    settings: StudySettings
    runs: tuple[SweepRun, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {**self._header_json(), "speeds_kmh": list(self.speeds_kmh), "objectives": list(self.objectives),
                "ga": dataclasses.asdict(self.ga), "seed": self.seed, "processes": self.processes,
                "settings": self.settings.to_json(), "runs": [run.to_json() for run in self.runs],
                **self._wall_time_json()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SweepFile:
        return cls(**cls._header_from_json(data), speeds_kmh=tuple(data["speeds_kmh"]),
                   objectives=tuple(Objective(o) for o in data["objectives"]), ga=ga_config_from_record(data["ga"]),
                   seed=data["seed"], processes=data["processes"], settings=StudySettings.from_json(data["settings"]),
                   runs=tuple(SweepRun.from_json(run) for run in data["runs"]))


# --- b. q_ff x q_fb surfaces -----------------------------------------------------------------


@dataclass(frozen=True)
class SurfacePoint(PlainRecord):
    """A grid point of a surface (angles rad) with its energy (J/m, the settings' measure) and margin (mm)."""

    q_ff: float
    q_fb: float
    energy_per_metre: float
    stability_margin_mm: float


def _grid_json(rows: Sequence[Sequence[Any]]) -> list[list[Any]]:
    return [list(row) for row in rows]


@dataclass(frozen=True)
class SurfaceResult:
    """A gait's energy and margin over a q_ff x q_fb grid (rad), grids indexed ``[i_fb][i_ff]``,
    None where the gait could not be planned; ``violations`` the broken constraints' kinds per
    point; the energy's argmin over feasible and over planned points (None if there is none);
    ``settings`` those that scored it."""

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
    settings: StudySettings

    def to_json(self) -> dict[str, Any]:
        return {
            "label": self.label, "speed": self.speed, "speed_kmh": self.speed_kmh,
            "base_parameters": parameters_record(self.base_parameters),
            "q_ff": list(self.q_ff), "q_fb": list(self.q_fb),
            "energy_per_metre": _grid_json(self.energy_per_metre),
            "energy_per_metre_absolute": _grid_json(self.energy_per_metre_absolute),
            "stability_margin_mm": _grid_json(self.stability_margin_mm),
            "feasible": _grid_json(self.feasible),
            "violations": [[list(kinds) for kinds in row] for row in self.violations],
            "infeasible_count": self.infeasible_count,
            "violation_counts": dict(self.violation_counts),
            "argmin_energy_feasible": None if self.argmin_energy_feasible is None else self.argmin_energy_feasible.to_json(),
            "argmin_energy_planned": None if self.argmin_energy_planned is None else self.argmin_energy_planned.to_json(),
            "settings": self.settings.to_json(),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SurfaceResult:
        def grid(rows: Sequence[Sequence[Any]]) -> tuple[tuple[Any, ...], ...]:
            return tuple(tuple(row) for row in rows)

        def point(value: Mapping[str, float] | None) -> SurfacePoint | None:
            return None if value is None else SurfacePoint.from_json(value)

        return cls(
            label=data["label"], speed=data["speed"], speed_kmh=data["speed_kmh"],
            base_parameters=parameters_from_record(data["base_parameters"]),
            q_ff=tuple(data["q_ff"]), q_fb=tuple(data["q_fb"]), energy_per_metre=grid(data["energy_per_metre"]),
            energy_per_metre_absolute=grid(data["energy_per_metre_absolute"]),
            stability_margin_mm=grid(data["stability_margin_mm"]), feasible=grid(data["feasible"]),
            violations=tuple(tuple(tuple(kinds) for kinds in row) for row in data["violations"]),
            infeasible_count=data["infeasible_count"], violation_counts=dict(data["violation_counts"]),
            argmin_energy_feasible=point(data["argmin_energy_feasible"]),
            argmin_energy_planned=point(data["argmin_energy_planned"]),
            settings=StudySettings.from_json(data["settings"]),
        )


@dataclass(frozen=True)
class SurfaceFile(ResultsFile):
    """``surface.json``: the surface around each base gait."""

    STUDY: ClassVar[str] = "surface"
    surfaces: tuple[SurfaceResult, ...]

    @property
    def settings(self) -> StudySettings | None:
        """The settings that scored the surfaces (those of the first; None without surfaces)."""
        return self.surfaces[0].settings if self.surfaces else None

    def surface(self, label: str) -> SurfaceResult | None:
        """The surface around the base gait ``label``, or None."""
        return next((s for s in self.surfaces if s.label == label), None)

    def to_json(self) -> dict[str, Any]:
        return {**self._header_json(), "surfaces": [surface.to_json() for surface in self.surfaces],
                **self._wall_time_json()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SurfaceFile:
        return cls(**cls._header_from_json(data), surfaces=tuple(SurfaceResult.from_json(s) for s in data["surfaces"]))


# --- c. x_am = D_c/2 or D_c ------------------------------------------------------------------


@dataclass(frozen=True)
class ZmpOffset(PlainRecord):
    """The ZMP's offset from the middle of the support foot's sole interval (m) over single support."""

    min: float
    mean: float
    max: float


@dataclass(frozen=True)
class SwingMidCase:
    """Table 3's gait at one speed (km/h) and x_am / D_c ratio: its metrics and, when it could be
    planned, the single-support margin (mm) and the ZMP's offset from the support foot's middle."""

    speed_kmh: float
    swing_mid_x_ratio: float
    swing_mid_x: float
    metrics: StudyMetrics
    single_support_margin_mm: float | None = None
    single_support_zmp_offset: ZmpOffset | None = None

    def to_json(self) -> dict[str, Any]:
        return {"speed_kmh": self.speed_kmh, "swing_mid_x_ratio": self.swing_mid_x_ratio,
                "swing_mid_x": self.swing_mid_x, "metrics": self.metrics.to_json(),
                **({} if self.single_support_margin_mm is None else {
                    "single_support_margin_mm": self.single_support_margin_mm,
                    "single_support_zmp_offset": (None if self.single_support_zmp_offset is None
                                                  else self.single_support_zmp_offset.to_json())})}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SwingMidCase:
        offset = data.get("single_support_zmp_offset")
        return cls(speed_kmh=data["speed_kmh"], swing_mid_x_ratio=data["swing_mid_x_ratio"],
                   swing_mid_x=data["swing_mid_x"], metrics=StudyMetrics.from_json(data["metrics"]),
                   single_support_margin_mm=data.get("single_support_margin_mm"),
                   single_support_zmp_offset=None if offset is None else ZmpOffset.from_json(offset))


@dataclass(frozen=True)
class ZmpTrace:
    """The ZMP (world x, m) and the support interval (rear, front edge, m) at each time (s) of
    one cycle, for one x_am / D_c ratio."""

    swing_mid_x_ratio: float
    time: tuple[float, ...]
    zmp: tuple[float, ...]
    support_interval: tuple[tuple[float, float], ...]

    def to_json(self) -> dict[str, Any]:
        return {"swing_mid_x_ratio": self.swing_mid_x_ratio, "time": list(self.time), "zmp": list(self.zmp),
                "support_interval": [list(edges) for edges in self.support_interval]}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> ZmpTrace:
        return cls(swing_mid_x_ratio=data["swing_mid_x_ratio"], time=tuple(data["time"]), zmp=tuple(data["zmp"]),
                   support_interval=tuple((rear, front) for rear, front in data["support_interval"]))


@dataclass(frozen=True)
class SwingMidFile(ResultsFile):
    """``swing_mid.json``: every (speed, ratio) case, the traces at the figure speed."""

    STUDY: ClassVar[str] = "swing_mid"
    ratios: tuple[float, ...]
    speeds_kmh: tuple[float, ...]
    cases: tuple[SwingMidCase, ...]
    traces: tuple[ZmpTrace, ...]
    settings: StudySettings

    def to_json(self) -> dict[str, Any]:
        return {**self._header_json(), "ratios": list(self.ratios), "speeds_kmh": list(self.speeds_kmh),
                "cases": [case.to_json() for case in self.cases], "traces": [trace.to_json() for trace in self.traces],
                "settings": self.settings.to_json(), **self._wall_time_json()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SwingMidFile:
        return cls(**cls._header_from_json(data), ratios=tuple(data["ratios"]), speeds_kmh=tuple(data["speeds_kmh"]),
                   cases=tuple(SwingMidCase.from_json(c) for c in data["cases"]),
                   traces=tuple(ZmpTrace.from_json(t) for t in data["traces"]),
                   settings=StudySettings.from_json(data["settings"]))


# --- d. split sensitivity --------------------------------------------------------------------


@dataclass(frozen=True)
class SplitRow:
    """One gait of the split study: its metrics under each split, and the relative change of each
    energy measure from the pseudoinverse to the constrained split (None where undefined)."""

    label: str
    speed_kmh: float
    parameters: GaitParameters
    metrics: Mapping[Split, StudyMetrics]
    relative_change: Mapping[EnergyMeasure, float | None]

    def to_json(self) -> dict[str, Any]:
        return {"label": self.label, "speed_kmh": self.speed_kmh, "parameters": parameters_record(self.parameters),
                "metrics": {split: m.to_json() for split, m in self.metrics.items()},
                "relative_change": dict(self.relative_change)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SplitRow:
        return cls(label=data["label"], speed_kmh=data["speed_kmh"], parameters=parameters_from_record(data["parameters"]),
                   metrics={Split(split): StudyMetrics.from_json(m) for split, m in data["metrics"].items()},
                   relative_change={EnergyMeasure(measure): change for measure, change in data["relative_change"].items()})


@dataclass(frozen=True)
class SplitFile(ResultsFile):
    """``split.json``: each gait under every split."""

    STUDY: ClassVar[str] = "split"
    splits: tuple[Split, ...]
    gaits: tuple[SplitRow, ...]
    settings: StudySettings

    def to_json(self) -> dict[str, Any]:
        return {**self._header_json(), "splits": list(self.splits), "gaits": [gait.to_json() for gait in self.gaits],
                "settings": self.settings.to_json(), **self._wall_time_json()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SplitFile:
        return cls(**cls._header_from_json(data), splits=tuple(Split(s) for s in data["splits"]),
                   gaits=tuple(SplitRow.from_json(g) for g in data["gaits"]),
                   settings=StudySettings.from_json(data["settings"]))


# --- ablation --------------------------------------------------------------------------------


@dataclass(frozen=True)
class AblationVariant:
    """The surface of one ablation variant, named, with the modelling choice it varies (None in
    files written before it was recorded)."""

    variant: str
    surface: SurfaceResult
    choice: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {"variant": self.variant, "surface": self.surface.to_json(),
                **({} if self.choice is None else {"choice": self.choice})}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> AblationVariant:
        return cls(variant=data["variant"], surface=SurfaceResult.from_json(data["surface"]), choice=data.get("choice"))


@dataclass(frozen=True)
class AblationFile(ResultsFile):
    """``ablation.json``: every variant's surface, the baseline's settings."""

    STUDY: ClassVar[str] = "ablation"
    variants: tuple[AblationVariant, ...]
    settings: StudySettings

    def to_json(self) -> dict[str, Any]:
        return {**self._header_json(), "variants": [variant.to_json() for variant in self.variants],
                **self._wall_time_json(), "settings": self.settings.to_json()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> AblationFile:
        return cls(**cls._header_from_json(data), variants=tuple(AblationVariant.from_json(v) for v in data["variants"]),
                   settings=StudySettings.from_json(data["settings"]))


# --- Pareto study ----------------------------------------------------------------------------


@dataclass(frozen=True)
class FrontMemberRecord:
    """A front member: its genome, gait parameters, energy (J/m) and margin (mm)."""

    genome: tuple[float, ...]
    parameters: GaitParameters
    energy_per_metre: float
    stability_margin_mm: float

    def to_json(self) -> dict[str, Any]:
        return {"genome": list(self.genome), "parameters": parameters_record(self.parameters),
                "energy_per_metre": self.energy_per_metre, "stability_margin_mm": self.stability_margin_mm}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> FrontMemberRecord:
        return cls(genome=tuple(data["genome"]), parameters=parameters_from_record(data["parameters"]),
                   energy_per_metre=data["energy_per_metre"], stability_margin_mm=data["stability_margin_mm"])


def generation_to_json(record: ParetoRecord) -> dict[str, Any]:
    """One generation of a front search (``pareto.ParetoRecord``; an empty front's NaN as null)."""
    return {"generation": record.generation, "hypervolume": json_number(record.hypervolume),
            "front_size": record.front_size, "feasible": record.feasible,
            "min_energy": json_number(record.min_energy), "max_margin": json_number(record.max_margin),
            "evaluations": record.evaluations}


def generation_from_json(data: Mapping[str, Any]) -> ParetoRecord:
    """Inverse of ``generation_to_json`` (null read back as NaN)."""
    return ParetoRecord(generation=data["generation"], hypervolume=number_or_nan(data["hypervolume"]),
                        front_size=data["front_size"], feasible=data["feasible"],
                        min_energy=number_or_nan(data["min_energy"]), max_margin=number_or_nan(data["max_margin"]),
                        evaluations=data["evaluations"])


@dataclass(frozen=True)
class FrontRecord:
    """One front search at a speed (km/h and m/s) and seed: its members by increasing energy, the
    hypervolume (J/m x mm) and front size per generation, and its outcome; wall time s."""

    speed_kmh: float
    speed: float
    seed: int
    members: tuple[FrontMemberRecord, ...]
    history: tuple[ParetoRecord, ...]
    hypervolume: float
    front_size: int
    generations: int
    evaluations: int
    stop_reason: StopReason
    wall_time_s: float
    evaluations_per_second: float

    def to_json(self) -> dict[str, Any]:
        return {"speed_kmh": self.speed_kmh, "speed": self.speed, "seed": self.seed,
                "members": [member.to_json() for member in self.members],
                "history": [generation_to_json(record) for record in self.history],
                "hypervolume": self.hypervolume, "front_size": self.front_size, "generations": self.generations,
                "evaluations": self.evaluations, "stop_reason": self.stop_reason, "wall_time_s": self.wall_time_s,
                "evaluations_per_second": self.evaluations_per_second}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> FrontRecord:
        return cls(speed_kmh=data["speed_kmh"], speed=data["speed"], seed=data["seed"],
                   members=tuple(FrontMemberRecord.from_json(m) for m in data["members"]),
                   history=tuple(generation_from_json(r) for r in data["history"]), hypervolume=data["hypervolume"],
                   front_size=data["front_size"], generations=data["generations"], evaluations=data["evaluations"],
                   stop_reason=StopReason(data["stop_reason"]), wall_time_s=data["wall_time_s"],
                   evaluations_per_second=data["evaluations_per_second"])


@dataclass(frozen=True)
class SingleObjectiveRecord:
    """A GA optimum as the end-point comparison keeps it: energy J/m, margin mm (None: not
    plannable), its genome and GA outcome, wall time s."""

    speed_kmh: float
    seed: int
    objective: Objective
    energy_per_metre: float | None
    stability_margin_mm: float | None
    feasible: bool
    genome: tuple[float, ...]
    evaluations: int
    generations: int
    wall_time_s: float
    evaluations_per_second: float

    @classmethod
    def of(cls, run: SweepRun) -> SingleObjectiveRecord:
        return cls(speed_kmh=run.speed_kmh, seed=run.seed, objective=run.objective,
                   energy_per_metre=run.metrics.energy_per_metre, stability_margin_mm=run.metrics.stability_margin_mm,
                   feasible=run.metrics.feasible, genome=run.best_genome, evaluations=run.evaluations,
                   generations=run.generations, wall_time_s=run.wall_time_s,
                   evaluations_per_second=run.evaluations / run.wall_time_s)

    def to_json(self) -> dict[str, Any]:
        return {"speed_kmh": self.speed_kmh, "seed": self.seed, "objective": self.objective,
                "energy_per_metre": self.energy_per_metre, "stability_margin_mm": self.stability_margin_mm,
                "feasible": self.feasible, "genome": list(self.genome), "evaluations": self.evaluations,
                "generations": self.generations, "wall_time_s": self.wall_time_s,
                "evaluations_per_second": self.evaluations_per_second}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SingleObjectiveRecord:
        return cls(speed_kmh=data["speed_kmh"], seed=data["seed"], objective=Objective(data["objective"]),
                   energy_per_metre=data["energy_per_metre"], stability_margin_mm=data["stability_margin_mm"],
                   feasible=data["feasible"], genome=tuple(data["genome"]), evaluations=data["evaluations"],
                   generations=data["generations"], wall_time_s=data["wall_time_s"],
                   evaluations_per_second=data["evaluations_per_second"])


@dataclass(frozen=True)
class EndPointComparison(PlainRecord):
    """How far the single-objective optima lie behind (positive) or beyond (negative) a front's
    ends: energies J/m, margins mm, and whether a member weakly dominates each optimum."""

    speed_kmh: float
    seed: int
    front_min_energy: float
    ga_min_energy: float
    energy_gap: float
    front_max_margin: float
    ga_max_margin: float
    margin_gap: float
    min_energy_optimum_dominated: bool
    max_stability_optimum_dominated: bool


@dataclass(frozen=True)
class Spread:
    """A figure over seeds: each seed's value (None where unknown), their mean and range (None without one)."""

    values: tuple[float | None, ...]
    mean: float | None
    range: float | None

    def to_json(self) -> dict[str, Any]:
        return {"values": list(self.values), "mean": self.mean, "range": self.range}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Spread:
        return cls(values=tuple(data["values"]), mean=data["mean"], range=data["range"])


@dataclass(frozen=True)
class SeedSpread:
    """At one speed (km/h): hypervolume (J/m x mm), least energy (J/m), largest margin (mm) and
    front size of each seed's front."""

    speed_kmh: float
    seeds: tuple[int, ...]
    hypervolume: Spread
    min_energy: Spread
    max_margin: Spread
    front_size: Spread

    def to_json(self) -> dict[str, Any]:
        return {"speed_kmh": self.speed_kmh, "seeds": list(self.seeds), "hypervolume": self.hypervolume.to_json(),
                "min_energy": self.min_energy.to_json(), "max_margin": self.max_margin.to_json(),
                "front_size": self.front_size.to_json()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SeedSpread:
        return cls(speed_kmh=data["speed_kmh"], seeds=tuple(data["seeds"]),
                   hypervolume=Spread.from_json(data["hypervolume"]), min_energy=Spread.from_json(data["min_energy"]),
                   max_margin=Spread.from_json(data["max_margin"]), front_size=Spread.from_json(data["front_size"]))


@dataclass(frozen=True)
class PaperOptimum:
    """A single-objective optimum as a plot point: speed km/h, objective, energy J/m, margin mm."""

    speed_kmh: float
    objective: Objective
    energy_per_metre: float
    stability_margin_mm: float | None

    @classmethod
    def of(cls, run: SweepRun) -> PaperOptimum | None:
        """The point of a sweep run, None if its gait could not be planned."""
        energy = run.metrics.energy_per_metre
        if energy is None or not math.isfinite(energy):
            return None
        return cls(speed_kmh=run.speed_kmh, objective=run.objective, energy_per_metre=energy,
                   stability_margin_mm=run.metrics.stability_margin_mm)

    def to_json(self) -> dict[str, Any]:
        return {"speed_kmh": self.speed_kmh, "objective": self.objective, "energy_per_metre": self.energy_per_metre,
                "stability_margin_mm": self.stability_margin_mm}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> PaperOptimum:
        return cls(speed_kmh=data["speed_kmh"], objective=Objective(data["objective"]),
                   energy_per_metre=data["energy_per_metre"], stability_margin_mm=data["stability_margin_mm"])


@dataclass(frozen=True)
class ParetoOutcome:
    """What the Pareto study found so far: fronts, single-objective optima, their end-point
    comparisons and the spread over seeds."""

    fronts: tuple[FrontRecord, ...] = ()
    single_objective: tuple[SingleObjectiveRecord, ...] = ()
    end_points: tuple[EndPointComparison, ...] = ()
    seed_spread: tuple[SeedSpread, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {"fronts": [f.to_json() for f in self.fronts],
                "single_objective": [r.to_json() for r in self.single_objective],
                "end_points": [e.to_json() for e in self.end_points],
                "seed_spread": [s.to_json() for s in self.seed_spread]}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> ParetoOutcome:
        return cls(fronts=tuple(FrontRecord.from_json(f) for f in data.get("fronts", ())),
                   single_objective=tuple(SingleObjectiveRecord.from_json(r) for r in data.get("single_objective", ())),
                   end_points=tuple(EndPointComparison.from_json(e) for e in data.get("end_points", ())),
                   seed_spread=tuple(SeedSpread.from_json(s) for s in data.get("seed_spread", ())))


@dataclass(frozen=True)
class ParetoFile(ResultsFile):
    """``pareto.json``: the study's speeds (km/h), seeds, front search settings and reference
    point, the sweep's optima it marks, and its outcome (None before the first front)."""

    STUDY: ClassVar[str] = "pareto"
    speeds_kmh: tuple[float, ...]
    seeds: tuple[int, ...]
    config: ParetoConfig
    reference: ReferencePoint
    settings: StudySettings
    paper_optima: tuple[PaperOptimum, ...]
    outcome: ParetoOutcome | None = None

    def to_json(self) -> dict[str, Any]:
        return {**self._header_json(), "speeds_kmh": list(self.speeds_kmh), "seeds": list(self.seeds),
                "config": dataclasses.asdict(self.config), "reference": dataclasses.asdict(self.reference),
                "settings": self.settings.to_json(), "paper_optima": [optimum.to_json() for optimum in self.paper_optima],
                **({} if self.outcome is None else self.outcome.to_json()), **self._wall_time_json()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> ParetoFile:
        return cls(**cls._header_from_json(data), speeds_kmh=tuple(data["speeds_kmh"]), seeds=tuple(data["seeds"]),
                   config=pareto_config_from_record(data["config"]), reference=ReferencePoint(**data["reference"]),
                   settings=StudySettings.from_json(data["settings"]),
                   paper_optima=tuple(PaperOptimum.from_json(o) for o in data["paper_optima"]),
                   outcome=ParetoOutcome.from_json(data) if "fronts" in data else None)


# --- whole files -----------------------------------------------------------------------------


StudyFile = SweepFile | SurfaceFile | SwingMidFile | SplitFile | AblationFile | ParetoFile
"""The record of one study's results file."""
File = TypeVar("File", SweepFile, SurfaceFile, SwingMidFile, SplitFile, AblationFile, ParetoFile)


def write_study(path: Path, record: StudyFile) -> None:
    """Write ``record`` as strict JSON (no NaN) atomically (heeltoe_ros.atomic_file) to ``path``."""
    write_atomically(path, json.dumps(record.to_json(), indent=1, allow_nan=False) + "\n")


def read_study(path: Path, kind: type[File]) -> File:
    """The ``kind`` record of the results file at ``path``; ValueError if it holds another study's."""
    data = json.loads(Path(path).read_text())
    if data.get("study") != kind.STUDY:
        raise ValueError(f"{path}: a {data.get('study')!r} results file, not {kind.STUDY!r}")
    return kind.from_json(data)
