"""Check a complete walk before it is kept or served: realisability of each segment, then MuJoCo.

``check_walk`` plans the complete walk (heeltoe_planner.walk), computes its dynamics on
the whole walk with the physically consistent split, checks each segment (start,
cycles, stop) with ``segment_problems`` and replays it in MuJoCo
(heeltoe_dynamics.physics_replay) with the pattern's own torques as feedforward.

``segment_problems`` applies the one realisability definition
(heeltoe_optimizer.realisability.check_motion: ZMP margin, physical contact forces, the
URDF's joint limits, knee, ground, power) to each segment.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from heeltoe_dynamics.dynamics import DynamicsResult, compute_dynamics
from heeltoe_dynamics.physics_replay import PhysicsCheckLimits, PhysicsReplay, PhysicsVerdict, ReplayGains, replay
from heeltoe_optimizer.realisability import RealisabilityLimits, check_motion
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import RobotModel
from heeltoe_planner.walk import CompleteWalk, WalkParameters, WalkSegment, plan_walk

DEFAULT_SPLIT = "constrained"
"""The physically consistent double-support split: its torques are the feedforward a robot can use."""


def segment_problems(walk: CompleteWalk, dynamics: DynamicsResult, segment: WalkSegment,
                     limits: RealisabilityLimits = RealisabilityLimits()) -> list[str]:
    """Why one segment of ``walk`` is not realisable ([] if it is), by realisability.check_motion.

    ``dynamics`` is the whole walk's under the physically consistent split, so its contact
    feasibility is the physical one; times in the reasons are the walk's (s from standing).
    """
    part = walk.part(segment)
    report = check_motion(walk.model, walk.time[part], walk.q[part], walk.qd[part], dynamics.tau[part],
                          dynamics.zmp_kinematic[part], dynamics.support_interval[part], dynamics.feasible[part],
                          dynamics.reason[part], limits)
    return [f"{check.kind}: {check.detail}" for check in report.checks if not check.passed]


@dataclass(frozen=True, eq=False)
class WalkCheck:
    """A checked complete walk: its samples, dynamics, per-segment problems and MuJoCo replay."""

    walk: CompleteWalk
    dynamics: DynamicsResult
    problems: dict[WalkSegment, list[str]]
    replay: PhysicsReplay

    @property
    def realisable(self) -> bool:
        return not any(self.problems.values())

    @property
    def verdict(self) -> PhysicsVerdict:
        return self.replay.verdict

    @property
    def passed(self) -> bool:
        """Realisable in every segment and passed the physics replay."""
        return self.realisable and self.verdict.passed

    def stored_verdict(self) -> dict:
        """The JSON-ready record a store keeps (PatternMetrics.physics): passed, realisable,
        each segment's problems and the physics verdict's figures (SI), in JSON's own types."""
        record = {"passed": self.passed, "realisable": self.realisable,
                  "problems": {segment.name.lower(): list(problems) for segment, problems in self.problems.items()},
                  **self.verdict.as_dict()}
        return json.loads(json.dumps(record))

    def segment_arrays(self) -> dict[str, np.ndarray]:
        """The start and stop as named arrays to keep beside the cycle ("start.q", "stop.tau", ...):
        walk times (s), q, qd, qdd (N, 9), tau (N, 6), phase (N, 2) int8, ZMP (N,), support (N, 2)."""
        arrays = {}
        for segment in (WalkSegment.START, WalkSegment.STOP):
            part = self.walk.part(segment)
            prefix = segment.name.lower()
            for name, values in (("time", self.walk.time), ("q", self.walk.q), ("qd", self.walk.qd),
                                 ("qdd", self.walk.qdd), ("tau", self.dynamics.tau),
                                 ("phase", self.walk.phase.astype(np.int8)),
                                 ("zmp_kinematic", self.dynamics.zmp_kinematic),
                                 ("support_interval", self.dynamics.support_interval)):
                arrays[f"{prefix}.{name}"] = np.ascontiguousarray(values[part])
        return arrays

    def summary(self) -> str:
        """Human-readable lines: segment problems, then the physics verdict."""
        lines = [
            f"{segment.name.lower()}: " + ("realisable" if not problems else "; ".join(problems))
            for segment, problems in self.problems.items()
        ]
        lines.append("physics: " + self.verdict.summary())
        return "\n".join(lines)


def check_walk(
    params: GaitParameters,
    model: RobotModel,
    walk_parameters: WalkParameters | None = None,
    *,
    split: str = DEFAULT_SPLIT,
    feedforward: bool = True,
    gains: ReplayGains | None = None,
    limits: PhysicsCheckLimits | None = None,
) -> WalkCheck:
    """Plan, check and replay the complete walk of ``params`` (see the module docstring).

    ``feedforward`` False replays with PD alone (a negative control).  Raises
    GaitPlanningError if the walk cannot be planned.
    """
    walk = plan_walk(params, model, walk_parameters)
    dynamics = compute_dynamics(walk, split=split)
    return check_planned_walk(walk, dynamics, feedforward=feedforward, gains=gains, limits=limits)


def check_planned_walk(walk: CompleteWalk, dynamics: DynamicsResult, *, feedforward: bool = True,
                       gains: ReplayGains | None = None, limits: PhysicsCheckLimits | None = None) -> WalkCheck:
    """``check_walk`` on an already planned walk and its dynamics."""
    problems = {segment: segment_problems(walk, dynamics, segment) for segment in WalkSegment}
    tau = dynamics.tau if feedforward else np.zeros_like(dynamics.tau)
    return WalkCheck(walk, dynamics, problems, replay(walk, tau, dynamics.zmp_kinematic, gains, limits))

