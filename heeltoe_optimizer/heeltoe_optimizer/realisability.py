"""Realisable: the one definition of a motion the robot can execute, on plain sampled arrays.

A sampled motion (a gait cycle, or any segment such as a walk's start or stop) is
realisable when at EVERY sample:

- ``zmp_margin``: the kinematic ZMP (Eq. 15) lies inside the support interval with at
  least ``RealisabilityLimits.zmp_margin`` to spare;
- ``contact_forces``: a contact force distribution exists with Fz >= 0, |Fx| <= mu Fz
  and each flat foot's centre of pressure under that foot.  This is the constrained
  split's verdict (heeltoe_dynamics.contacts): it is asked even when the torques come
  from the paper's pseudoinverse split (Eq. 14), whose own forces may pull;
- ``joint_position``, ``joint_velocity``, ``joint_effort``: every joint within the URDF's
  position limits, and within its velocity and effort limits where the URDF gives them;
- ``knee_singularity``: both knees bent at least ``knee_min_angle`` (the paper's 5 deg);
- ``foot_below_ground``: no sole, toe or heel point below the ground;
- ``power_limit``: no joint's |tau * qd| above ``power_limit``.

Every check reports its headroom (the smallest slack over the motion, in its unit;
negative by the amount it is broken) and, when it fails, the FIRST time it fails (s
from the first sample).  ``check_motion`` runs them all; ``RealisabilityReport`` holds
the results, converts them to the ``Violation`` records the optimiser ranks by, and to
the plain dictionaries the pattern store keeps.

Default ZMP margin, ``DEFAULT_ZMP_MARGIN`` = 10 mm, an ASSUMPTION: about 4 % of SURENA
III's 262 mm sole (99 mm toe, 163 mm heel from the ankle), left for what the planned
ZMP does not know: a stabiliser's tracking error and the assumed centres of mass.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from heeltoe_dynamics.model_cache import per_model
from heeltoe_dynamics.parameters import CONTACT_POINTS
from heeltoe_optimizer import compiled_checks
from heeltoe_optimizer.penalties import (
    DEFAULT_GROUND_TOLERANCE,
    DEFAULT_KNEE_MIN_ANGLE,
    DEFAULT_POWER_LIMIT,
    PLANNING_KINDS,
    Violation,
    ViolationKind,
)
from heeltoe_planner.kinematics import forward_kinematics
from heeltoe_planner.robot_model import JOINT_NAMES, SIDES, RobotModel

DEFAULT_ZMP_MARGIN = 0.010
"""Smallest distance (m) the ZMP must keep inside the support interval (see module docstring)."""

INFEASIBLE_OFFSET = 1.0e6
"""Constrained fitness of an unrealisable planned gait: this plus its scaled total violation."""
UNPLANNED_OFFSET = 1.0e7
"""Constrained fitness of a gait the planner refuses: this plus its scaled violation."""
VIOLATION_WEIGHT = 1.0e4
"""Fitness units per unit of normalised violation."""
REALISABLE_FITNESS_BOUND = INFEASIBLE_OFFSET
"""Under the constrained fitness, exactly the realisable gaits score below this (objective
values, J/m or -mm, stay far below 1e6)."""

NORMALISING_SCALE = {"m": 0.01, "rad": 0.1, "rad/s": 1.0, "N m": 10.0, "W": 100.0, "fraction": 0.1, "count": 1.0}
"""One unit of normalised violation per unit: 1 cm, 0.1 rad, 1 rad/s, 10 N m, 100 W, 10 % of
the samples, one planning failure."""

_NO_SUPPORT_DISTANCE = 1.0
"""A sample without any support (NaN interval) counts as a ZMP this far (m) outside."""
_KNEE_COLUMNS = tuple(JOINT_NAMES.index(f"{side}_knee_pitch") for side in SIDES)
_FOOT_POINTS = ("sole", "toe", "heel")
_FOOT_POINT_NAMES = [f"{side} {name}" for side in SIDES for name in _FOOT_POINTS]
_SOLE_TOE_HEEL_INDICES = np.array([CONTACT_POINTS.index(name) for name in _FOOT_POINTS], dtype=np.int64)
"""Where each of _FOOT_POINTS is in heeltoe_dynamics' CONTACT_POINTS order."""
_FOOT_POINT_INDICES = np.arange(len(_FOOT_POINTS), dtype=np.int64)
"""Each of _FOOT_POINTS in its own order (the forward kinematics' heights)."""
_KNEE_INDICES = np.array(_KNEE_COLUMNS, dtype=np.int64)
_NO_CONTACT_CHECK = np.zeros(0, dtype=bool)
"""``check_pass``'s contact input when the contact check does not run (writeable, like the
feasibility arrays, so that both have one compiled signature)."""
for _array in (_SOLE_TOE_HEEL_INDICES, _FOOT_POINT_INDICES, _KNEE_INDICES):
    _array.flags.writeable = False


@dataclass(frozen=True)
class RealisabilityLimits:
    """The thresholds of realisability besides the URDF's joint limits (SI units)."""

    zmp_margin: float = DEFAULT_ZMP_MARGIN
    """m, see ``DEFAULT_ZMP_MARGIN``"""
    knee_min_angle: float = DEFAULT_KNEE_MIN_ANGLE
    """rad (the paper's 5 deg)"""
    power_limit: float = DEFAULT_POWER_LIMIT
    """W per joint (assumed, see heeltoe_optimizer.penalties)"""
    ground_tolerance: float = DEFAULT_GROUND_TOLERANCE
    """m"""


@dataclass(frozen=True)
class CheckResult:
    """One realisability check over a motion.

    ``headroom``: the smallest slack over all samples in ``unit`` (>= 0 when passed; when
    failed, minus the amount by which the worst sample breaks it); ``first_time`` the time
    (s) of the first failing sample, None when passed.
    """

    kind: ViolationKind
    passed: bool
    headroom: float
    unit: str
    first_time: float | None
    detail: str

    def violation(self) -> Violation | None:
        """The failure as a Violation (None when passed)."""
        if self.passed:
            return None
        return Violation(self.kind, -self.headroom, self.unit, self.detail, self.first_time)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": str(self.kind), "passed": self.passed, "headroom": float(self.headroom), "unit": self.unit,
                "first_time": self.first_time, "detail": self.detail}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CheckResult:
        first = data["first_time"]
        return cls(ViolationKind(data["kind"]), bool(data["passed"]), float(data["headroom"]), str(data["unit"]),
                   None if first is None else float(first), str(data["detail"]))


@dataclass(frozen=True)
class RealisabilityReport:
    """Every check of one motion; realisable when all ran and all passed."""

    checks: tuple[CheckResult, ...]

    @property
    def realisable(self) -> bool:
        kinds = {check.kind for check in self.checks}
        return ViolationKind.CONTACT_FORCES in kinds and ViolationKind.ZMP_MARGIN in kinds and all(
            check.passed for check in self.checks)

    @property
    def violations(self) -> tuple[Violation, ...]:
        return tuple(v for v in (check.violation() for check in self.checks) if v is not None)

    @property
    def first_failure_time(self) -> float | None:
        """Earliest time (s) any check fails, None if none does."""
        times = [c.first_time for c in self.checks if not c.passed and c.first_time is not None]
        return min(times) if times else None

    def check(self, kind: ViolationKind | str) -> CheckResult | None:
        """The result of one kind of check (None if it did not run)."""
        return next((c for c in self.checks if c.kind == kind), None)

    def to_dicts(self) -> list[dict[str, Any]]:
        return [check.to_dict() for check in self.checks]

    @classmethod
    def from_dicts(cls, data: Sequence[Mapping[str, Any]]) -> RealisabilityReport:
        return cls(tuple(CheckResult.from_dict(item) for item in data))


def total_violation(violations: Sequence[Violation]) -> float:
    """Sum of the violations' amounts, each divided by its unit's ``NORMALISING_SCALE``."""
    return math.fsum(v.amount / NORMALISING_SCALE[v.unit] for v in violations)


def constrained_fitness(objective_value: float, violations: Sequence[Violation]) -> float:
    """Feasibility-first fitness (Deb's rules as one number to minimise).

    A realisable gait scores its objective value; an unrealisable one
    ``INFEASIBLE_OFFSET`` plus its scaled total violation, a refused one
    ``UNPLANNED_OFFSET`` plus its.  So in any tournament a realisable gait beats every
    unrealisable one, unrealisable ones rank by total violation, realisable ones by the
    objective.
    """
    if not violations:
        return objective_value
    offset = UNPLANNED_OFFSET if any(v.kind in PLANNING_KINDS for v in violations) else INFEASIBLE_OFFSET
    return offset + VIOLATION_WEIGHT * total_violation(violations)


def check_motion(
    model: RobotModel,
    time: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    zmp: np.ndarray,
    support_interval: np.ndarray,
    contact_feasible: np.ndarray | None,
    contact_reasons: Sequence[str] | np.ndarray = (),
    limits: RealisabilityLimits = RealisabilityLimits(),
    foot_point_height: np.ndarray | None = None,
) -> RealisabilityReport:
    """Run every realisability check on a sampled motion.

    ``time`` (N,) s; ``q, qd`` (N, 9) Eq. 8's coordinates (JOINT_NAMES then the base) and
    rates; ``tau`` (N, 6) N m; ``zmp`` (N,) the kinematic ZMP and ``support_interval``
    (N, 2) [min, max], world x in m; ``contact_feasible`` (N,) whether a physical contact
    force distribution exists (the constrained split's ``feasible``), with its
    ``contact_reasons`` (per sample or distinct; mu is the split's friction coefficient);
    None leaves the contact check out, and a report without it is never realisable.
    ``foot_point_height`` (N, 2, 3), each side's sole, heel and toe height (m) at ``q`` as
    heeltoe_dynamics computed it (``DynamicsResult.foot_point_height``), saves the forward
    kinematics; None computes them from ``q``.
    """
    time = np.asarray(time, dtype=float)
    q, qd, tau = (np.ascontiguousarray(array, dtype=float) for array in (q, qd, tau))
    lower, upper, velocity, effort = _joint_limits(model)
    velocity_joints, effort_joints = _given_limits(model)
    velocity_names, effort_names = _given_limit_names(model)
    if foot_point_height is None:
        heights, points = _foot_point_heights(q, model), _FOOT_POINT_INDICES
    else:
        heights, points = np.ascontiguousarray(foot_point_height, dtype=float), _SOLE_TOE_HEEL_INDICES
    feasible = _NO_CONTACT_CHECK if contact_feasible is None else np.ascontiguousarray(contact_feasible, dtype=bool)
    indices, values = compiled_checks.check_pass(
        q, qd, tau, np.ascontiguousarray(zmp, dtype=float), np.ascontiguousarray(support_interval, dtype=float),
        feasible, lower, upper, velocity, effort, velocity_joints, effort_joints, _KNEE_INDICES, heights, points,
        limits.zmp_margin, -_NO_SUPPORT_DISTANCE, limits.knee_min_angle, limits.ground_tolerance, limits.power_limit)

    index_rows, value_rows = indices.tolist(), values.tolist()  # Python numbers: cheaper to read and format

    def bound(row: int, kind: ViolationKind, unit: str, names: Sequence[str], describe: Callable[[int, float], str]
              ) -> CheckResult:
        return _bound_check(kind, time, q.shape[0], index_rows[row], value_rows[row], unit, names, describe)

    margin_text = f"{1000.0 * limits.zmp_margin:.1f} mm"
    checks = [bound(compiled_checks.ZMP, ViolationKind.ZMP_MARGIN, "m", ["ZMP"],
                    lambda j, value: f"margin {1000.0 * value:.1f} mm < required {margin_text}")]
    if contact_feasible is not None:
        checks.append(_contact_check(time, feasible.shape[0], index_rows[compiled_checks.CONTACT], contact_reasons))
    checks.append(bound(compiled_checks.POSITION, ViolationKind.JOINT_POSITION, "rad", JOINT_NAMES,
                        lambda j, value: _position_text(value, lower[j], upper[j])))
    for row, kind, given, names, bounds, unit in ((compiled_checks.VELOCITY, ViolationKind.JOINT_VELOCITY,
                                                   velocity_joints, velocity_names, velocity, "rad/s"),
                                                  (compiled_checks.EFFORT, ViolationKind.JOINT_EFFORT, effort_joints,
                                                   effort_names, effort, "N m")):
        if names:
            checks.append(bound(row, kind, unit, names, _magnitude_text(bounds, given, unit)))
    checks.append(bound(compiled_checks.KNEE, ViolationKind.KNEE_SINGULARITY, "rad",
                        [JOINT_NAMES[c] for c in _KNEE_COLUMNS],
                        lambda j, value: f"at {math.degrees(value):.3f} deg < "
                                         f"{math.degrees(limits.knee_min_angle):.3f} deg"))
    checks.append(bound(compiled_checks.FOOT, ViolationKind.FOOT_BELOW_GROUND, "m", _FOOT_POINT_NAMES,
                        lambda j, value: f"{-1000.0 * value:.3f} mm below the ground"))
    checks.append(bound(compiled_checks.POWER, ViolationKind.POWER_LIMIT, "W", JOINT_NAMES,
                        lambda j, value: f"needs {value:.1f} W > {limits.power_limit:.1f} W"))
    return RealisabilityReport(tuple(checks))


def _bound_check(kind: ViolationKind, time: np.ndarray, samples: int, indices: Sequence[int], values: Sequence[float],
                 unit: str, names: Sequence[str], describe: Callable[[int, float], str]) -> CheckResult:
    """A check whose per-sample, per-column slack must stay >= 0, from ``compiled_checks.check_pass``'s row.

    The detail names the worst column and sample (``describe(column, value there)``) and
    when it first fails; a passing check says where it comes closest.
    """
    sample, column = indices[compiled_checks.SAMPLE], indices[compiled_checks.COLUMN]
    headroom = values[compiled_checks.HEADROOM]
    failing = indices[compiled_checks.FAILING]
    closest = float(time[sample])
    if failing == 0:
        return CheckResult(kind, True, headroom, unit, None,
                           f"{names[column]}: {headroom:.4g} {unit} to spare (closest at t={closest:.3f} s)")
    first = float(time[indices[compiled_checks.FIRST_FAILING]])
    return CheckResult(kind, False, headroom, unit, first,
                       f"{names[column]} {describe(column, values[compiled_checks.WORST_VALUE])} "
                       f"(worst at t={closest:.3f} s); first fails at t={first:.3f} s, at {failing} of "
                       f"{samples} samples")


@per_model
def _joint_limits(model: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The URDF's (6,) lower and upper position (rad), velocity (rad/s) and effort (N m) limits
    in JOINT_NAMES order, NaN where a velocity or effort limit is not given."""
    limits = model.joint_limits
    arrays = (np.array([limit.lower for limit in limits]), np.array([limit.upper for limit in limits]),
              np.array([limit.velocity or math.nan for limit in limits]),
              np.array([limit.effort or math.nan for limit in limits]))
    for array in arrays:
        array.flags.writeable = False  # shared by every call through the cache
    return arrays


@per_model
def _given_limits(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """The joints (int64 indices) whose URDF gives a velocity limit, and those with an effort limit."""
    _, _, velocity, effort = _joint_limits(model)
    arrays = tuple(np.flatnonzero(np.isfinite(bound)).astype(np.int64) for bound in (velocity, effort))
    for array in arrays:
        array.flags.writeable = False
    return arrays[0], arrays[1]


@per_model
def _given_limit_names(model: RobotModel) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The names of ``_given_limits``' joints: those with a velocity limit, and those with an effort limit."""
    velocity_joints, effort_joints = _given_limits(model)
    return tuple(JOINT_NAMES[j] for j in velocity_joints), tuple(JOINT_NAMES[j] for j in effort_joints)


def _magnitude_text(bound: np.ndarray, given: np.ndarray, unit: str) -> Callable[[int, float], str]:
    """``describe`` of a bound on |value|: column j of the check is joint ``given[j]``."""
    return lambda j, value: f"|{value:.3f}| {unit} > {bound[given[j]]:g} {unit}"


def _position_text(value: float, lower: float, upper: float) -> str:
    side, limit = ("<", lower) if value - lower < upper - value else (">", upper)
    return f"at {math.degrees(value):.2f} deg {side} its limit {math.degrees(limit):.2f} deg"


def _contact_check(time: np.ndarray, samples: int, indices: Sequence[int], reasons: Sequence[str] | np.ndarray
                   ) -> CheckResult:
    failing = indices[compiled_checks.FAILING]
    if failing == 0:
        return CheckResult(ViolationKind.CONTACT_FORCES, True, 0.0, "fraction", None,
                           f"a contact force distribution with Fz >= 0, |Fx| <= mu Fz and the CoP under each flat "
                           f"foot exists at all {samples} samples")
    distinct = set(reasons.tolist()) if isinstance(reasons, np.ndarray) else set(reasons)
    conditions = sorted({part for reason in distinct for part in str(reason).split("; ") if part})
    first = float(time[indices[compiled_checks.FIRST_FAILING]])
    return CheckResult(ViolationKind.CONTACT_FORCES, False, -failing / samples, "fraction", first,
                       f"no contact forces with Fz >= 0, |Fx| <= mu Fz and the CoP under the feet at "
                       f"{failing} of {samples} samples; first fails at t={first:.3f} s"
                       + (f" ({'; '.join(conditions)})" if conditions else ""))


def _foot_point_heights(q: np.ndarray, model: RobotModel) -> np.ndarray:
    """(N, 2, 3) heights (m) of each side's sole, toe and heel points (``_FOOT_POINTS`` order)."""
    return np.array([[getattr(points, name)[:, 1] for name in _FOOT_POINTS]
                     for points in forward_kinematics(q, model)]).transpose(2, 0, 1).copy()
