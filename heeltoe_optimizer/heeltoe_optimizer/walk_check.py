"""Check a complete walk before it is kept or served: realisability of each segment, then MuJoCo.

``check_walk`` plans the complete walk (heeltoe_planner.walk), computes its dynamics on
the whole walk with the physically consistent split, checks each segment (start,
cycles, stop) with ``segment_report``, checks the same walk once more between its
samples (``between_samples``, at ``BETWEEN_SAMPLES_RATE``) and replays it in MuJoCo
(heeltoe_dynamics.physics_replay) with the pattern's own torques as feedforward.

``segment_report`` applies the one realisability definition
(heeltoe_optimizer.realisability.check_motion: ZMP margin, physical contact forces, the
URDF's joint limits, knee, ground, power) to each segment; ``segment_metrics`` gives
each segment's own figures (duration, hip travel, energy, energy per metre, ZMP margin,
peak torques), and ``verified_pattern`` attaches the verdict, the start and stop samples
and those figures to a pattern before it is stored.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from heeltoe_dynamics.contacts import Split
from heeltoe_dynamics.dynamics import DynamicsResult, compute_dynamics
from heeltoe_dynamics.physics_replay import PhysicsCheckLimits, PhysicsReplay, PhysicsVerdict, ReplayGains, replay
from heeltoe_optimizer.objectives import joint_power, support_margin
from heeltoe_optimizer.realisability import RealisabilityLimits, RealisabilityReport, check_motion
from heeltoe_patterns.pattern_store import WalkingPattern
from heeltoe_planner.errors import GaitPlanningError, InverseKinematicsError
from heeltoe_planner.gait_parameters import GaitParameters, gait_parameters_of
from heeltoe_planner.robot_model import JOINT_NAMES, RobotModel
from heeltoe_planner.walk import CompleteWalk, WalkParameters, WalkSegment, plan_walk

DEFAULT_SPLIT = Split.CONSTRAINED
"""The physically consistent double-support split: its torques are the feedforward a robot can use."""
BETWEEN_SAMPLES_RATE = 2000.0
"""Sample rate (Hz) at which a walk is checked once more between its own samples.

The realisability checks hold at the samples; between them the continuous motion can come
closer to a limit, above all the ZMP near the phase changes, where it moves fastest and its
margin is smallest. Against 5 kHz, the 200 Hz margin of random plannable cycles whose ZMP
stays near the support is too large by 0.5 mm (median), 3.7 mm (90th percentile), up to
10.6 mm, and a stored max-stability optimum's by 4.3 mm; at 2 kHz by 0.03 mm (median), up to
0.9 mm (``bench/bench_sample_rate.py``), for about a quarter more time per physics check."""
MIN_TRAVEL_FOR_ENERGY_PER_METRE = 0.05
"""Hip travel (m) below which a segment's energy per metre is not given (None): a weight
shift of a few cm would divide its work by almost nothing."""


def segment_metrics(walk: CompleteWalk, dynamics: DynamicsResult) -> dict[str, dict[str, Any]]:
    """Each segment's own figures, JSON-ready, keyed "start", "cycles", "stop".

    ``duration_s`` (s, its samples times the sample period), ``travel_m`` (hip x at its end
    minus at its start, m), ``energy_J`` (the positive joint work, Eq. 17's default measure:
    sum of max(tau qd, 0) over joints and samples times the sample period), ``energy_per_metre``
    (J/m, energy over travel; None below MIN_TRAVEL_FOR_ENERGY_PER_METRE), ``stability_margin_mm``
    (smallest signed ZMP distance to the support's edges, mm, positive inside) and
    ``peak_torque`` (largest |tau| per joint name, N m), all under ``dynamics``' split.
    """
    dt = float(walk.time[1] - walk.time[0])
    joints = len(JOINT_NAMES)
    figures = {}
    for segment in WalkSegment:
        part = walk.part(segment)
        work = float(np.maximum(joint_power(dynamics.tau[part], walk.qd[part, :joints]), 0.0).sum() * dt)
        travel = float(walk.q[part.stop - 1, 6] - walk.q[part.start, 6])
        figures[segment.name.lower()] = {
            "duration_s": (part.stop - part.start) * dt,
            "travel_m": travel,
            "energy_J": work,
            "energy_per_metre": work / travel if travel >= MIN_TRAVEL_FOR_ENERGY_PER_METRE else None,
            "stability_margin_mm": float(1000.0 * support_margin(dynamics.zmp_kinematic[part],
                                                                  dynamics.support_interval[part]).min()),
            "peak_torque": dict(zip(JOINT_NAMES, map(float, np.abs(dynamics.tau[part]).max(axis=0)))),
        }
    return figures


def segment_report(walk: CompleteWalk, dynamics: DynamicsResult, segment: WalkSegment,
                   limits: RealisabilityLimits = RealisabilityLimits()) -> RealisabilityReport:
    """Every realisability check (realisability.check_motion) of one segment of ``walk``.

    ``dynamics`` is the whole walk's under the physically consistent split, so its contact
    feasibility is the physical one; times in the details are the walk's (s from standing).
    """
    part = walk.part(segment)
    return check_motion(walk.model, walk.time[part], walk.q[part], walk.qd[part], dynamics.tau[part],
                        dynamics.zmp_kinematic[part], dynamics.support_interval[part], dynamics.feasible[part],
                        dynamics.reason[part], limits)


def failed_checks(report: RealisabilityReport, known: RealisabilityReport | None = None, label: str = "") -> list[str]:
    """``report``'s failed checks as "kind: detail" ("kind label: detail" with a ``label``),
    leaving out the kinds that also fail in ``known``."""
    failing_already = set() if known is None else {check.kind for check in known.checks if not check.passed}
    prefix = f" {label}" if label else ""
    return [f"{check.kind}{prefix}: {check.detail}" for check in report.checks
            if not check.passed and check.kind not in failing_already]


def same_walk_at(walk: CompleteWalk, sample_rate: float) -> CompleteWalk:
    """``walk``'s motion sampled at ``sample_rate`` (Hz): the same gait and start and stop
    durations, so the same continuous walk on the finer grid (its end on both grids when
    ``sample_rate`` is a whole multiple of the walk's)."""
    durations = dataclasses.replace(walk.walk, start_duration=walk.junctions[0],
                                    stop_duration=float(walk.time[-1]) - walk.junctions[1])
    return plan_walk(dataclasses.replace(walk.params, sample_rate=sample_rate), walk.model, durations)


@dataclass(frozen=True)
class BetweenSamples:
    """A walk checked between its samples (``between_samples``): the rate (Hz) it was checked at,
    each segment's problems found only there, and each segment's ZMP margin there (mm; None for a
    walk not checked, being sampled at that rate or finer, or one whose legs cannot reach an
    instant between its samples)."""

    sample_rate: float
    problems: dict[WalkSegment, list[str]]
    margin_mm: dict[WalkSegment, float] | None


def between_samples(walk: CompleteWalk, dynamics: DynamicsResult, at_samples: dict[WalkSegment, RealisabilityReport],
                    sample_rate: float = BETWEEN_SAMPLES_RATE,
                    limits: RealisabilityLimits = RealisabilityLimits()) -> BetweenSamples:
    """What the continuous walk breaks between ``walk``'s own samples, per segment.

    The same walk at ``sample_rate`` (``same_walk_at``), with dynamics of ``dynamics``' split
    and friction: each segment's failed checks of a kind that passes in ``at_samples`` (its
    report at the walk's own samples), as "kind between samples (R Hz): detail", and its ZMP
    margin.  An instant between samples that the legs cannot reach is a problem of its segment.
    No segment has a problem when the walk is sampled at ``sample_rate`` or finer.
    """
    problems: dict[WalkSegment, list[str]] = {segment: [] for segment in WalkSegment}
    if walk.params.sample_rate >= sample_rate:
        return BetweenSamples(sample_rate, problems, None)
    label = f"between samples ({sample_rate:.0f} Hz)"
    try:
        fine = same_walk_at(walk, sample_rate)
    except InverseKinematicsError as error:
        start_end, stop_start = walk.junctions
        segment = (WalkSegment.START if error.time < start_end else
                   WalkSegment.CYCLES if error.time < stop_start else WalkSegment.STOP)
        problems[segment].append(f"{error.kind} {label}: {error}")
        return BetweenSamples(sample_rate, problems, None)
    fine_dynamics = compute_dynamics(fine, split=dynamics.split, friction_coefficient=dynamics.friction_coefficient)
    margin = support_margin(fine_dynamics.zmp_kinematic, fine_dynamics.support_interval)
    margin_mm = {}
    for segment in WalkSegment:
        problems[segment] = failed_checks(segment_report(fine, fine_dynamics, segment, limits), at_samples[segment],
                                          label)
        margin_mm[segment] = float(1000.0 * margin[fine.part(segment)].min())
    return BetweenSamples(sample_rate, problems, margin_mm)


@dataclass(frozen=True, eq=False)
class WalkCheck:
    """A checked complete walk: its samples, dynamics, per-segment problems and MuJoCo replay."""

    walk: CompleteWalk
    dynamics: DynamicsResult
    problems: dict[WalkSegment, list[str]]
    """Each segment's failed checks at the walk's samples, then those between them."""
    between_samples: BetweenSamples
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

    def stored_verdict(self) -> dict[str, Any]:
        """The JSON-ready record a store keeps (PatternMetrics.physics): the physics verdict's
        figures (SI), then ``passed`` (``self.passed``: realisable in every segment and the replay
        passed; the replay's own verdict is ``replay_passed``), ``realisable``, each segment's
        problems, in JSON's own types.  Its ``reason`` names each unrealisable segment with the
        kinds of check it failed, then the replay's failed criteria ('' when passed)."""
        unrealisable = [f"{segment.name.lower()} not realisable ({', '.join(p.split(':')[0] for p in problems)})"
                        for segment, problems in self.problems.items() if problems]
        record = {**self.verdict.as_dict(), "replay_passed": self.verdict.passed,
                  "passed": self.passed, "realisable": self.realisable,
                  "problems": {segment.name.lower(): list(problems) for segment, problems in self.problems.items()},
                  "reason": "; ".join([*unrealisable, *([self.verdict.reason] if self.verdict.reason else [])])}
        json_types: dict[str, Any] = json.loads(json.dumps(record))
        return json_types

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

    def segment_metrics(self) -> dict[str, dict[str, Any]]:
        """Each segment's figures (see the module function ``segment_metrics``) and
        ``between_samples_margin_mm``, its ZMP margin between the samples (``BetweenSamples``; None if
        not checked)."""
        figures = segment_metrics(self.walk, self.dynamics)
        margins = self.between_samples.margin_mm
        for segment in WalkSegment:
            figures[segment.name.lower()]["between_samples_margin_mm"] = None if margins is None else margins[segment]
        return figures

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
    split: Split = DEFAULT_SPLIT,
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
    """``check_walk`` on an already planned walk and its dynamics: each segment's problems at
    its samples, then those between them (``between_samples``)."""
    reports = {segment: segment_report(walk, dynamics, segment) for segment in WalkSegment}
    between = between_samples(walk, dynamics, reports)
    problems = {segment: failed_checks(reports[segment]) + between.problems[segment] for segment in WalkSegment}
    tau = dynamics.tau if feedforward else np.zeros_like(dynamics.tau)
    return WalkCheck(walk, dynamics, problems, between, replay(walk, tau, dynamics.zmp_kinematic, gains, limits))


Pattern = TypeVar("Pattern", bound=WalkingPattern)


def verified_pattern(pattern: Pattern, model: RobotModel, cycles: int) -> Pattern:
    """``pattern`` (a pattern_store WalkingPattern: ``parameters``, ``speed``, ``metrics``,
    ``arrays``) with its complete walk of ``cycles`` cycles checked: ``metrics.physics`` the
    stored verdict, ``metrics.segments`` each segment's figures, and the start's and stop's
    samples added to its arrays (bit-exact, ``WalkCheck.segment_arrays``).  A walk that
    cannot be planned gets a failed verdict naming why, and neither segments nor arrays.
    """
    walk_parameters = WalkParameters(cycles=cycles)
    try:
        check = check_walk(gait_parameters_of({**pattern.parameters, "speed": pattern.speed}), model,
                           walk_parameters)
    except GaitPlanningError as error:
        verdict: dict[str, Any] = {"passed": False, "realisable": False, "reason": f"no complete walk: {error}"}
        cycle_arrays = {name: array for name, array in pattern.arrays.items()
                        if not name.startswith(("start.", "stop."))}  # an earlier check's start and stop go
        return dataclasses.replace(pattern, arrays=cycle_arrays,
                                   metrics=dataclasses.replace(pattern.metrics, physics=verdict, segments=None))
    return dataclasses.replace(pattern, arrays={**pattern.arrays, **check.segment_arrays()},
                               metrics=dataclasses.replace(pattern.metrics, physics=check.stored_verdict(),
                                                           segments=json.loads(json.dumps(check.segment_metrics()))))


def first_passing(patterns: Iterable[Pattern], model: RobotModel, cycles: int) -> tuple[int, Pattern] | None:
    """The first of ``patterns`` (taken in order, one at a time) whose complete walk passes the
    check, as ``verified_pattern`` gives it, with its index; None if none does."""
    for index, pattern in enumerate(patterns):
        verified = verified_pattern(pattern, model, cycles)
        if verified.metrics.physics_passed:
            return index, verified
    return None
