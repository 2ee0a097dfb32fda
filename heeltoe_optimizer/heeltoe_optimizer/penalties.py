"""Violations, the paper's penalties of Section 4 and planning failures.

A ``Violation`` says what is broken, by how much and why (and, from the realisability
checks of ``heeltoe_optimizer.realisability``, when it first happens).  Under the
paper's setting the GA adds ``penalty(violations)`` of the three printed penalties
("singularity", "foot impact", "power limit") to the objective: every violation costs a large offset
(``PENALTY_OFFSET``, far above any objective value) plus a term growing with the
amount of the violation, so an infeasible population still has a slope to climb
out along.  A gait that cannot be planned at all costs ``PLANNING_OFFSET``, more
than a planned gait with several violations, plus its graded amount.

The actuator power limit is not given by the paper.  ``DEFAULT_POWER_LIMIT`` is
an ASSUMPTION: 400 W per joint, about a 200 W brushless motor of the kind used
in SURENA III-class leg joints run at twice its rated power for the short peaks
of a gait.  Configure it through ``realisability.RealisabilityLimits``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

from heeltoe_planner.errors import GaitPlanningError, InverseKinematicsError

PENALTY_OFFSET = 1.0e6
"""Fixed cost of each violation of a planned gait (fitness units)."""
PLANNING_OFFSET = 1.0e7
"""Fixed cost of a gait the planner refuses (fitness units)."""

DEFAULT_KNEE_MIN_ANGLE = math.radians(5.0)
"""Smallest knee angle allowed (rad): the paper's 5 degrees off the straight-leg singularity."""
DEFAULT_POWER_LIMIT = 400.0
"""ASSUMED peak mechanical power of one joint actuator (W); see the module docstring."""
DEFAULT_GROUND_TOLERANCE = 1.0e-6
"""Depth below z = 0 still counted as touching, for rounding (m)."""



class ViolationKind(StrEnum):
    ZMP_MARGIN = "zmp_margin"
    CONTACT_FORCES = "contact_forces"
    JOINT_POSITION = "joint_position"
    JOINT_VELOCITY = "joint_velocity"
    JOINT_EFFORT = "joint_effort"
    KNEE_SINGULARITY = "knee_singularity"
    FOOT_BELOW_GROUND = "foot_below_ground"
    POWER_LIMIT = "power_limit"
    INVERSE_KINEMATICS = "inverse_kinematics"
    INVALID_PARAMETERS = "invalid_parameters"


PAPER_PENALTY_KINDS = (ViolationKind.KNEE_SINGULARITY, ViolationKind.FOOT_BELOW_GROUND, ViolationKind.POWER_LIMIT)
"""The three penalties the paper prints (Section 4)."""

_SCALE_PER_UNIT = {"rad": 1.0e6, "m": 1.0e7, "W": 1.0e3, "fraction": 1.0e6, "count": 1.0e6}
"""Cost per unit of violation: 0.1 rad, 1 cm, 100 W and 10 % of the samples each cost 1e5."""

PLANNING_KINDS = (ViolationKind.INVERSE_KINEMATICS, ViolationKind.INVALID_PARAMETERS)


@dataclass(frozen=True)
class Violation:
    """One broken constraint: ``amount`` (in ``unit``) by which it is broken, and why."""

    kind: ViolationKind
    amount: float
    unit: str
    detail: str
    first_time: float | None = None
    """s from the motion's first sample to the first sample that breaks it (None: not timed)."""

    @property
    def reason(self) -> str:
        return f"{self.kind}: {self.detail}"

    @property
    def cost(self) -> float:
        """This violation's share of the penalty (fitness units)."""
        offset = PLANNING_OFFSET if self.kind in PLANNING_KINDS else PENALTY_OFFSET
        return offset + _SCALE_PER_UNIT[self.unit] * self.amount


def penalty(violations: Sequence[Violation]) -> float:
    """Total penalty to add to the objective (0 for a feasible gait)."""
    return math.fsum(v.cost for v in violations)


def reported_planning_violation(kind: str, amount: float, message: str) -> Violation:
    """A planner refusal as the planner reports it (PlanGait's failure_kind and failure_amount).

    ``kind`` "overreach" or "underreach" (``amount`` in m) and "knee_straight" (rad) are
    inverse-kinematics failures graded by their amount; anything else ("invalid_parameters")
    is an invalid parameter set.
    """
    if kind in ("overreach", "underreach"):
        return Violation(ViolationKind.INVERSE_KINEMATICS, abs(amount), "m", message)
    if kind == "knee_straight":
        return Violation(ViolationKind.INVERSE_KINEMATICS, abs(amount), "rad", message)
    return Violation(ViolationKind.INVALID_PARAMETERS, 1.0, "count", message)


def planning_violation(error: GaitPlanningError) -> Violation:
    """The violation a planner exception stands for (see ``reported_planning_violation``)."""
    if isinstance(error, InverseKinematicsError):
        return reported_planning_violation(error.kind, error.amount, str(error))
    return reported_planning_violation("invalid_parameters", 0.0, str(error))
