"""Turn a GA optimum into the WalkingPattern the pattern store keeps.

The full sampled pattern (joints, base, torques, ground reactions, ZMP, support
interval, foot phases) is planned and computed again here from the optimum's
parameters, with the same code and settings that scored it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING

import numpy as np

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer.evaluation import EvaluationSettings, GaitMetrics, evaluate_gait
from heeltoe_optimizer.genetic import GAConfig, GAResult
from heeltoe_optimizer.search_space import decode
from heeltoe_patterns.pattern_store import PatternMetrics, Provenance, WalkingPattern
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, RobotModel
from heeltoe_ros.choices import Choice

if TYPE_CHECKING:  # pareto stores its fronts through this module
    from heeltoe_optimizer.pareto import ParetoConfig


class PhysicsCheck(Choice):
    """Which stored patterns get the MuJoCo check of their complete walk first (the optimiser's ``physics_check``;
    heeltoe_optimizer.walk_check is the check)."""

    ALL = "all"
    """Every stored pattern: optima and front members."""
    OPTIMA = "optima"
    """Single-objective optima only; front members are stored unverified."""
    NONE = "none"


def package_version() -> str:
    """Version of the installed heeltoe_optimizer package ('unknown' from a source tree)."""
    try:
        return version("heeltoe_optimizer")
    except PackageNotFoundError:
        return "unknown"


def pattern_metrics(metrics: GaitMetrics) -> PatternMetrics:
    """The record of a scored gait past the optimiser (J/m, mm, N m and W per joint): what the
    store keeps and ``heeltoe_patterns.ros.metrics_message`` sends; the one conversion of
    GaitMetrics to it."""
    return PatternMetrics(
        energy_per_metre=float(metrics.energy_per_metre),
        stability_margin_mm=float(metrics.stability_margin_mm),
        peak_torque=dict(zip(JOINT_NAMES, map(float, metrics.peak_torque))),
        peak_power=dict(zip(JOINT_NAMES, map(float, metrics.peak_power))),
        feasible=metrics.feasible,
        reasons=tuple(metrics.reasons),
        realisable=metrics.realisable,
        checks=() if metrics.realisability is None else tuple(metrics.realisability.to_dicts()),
        energy_per_metre_absolute=float(metrics.energy_per_metre_absolute),
        net_work_per_metre=float(metrics.net_work_per_metre),
        constraints=str(metrics.constraints),
    )


def walking_pattern(params: GaitParameters, metrics: GaitMetrics, model: RobotModel,
                    settings: EvaluationSettings, config: GAConfig | ParetoConfig, seed: int) -> WalkingPattern:
    """The storable pattern of an optimum: its samples, metrics and provenance.

    Raises GaitPlanningError if ``params`` cannot be planned (an infeasible optimum
    is still stored with its reasons; an unplannable one is not).
    """
    cycle = plan_cycle(params, model)
    dynamics = compute_dynamics(cycle, split=settings.split, friction_coefficient=settings.friction_coefficient)
    arrays = {
        "time": cycle.time, "q": cycle.q, "qd": cycle.qd, "qdd": cycle.qdd,
        "tau": dynamics.tau, "wrench": dynamics.wrench,
        "zmp_kinematic": dynamics.zmp_kinematic, "zmp_reaction": dynamics.zmp_reaction,
        "support_interval": dynamics.support_interval, "phase": cycle.phase.astype(np.int8),
    }
    return WalkingPattern(
        model_fingerprint=model.fingerprint,
        objective=settings.objective,
        speed=params.speed,
        parameters=asdict(params),
        metrics=pattern_metrics(metrics),
        arrays=arrays,
        joint_names=JOINT_NAMES,
        provenance=Provenance(package_version=package_version(), seed=seed, ga_settings=asdict(config),
                              double_support_split=settings.split),
    )


def runner_up_patterns(result: GAResult, speed: float, model: RobotModel, settings: EvaluationSettings,
                       config: GAConfig, seed: int) -> Iterator[WalkingPattern]:
    """The storable patterns of ``result``'s hall of fame after its best, best first, the
    realisable ones only (at ``speed``, m/s, under ``settings``), each planned and scored when
    it is asked for: what the optimiser stores in place of an optimum whose complete walk
    fails its physics check (``walk_check.first_passing``)."""
    for genome, _ in result.hall_of_fame[1:]:
        params = decode(genome, speed, model, settings.base)
        metrics = evaluate_gait(params, model, settings)
        if metrics.realisable:
            yield walking_pattern(params, metrics, model, settings, config, seed)
