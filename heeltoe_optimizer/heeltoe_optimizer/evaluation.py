"""Score one gait: plan it, compute its dynamics, measure the objectives, check it.

Two constraint settings (``EvaluationSettings.constraints``, a ``Constraints``):

- ``REALISABLE`` (the default, for patterns meant for a robot): every check of
  ``heeltoe_optimizer.realisability`` is a constraint, and the fitness is
  feasibility-first (``realisability.constrained_fitness``);
- ``PAPER``: the paper's literal reading, only the three printed penalties (knee
  singularity, foot below ground, power limit) added to the objective
  (``penalties.penalty``).  Use it with the pseudoinverse split to reproduce the paper;
  its optima are still checked for realisability, and reported as they are.

``evaluate_gait`` never raises for a gait the planner refuses: the refusal becomes a
violation with its reason.  ``GaitFitness`` is the GA's per-genome fitness: a
top-level class holding only frozen, picklable settings, so it crosses process
boundaries (pool, Dask) and always gives the same value for the same genome.

The stability margin uses the kinematic ZMP (Eq. 15), which does not depend on how
the double-support wrench is split; Eq. 16's ZMP equals it for a consistent model.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from heeltoe_dynamics.compiled_planning import plan_cycle
from heeltoe_dynamics.contacts import Split
from heeltoe_dynamics.dynamics import DynamicsResult, compute_dynamics
from heeltoe_optimizer import compiled_checks
from heeltoe_optimizer.objectives import ENERGY_MEASURES, EnergyMeasure, energies_per_metre_of_sums
from heeltoe_optimizer.penalties import PAPER_PENALTY_KINDS, Violation, penalty, planning_violation
from heeltoe_optimizer.realisability import (
    RealisabilityLimits,
    RealisabilityReport,
    check_motion,
    constrained_fitness,
)
from heeltoe_optimizer.search_space import TABLE3_GENOME, decode
from heeltoe_patterns.pattern_store import Objective
from heeltoe_planner.errors import GaitPlanningError
from heeltoe_planner.foot_trajectory import FootInterpolation
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, RobotModel, load_robot_model
from heeltoe_ros.choices import Choice, parse_choice


class Constraints(Choice):
    """Which constraints a gait's fitness counts (the ``constraints`` parameter's strings); see the module docstring."""

    REALISABLE = "realisable"
    """Every realisability check, feasibility-first ranking."""
    PAPER = "paper"
    """Only the paper's three printed penalties, added to the objective."""


CONSTRAINT_SETTINGS: tuple[Constraints, ...] = tuple(Constraints)
"""Every constraint setting, in its order of definition."""


@dataclass(frozen=True)
class EvaluationSettings:
    """Everything besides the genome and speed that decides a gait's score."""

    objective: Objective = Objective.MIN_ENERGY
    energy_measure: EnergyMeasure = EnergyMeasure.POSITIVE
    """Energy measure the min_energy objective uses (see ``objectives``)."""
    split: Split = Split.CONSTRAINED
    """Double-support wrench split of the dynamics: CONSTRAINED (physical forces, least
    torque) or PSEUDOINVERSE (Eq. 14, the paper's; NOT physically consistent: its forces
    may pull or put a flat foot's CoP outside the foot)."""
    friction_coefficient: float = 0.6
    """Coulomb friction bound of the constrained split and of the contact-force check."""
    constraints: Constraints = Constraints.REALISABLE
    """REALISABLE (every realisability check, feasibility-first) or PAPER (the three
    printed penalties); see the module docstring."""
    limits: RealisabilityLimits = field(default_factory=RealisabilityLimits)
    base: GaitParameters = field(default_factory=GaitParameters)
    """Supplies every gait field the genome does not set (timing ratios, swing height, sample rate)."""
    urdf_path: str | None = None
    """Robot model file; None is the shipped model."""
    interpolation: FootInterpolation = field(default_factory=FootInterpolation)
    """The feet's curves between the paper's knots (default: the planner's original)."""

    def __post_init__(self) -> None:
        # Plain strings (a goal's, a parameter's) become members, so equal settings have one repr.
        object.__setattr__(self, "objective", parse_choice(Objective, self.objective, "objective"))
        object.__setattr__(self, "split", parse_choice(Split, self.split, "split"))
        object.__setattr__(self, "energy_measure", parse_choice(EnergyMeasure, self.energy_measure, "energy_measure"))
        object.__setattr__(self, "constraints", parse_choice(Constraints, self.constraints, "constraints"))


@dataclass(frozen=True, eq=False)
class GaitMetrics:
    """A gait's scores (fields mirror heeltoe_msgs/GaitMetrics, the margin in mm here).

    Energies in J/m, NaN (and peaks NaN) when the gait could not be planned.
    """

    energy_per_metre: float
    """Positive actuator work per metre (Eq. 17, the default measure), J/m."""
    energy_per_metre_absolute: float
    """|tau * qd| per metre, J/m."""
    net_work_per_metre: float
    """Signed work per metre, J/m: about 0 over a periodic gait (a check)."""
    stability_margin_mm: float
    """Eq. 18: smallest distance of the ZMP inside the support interval, mm."""
    peak_torque: np.ndarray
    """max |tau| per joint (JOINT_NAMES order), N m, shape (6,)."""
    peak_power: np.ndarray
    """max |tau * qd| per joint, W, shape (6,)."""
    violations: tuple[Violation, ...]
    """The broken constraints of the setting's ``constraints`` (what the fitness counts)."""
    double_support_split: Split
    realisability: RealisabilityReport | None
    """Every realisability check (None for a gait the planner refused)."""
    constraints: Constraints = Constraints.REALISABLE

    @property
    def feasible(self) -> bool:
        """No constraint of the setting is broken (under "paper": the printed penalties only)."""
        return not self.violations

    @property
    def realisable(self) -> bool:
        """The robot can execute it: every realisability check ran and passed."""
        return self.realisability is not None and self.realisability.realisable

    @property
    def reasons(self) -> list[str]:
        return [v.reason for v in self.violations]

    def energy(self, measure: EnergyMeasure) -> float:
        """Energy per metre by measure name (J/m)."""
        return {
            EnergyMeasure.POSITIVE: self.energy_per_metre,
            EnergyMeasure.ABSOLUTE: self.energy_per_metre_absolute,
            EnergyMeasure.SIGNED: self.net_work_per_metre,
        }[measure]

    def fitness(self, objective: Objective, energy_measure: EnergyMeasure = EnergyMeasure.POSITIVE) -> float:
        """What the GA minimises: the objective (J/m, or -margin in mm) plus the penalties."""
        value = self.energy(energy_measure) if objective == Objective.MIN_ENERGY else -self.stability_margin_mm
        value = value if math.isfinite(value) else 0.0
        if self.constraints == Constraints.PAPER:
            return value + penalty(self.violations)
        return constrained_fitness(value, self.violations)


def unplanned_metrics(violation: Violation, settings: EvaluationSettings) -> GaitMetrics:
    """The metrics of a gait the planner refused: NaN scores and that one violation."""
    missing = np.full(len(JOINT_NAMES), np.nan)
    return GaitMetrics(math.nan, math.nan, math.nan, math.nan, missing, missing.copy(), (violation,), settings.split,
                       None, settings.constraints)


def score_motion(
    params: GaitParameters,
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    zmp: np.ndarray,
    support_interval: np.ndarray,
    contact_feasible: np.ndarray | None,
    contact_reasons: Sequence[str] | np.ndarray,
    settings: EvaluationSettings,
    foot_point_height: np.ndarray | None = None,
) -> GaitMetrics:
    """Objectives and realisability of a planned cycle and its dynamics, from plain arrays.

    ``q, qd`` (N, 9) the uniformly sampled cycle of ``params``; ``tau`` (N, 6) N m;
    ``zmp`` (N,) and ``support_interval`` (N, 2) world x in m; ``contact_feasible`` (N,)
    and ``contact_reasons``: whether a physical contact force distribution exists, i.e. the
    CONSTRAINED split's verdict whatever split gave ``tau`` (None: not checked, which the
    "paper" constraints do not need).  ``foot_point_height`` (N, 2, 3), the dynamics' foot
    point heights at ``q`` (``DynamicsResult.foot_point_height``), saves the check's forward
    kinematics.  In-process evaluation and the ROS service loop both score through here, so
    they give the same fitness.
    """
    qd, tau = np.ascontiguousarray(qd, dtype=float), np.ascontiguousarray(tau, dtype=float)
    zmp, support_interval = np.ascontiguousarray(zmp, dtype=float), np.ascontiguousarray(support_interval, dtype=float)
    samples, joints = tau.shape
    if qd.shape[0] != samples or qd.shape[1] < joints or zmp.shape != (samples,) or support_interval.shape != (
            samples, 2):
        raise ValueError(f"inconsistent shapes: qd {qd.shape}, tau {tau.shape}, zmp {zmp.shape}, "
                         f"support_interval {support_interval.shape}")
    period, distance = params.cycle_period, 2.0 * params.step_length
    sample_period = period / samples
    power, power_sums = np.empty((samples, joints)), np.empty(len(ENERGY_MEASURES))
    peak_torque, peak_power = np.empty(joints), np.empty(joints)
    smallest_margin = compiled_checks.objective_pass(tau, qd, zmp, support_interval, power, power_sums, peak_torque,
                                                     peak_power)
    energies = energies_per_metre_of_sums(power_sums.tolist(), samples, period, distance)
    positive, absolute, signed = (energies[measure] for measure in
                                  (EnergyMeasure.POSITIVE, EnergyMeasure.ABSOLUTE, EnergyMeasure.SIGNED))
    time = np.arange(samples, dtype=float) * sample_period  # k * sample_period exactly as an int arange gives it
    report = check_motion(model, time, q, qd, tau, zmp, support_interval, contact_feasible, contact_reasons,
                          settings.limits, foot_point_height)
    violations = report.violations
    if settings.constraints == Constraints.PAPER:
        violations = tuple(v for v in violations if v.kind in PAPER_PENALTY_KINDS)
    return GaitMetrics(
        energy_per_metre=positive,
        energy_per_metre_absolute=absolute,
        net_work_per_metre=signed,
        stability_margin_mm=1000.0 * smallest_margin,
        peak_torque=peak_torque,
        peak_power=peak_power,
        violations=violations,
        double_support_split=settings.split,
        realisability=report,
        constraints=settings.constraints,
    )


def needs_physical_contact_check(settings: EvaluationSettings) -> bool:
    """Whether scoring needs the constrained split's contact verdict besides the split's own
    dynamics: the fitness of "realisable" constraints does, "paper" constraints do not."""
    return settings.constraints == Constraints.REALISABLE


def evaluate_gait(params: GaitParameters, model: RobotModel, settings: EvaluationSettings,
                  check_contacts: bool = True) -> GaitMetrics:
    """Plan ``params`` on ``model``, compute its dynamics and score it.

    ``check_contacts`` False skips the physical contact check when the split is the
    pseudoinverse (a second, constrained solve); the report is then never realisable.
    """
    return _evaluate(params, model, settings, check_contacts, reaction_zmp=False)[0]


def evaluate_with_dynamics(params: GaitParameters, model: RobotModel, settings: EvaluationSettings,
                           check_contacts: bool = True) -> tuple[GaitMetrics, DynamicsResult | None]:
    """``evaluate_gait`` and the dynamics it scored (None for a gait the planner refused)."""
    return _evaluate(params, model, settings, check_contacts, reaction_zmp=True)


def _evaluate(params: GaitParameters, model: RobotModel, settings: EvaluationSettings, check_contacts: bool,
              reaction_zmp: bool) -> tuple[GaitMetrics, DynamicsResult | None]:
    """``evaluate_with_dynamics``; ``reaction_zmp`` False leaves the dynamics' reaction ZMP,
    which scoring does not read, uncomputed (NaN)."""
    try:
        cycle = plan_cycle(params, model, interpolation=settings.interpolation)
    except GaitPlanningError as error:
        return unplanned_metrics(planning_violation(error), settings), None
    # On alike legs the second step is the first's mirrored (gait.with_mirrored_step): so are its dynamics.
    dynamics = compute_dynamics(cycle, split=settings.split, friction_coefficient=settings.friction_coefficient,
                                with_reaction_zmp=reaction_zmp, mirror_steps=True)
    physical: DynamicsResult | None = dynamics if settings.split == Split.CONSTRAINED else None
    if physical is None and check_contacts:
        physical = compute_dynamics(cycle, split=Split.CONSTRAINED, friction_coefficient=settings.friction_coefficient,
                                    with_reaction_zmp=False, mirror_steps=True)
    metrics = score_motion(params, model, cycle.q, cycle.qd, dynamics.tau, dynamics.zmp_kinematic,
                           dynamics.support_interval, None if physical is None else physical.feasible,
                           () if physical is None else physical.reason, settings, dynamics.foot_point_height)
    return metrics, dynamics


@functools.lru_cache(maxsize=4)
def cached_model(urdf_path: str | None) -> RobotModel:
    """The robot model of ``urdf_path`` (None: shipped), loaded once per process."""
    return load_robot_model(urdf_path)


def evaluate_genome(genome: Sequence[float], speed: float, settings: EvaluationSettings) -> GaitMetrics:
    """Score the gait a genome (``search_space``) stands for at ``speed`` (m/s)."""
    model = cached_model(settings.urdf_path)
    return evaluate_gait(decode(genome, speed, model, settings.base), model, settings,
                         needs_physical_contact_check(settings))


@dataclass(frozen=True)
class GaitFitness:
    """The GA's fitness of a genome at ``speed`` (m/s): picklable, pure, deterministic."""

    speed: float
    settings: EvaluationSettings

    def __call__(self, genome: Sequence[float]) -> float:
        metrics = evaluate_genome(genome, self.speed, self.settings)
        return metrics.fitness(self.settings.objective, self.settings.energy_measure)

    def warm_up(self) -> None:
        """Load the robot model and the compiled kernels (a pool worker calls it once at start)."""
        evaluate_genome(TABLE3_GENOME, self.speed, self.settings)
