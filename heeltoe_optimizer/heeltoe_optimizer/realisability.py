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
from heeltoe_optimizer.objectives import joint_power, support_margin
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
_SOLE_TOE_HEEL = [CONTACT_POINTS.index(name) for name in _FOOT_POINTS]
"""Where each of _FOOT_POINTS is in heeltoe_dynamics' CONTACT_POINTS order."""
_JOINTS = len(JOINT_NAMES)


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
    q, qd, tau = (np.asarray(array, dtype=float) for array in (q, qd, tau))
    joints, rates = q[:, :_JOINTS], qd[:, :_JOINTS]
    checks = [_zmp_check(time, zmp, support_interval, limits.zmp_margin)]
    if contact_feasible is not None:
        checks.append(_contact_check(time, contact_feasible, contact_reasons))
    lower, upper, velocity, effort = _joint_limits(model)
    checks.append(_bound_check(ViolationKind.JOINT_POSITION, time, np.minimum(joints - lower, upper - joints), "rad",
                               JOINT_NAMES, lambda j, s: _position_text(joints[s, j], lower[j], upper[j])))
    for kind, values, bound, unit in ((ViolationKind.JOINT_VELOCITY, rates, velocity, "rad/s"),
                                      (ViolationKind.JOINT_EFFORT, tau, effort, "N m")):
        given = np.flatnonzero(np.isfinite(bound))
        if given.size:
            slack = bound[given] - np.abs(values[:, given])
            checks.append(_bound_check(kind, time, slack, unit, [JOINT_NAMES[j] for j in given],
                                       _magnitude_text(values, bound, given, unit)))
    knees = joints[:, _KNEE_COLUMNS]
    checks.append(_bound_check(ViolationKind.KNEE_SINGULARITY, time, knees - limits.knee_min_angle, "rad",
                               [JOINT_NAMES[c] for c in _KNEE_COLUMNS],
                               lambda j, s: f"at {math.degrees(knees[s, j]):.3f} deg < "
                                            f"{math.degrees(limits.knee_min_angle):.3f} deg"))
    heights, names = _foot_point_heights(q, model) if foot_point_height is None else (
        np.asarray(foot_point_height, dtype=float)[:, :, _SOLE_TOE_HEEL].reshape(-1, 2 * len(_SOLE_TOE_HEEL)),
        _FOOT_POINT_NAMES)
    checks.append(_bound_check(ViolationKind.FOOT_BELOW_GROUND, time, heights + limits.ground_tolerance, "m", names,
                               lambda j, s: f"{-1000.0 * heights[s, j]:.3f} mm below the ground"))
    power = np.abs(joint_power(tau, rates))
    checks.append(_bound_check(ViolationKind.POWER_LIMIT, time, limits.power_limit - power, "W", JOINT_NAMES,
                               lambda j, s: f"needs {power[s, j]:.1f} W > {limits.power_limit:.1f} W"))
    return RealisabilityReport(tuple(checks))


def _bound_check(kind: ViolationKind, time: np.ndarray, slack: np.ndarray, unit: str, names: Sequence[str],
                 describe: Callable[[int, int], str]) -> CheckResult:
    """A check whose per-sample, per-column ``slack`` (N, k) must stay >= 0.

    The detail names the worst column and sample (``describe(column, sample)``) and when
    it first fails; a passing check says where it comes closest.
    """
    sample, column = divmod(int(np.argmin(slack)), slack.shape[1])  # the first minimum (or NaN)
    headroom = float(slack[sample, column])
    # A smallest slack >= 0 leaves no sample failing: only otherwise are the failing ones found.
    failing = np.flatnonzero(np.any(slack < 0.0, axis=1)) if not headroom >= 0.0 else np.empty(0, dtype=np.intp)
    if failing.size == 0:
        return CheckResult(kind, True, headroom, unit, None,
                           f"{names[column]}: {headroom:.4g} {unit} to spare (closest at t={time[sample]:.3f} s)")
    first = float(time[failing[0]])
    return CheckResult(kind, False, headroom, unit, first,
                       f"{names[column]} {describe(column, sample)} (worst at t={time[sample]:.3f} s); first fails "
                       f"at t={first:.3f} s, at {failing.size} of {slack.shape[0]} samples")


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


def _magnitude_text(values: np.ndarray, bound: np.ndarray, given: np.ndarray, unit: str
                    ) -> Callable[[int, int], str]:
    """``describe`` of a bound on |values[:, given]|: column j of the check is joint ``given[j]``."""
    return lambda j, s: f"|{values[s, given[j]]:.3f}| {unit} > {bound[given[j]]:g} {unit}"


def _position_text(value: float, lower: float, upper: float) -> str:
    side, limit = ("<", lower) if value - lower < upper - value else (">", upper)
    return f"at {math.degrees(value):.2f} deg {side} its limit {math.degrees(limit):.2f} deg"


def _zmp_check(time: np.ndarray, zmp: np.ndarray, support_interval: np.ndarray, required: float) -> CheckResult:
    margin = support_margin(zmp, support_interval)
    margin = np.where(np.isfinite(margin), margin, -_NO_SUPPORT_DISTANCE)
    slack = (margin - required)[:, None]
    result = _bound_check(ViolationKind.ZMP_MARGIN, time, slack, "m", ["ZMP"],
                          lambda j, s: f"margin {1000.0 * margin[s]:.1f} mm < required {1000.0 * required:.1f} mm")
    return result


def _contact_check(time: np.ndarray, feasible: np.ndarray, reasons: Sequence[str] | np.ndarray) -> CheckResult:
    feasible = np.asarray(feasible, dtype=bool)
    failing = np.flatnonzero(~feasible)
    if failing.size == 0:
        return CheckResult(ViolationKind.CONTACT_FORCES, True, 0.0, "fraction", None,
                           f"a contact force distribution with Fz >= 0, |Fx| <= mu Fz and the CoP under each flat "
                           f"foot exists at all {feasible.size} samples")
    conditions = sorted({part for reason in reasons for part in str(reason).split("; ") if part})
    first = float(time[failing[0]])
    return CheckResult(ViolationKind.CONTACT_FORCES, False, -failing.size / feasible.size, "fraction", first,
                       f"no contact forces with Fz >= 0, |Fx| <= mu Fz and the CoP under the feet at "
                       f"{failing.size} of {feasible.size} samples; first fails at t={first:.3f} s"
                       + (f" ({'; '.join(conditions)})" if conditions else ""))


def _foot_point_heights(q: np.ndarray, model: RobotModel) -> tuple[np.ndarray, list[str]]:
    """(N, 6) heights (m) of each side's sole, toe and heel points, and their names."""
    columns = [getattr(points, name)[:, 1] for points in forward_kinematics(q, model) for name in _FOOT_POINTS]
    return np.stack(columns, axis=1), _FOOT_POINT_NAMES
