"""A complete walk: start from standing, N periodic cycles, stop to standing (SI units, REP 103).

Standing stance (both ends): both feet flat at the footholds the cycle has when both
its feet are flat in double support, the right foot behind and the left one ``D_c``
ahead; the trunk upright; the hip at rest at ``standing_hip_height``.  The standing hip
x is a fraction of the way from the rear to the front ankle: a quarter at the start
(the body stands back so that it can fall forward into the first step) and three
quarters at the stop (it has come to rest over the front foot).

Gait initiation is a weight shift in that double support: the feet do not move and the
hip follows a quintic in each of x and z from rest to the cycle's hip position,
velocity and acceleration at the junction, so the hip, and through the inverse
kinematics every joint, is C2 there.  The start joins the cycle at T_dm2, the last
instant the rear foot is flat before it rolls onto its toe; the stop leaves the cycle at
T_dm1 after the N-th cycle, the first instant the front foot is flat after its heel
roll, and is the same kind of weight shift, ending at rest.  Between them lie the 2N
steps of N cycles.

A weight shift's default duration is ``2 d / v`` for a hip travel d and junction hip
speed v: the hip's mean speed is then half its junction speed and, for zero junction
acceleration, the quintic is d (2 s^3 - s^4) of normalised time s, whose speed and
acceleration 12 s (1 - s) d / T^2 never change sign: the hip moves once, without
a counter-movement, and the ZMP goes back (start) or forward (stop) once.  Its peak
acceleration is 0.75 v^2 / d.

Speed range (measured with ``heeltoe_optimizer.walk_check`` on the realisable optima of
docs/reproduction/realisable/sweep.json, 0.5-2 km/h, and a GA optimum at 2.5 km/h): the
default weight shifts keep the ZMP at least 97 mm inside the double support at every
speed, so gait initiation needs no dedicated first step there; what ends the range is the
cycle itself (no realisable cycle was found at 2 km/h and above: the hip needs more than the
assumed 400 W).  A weight shift too short for its travel (``start_duration`` or
``stop_duration`` given) is planned and refused by the segment's realisability check,
which names the segment; such a walk is never stored as good.

The first and last samples have exactly zero joint and base velocity and acceleration:
each quintic is written in the time from rest, with zero first and second coefficients.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from heeltoe_planner.errors import GaitParameterError
from heeltoe_planner.gait import GaitCycle, GaitTrajectory, PlannedSamples, solve_motion
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.inverse_kinematics import DEFAULT_MIN_KNEE_ANGLE
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import RobotModel
from heeltoe_planner.splines import PiecewisePolynomial

STANDING_KNEE_BEND = math.radians(5.0)
"""Least knee bend (rad) of the default standing pose: the paper's 5 deg off the straight-leg
singularity, which the optimiser's knee penalty also demands."""


class WalkSegment(IntEnum):
    """Which part of a complete walk a sample belongs to."""

    START = 0
    CYCLES = 1
    STOP = 2


@dataclass(frozen=True)
class WalkParameters:
    """How a complete walk starts and stops around its gait cycles (SI units)."""

    cycles: int = 3
    """Whole gait cycles (2 steps each) between the start and the stop."""
    start_hip_ratio: float = 0.25
    """Standing hip x before the start, as a fraction of the way from the rear to the front ankle."""
    stop_hip_ratio: float = 0.75
    """Standing hip x after the stop, likewise."""
    standing_hip_height: float | None = None
    """Hip height when standing (m); None: the gait's hip_height_min (its double-support height),
    lowered where needed so that both standing legs keep STANDING_KNEE_BEND."""
    start_duration: float | None = None
    """Weight shift from standing into the cycle (s); None: 2 d / v (module docstring)."""
    stop_duration: float | None = None
    """Weight shift from the cycle to standing (s), None likewise; rounded to end on the sample grid."""


@dataclass(frozen=True, eq=False)
class CompleteWalk(PlannedSamples):
    """The samples of a complete walk from rest to rest, uniform at the gait's sample rate,
    ``time`` from 0 to the final rest; ``segment (N,)`` int8 WalkSegment; ``junctions`` the
    walk times (s) where the start ends and the stop begins.  Has the fields
    ``compute_dynamics`` reads.
    """

    segment: np.ndarray
    junctions: tuple[float, float]
    params: GaitParameters
    walk: WalkParameters
    model: RobotModel

    def part(self, segment: WalkSegment) -> slice:
        """The sample range of one segment."""
        indices = np.flatnonzero(self.segment == segment)
        return slice(int(indices[0]), int(indices[-1]) + 1)


def _from_rest(duration: float, rest: np.ndarray, state: np.ndarray) -> PiecewisePolynomial:
    """Quintic in the time from rest tau on [0, duration]: value ``rest`` (dims,) with zero
    rate and acceleration at tau = 0, ``state`` (3, dims) value, rate, acceleration at tau = duration."""
    t = duration
    matrix = np.array([[t**3, t**4, t**5], [3 * t**2, 4 * t**3, 5 * t**4], [6 * t, 12 * t**2, 20 * t**3]])
    rhs = np.asarray(state, dtype=float).copy()
    rhs[0] -= rest
    coefficients = np.zeros((1, rest.shape[0], 6))
    coefficients[0, :, 0] = rest
    coefficients[0, :, 3:] = np.linalg.solve(matrix, rhs).T
    return PiecewisePolynomial(np.array([0.0, duration]), coefficients)


class WalkTrajectory:
    """The continuous complete walk for ``params``, ``walk`` on ``model`` (see the module docstring).

    Raises GaitParameterError if the gait has no instant with both feet flat
    (T_dm2 < T_dm1) or ``walk`` is out of range.
    """

    def __init__(self, params: GaitParameters, model: RobotModel, walk: WalkParameters | None = None) -> None:
        walk = WalkParameters() if walk is None else walk
        _validate(walk, params)
        self.params, self.model, self.walk = params, model, walk
        self.cycle = GaitTrajectory(params, model)
        self.entry = params.toe_roll_start_time
        """Cycle time (s) at which the start joins the cycle: T_dm2."""
        self.exit = walk.cycles * params.cycle_period + params.heel_roll_time
        """Cycle time (s) at which the stop leaves the cycle: T_dm1 after the last cycle."""
        dt = 1.0 / params.sample_rate
        self.start_feet = self._standing_feet(self.entry)
        self.stop_feet = self._standing_feet(self.exit)
        entry_hip = self.cycle.hip.evaluate(np.array([self.entry]))[:, :, 0]  # (3, 2)
        exit_hip = self.cycle.hip.evaluate(np.array([self.exit]))[:, :, 0]
        start_x = self.start_feet[0, 0, 0, 0] + walk.start_hip_ratio * params.step_length
        stop_x = self.stop_feet[0, 0, 0, 0] + walk.stop_hip_ratio * params.step_length
        if walk.standing_hip_height is not None:
            height = walk.standing_hip_height
        else:
            height = min(params.hip_height_min, *(_reachable_height(model, x, feet[0, :2, :, 0])
                                                  for x, feet in ((start_x, self.start_feet), (stop_x, self.stop_feet))))
        start_rest = np.array([start_x, height])
        stop_rest = np.array([stop_x, height])
        start_duration = _duration(walk.start_duration, entry_hip[0, 0] - start_rest[0], entry_hip[1, 0], "start")
        stop_duration = _duration(walk.stop_duration, stop_rest[0] - exit_hip[0, 0], exit_hip[1, 0], "stop")
        self.start_end = start_duration
        """Walk time (s) at which the start joins the cycle."""
        self.stop_start = start_duration + (self.exit - self.entry)
        """Walk time (s) at which the stop leaves the cycle."""
        self.sample_count = max(round((self.stop_start + stop_duration) / dt), 1) + 1
        self.end = (self.sample_count - 1) * dt
        """Walk time (s) of the final rest, on the sample grid."""
        if self.end <= self.stop_start:
            raise GaitParameterError("stop_duration", f"must be at least one sample ({dt} s), is {stop_duration}")
        self.start_hip = _from_rest(self.start_end, start_rest, entry_hip)
        """Hip (x, z) of the start in the time from rest (the walk time)."""
        self.stop_hip = _from_rest(self.end - self.stop_start, stop_rest, exit_hip * np.array([[1.0], [-1.0], [1.0]]))
        """Hip (x, z) of the stop in the time back from the final rest (the junction's rate reversed)."""

    def _standing_feet(self, cycle_time: float) -> np.ndarray:
        """Both ankles' (3, 3, 2, 1) state at ``cycle_time``, held still (both feet flat there)."""
        feet = self.cycle.evaluate_feet(np.array([cycle_time]))
        state = np.zeros((3, 3, 2, 1))
        state[0] = feet.state[0].reshape(3, 2, 1)
        return state

    def segment_of(self, times: np.ndarray) -> np.ndarray:
        """WalkSegment (N,) int8 of each walk time (s): junction instants belong to the cycles."""
        segment = np.full(times.shape, WalkSegment.CYCLES, dtype=np.int8)
        segment[times < self.start_end] = WalkSegment.START
        segment[times > self.stop_start] = WalkSegment.STOP
        return segment

    def evaluate(self, times: np.ndarray, min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE) -> CompleteWalk:
        """All coordinates and their analytic rates and accelerations at walk ``times`` (s)."""
        times = np.asarray(times, dtype=float)
        count = times.shape[0]
        segment = self.segment_of(times)
        hip = np.empty((3, 2, count))
        ankle = np.empty((3, 3, 2, count))
        phase = np.full((count, 2), FootPhase.FLAT, dtype=np.int8)
        cycles = segment == WalkSegment.CYCLES
        cycle_times = times[cycles] - self.start_end + self.entry
        hip[..., cycles] = self.cycle.hip.evaluate(cycle_times)
        feet = self.cycle.evaluate_feet(cycle_times)
        ankle[..., cycles] = feet.state.reshape(3, 3, 2, -1)
        phase[cycles] = feet.phase.reshape(2, -1).T
        for which, polynomial, feet_state, from_rest, sign in (
            (WalkSegment.START, self.start_hip, self.start_feet, times, 1.0),
            (WalkSegment.STOP, self.stop_hip, self.stop_feet, self.end - times, -1.0),
        ):
            mask = segment == which
            hip[..., mask] = polynomial(from_rest[mask])
            hip[1, :, mask] *= sign
            ankle[..., mask] = feet_state
        motion: GaitCycle = solve_motion(self.params, self.model, times, hip, ankle, phase, min_knee_angle)
        return CompleteWalk(
            time=times,
            q=motion.q,
            qd=motion.qd,
            qdd=motion.qdd,
            ankle=motion.ankle,
            ankle_d=motion.ankle_d,
            ankle_dd=motion.ankle_dd,
            knee=motion.knee,
            phase=motion.phase,
            segment=segment,
            junctions=(self.start_end, self.stop_start),
            params=self.params,
            walk=self.walk,
            model=self.model,
        )

    def sample_times(self) -> np.ndarray:
        """The walk's uniform sample times k / sample_rate, k = 0..N-1, the last the final rest (s)."""
        return np.arange(self.sample_count) * (1.0 / self.params.sample_rate)


def _reachable_height(model: RobotModel, hip_x: float, ankles: np.ndarray) -> float:
    """Highest hip (m) at ``hip_x`` from which both legs reach their ankles ``ankles`` (2 [x, z], 2 legs)
    with each knee bent at least STANDING_KNEE_BEND."""
    heights = []
    for side, leg in enumerate(model.legs):
        reach = math.sqrt(leg.thigh_length**2 + leg.shank_length**2
                          + 2.0 * leg.thigh_length * leg.shank_length * math.cos(STANDING_KNEE_BEND))
        dx = ankles[0, side] - (hip_x + leg.hip[0])
        heights.append(float(ankles[1, side] - leg.hip[1] + math.sqrt(max(reach * reach - dx * dx, 0.0))))
    return min(heights)


def _duration(given: float | None, travel: float, speed: float, which: str) -> float:
    """The weight shift's duration (s): ``given``, or 2 travel / speed for a hip ``travel``
    (m, in the walking direction) and junction hip ``speed`` (m/s)."""
    if given is not None:
        return given
    if not (travel > 0.0 and speed > 0.0):
        raise GaitParameterError(
            f"{which}_hip_ratio",
            f"the standing hip must lie {'behind' if which == 'start' else 'ahead of'} the hip at the {which} "
            f"junction for the hip to move forward; travel {travel:.6g} m at junction speed {speed:.6g} m/s",
        )
    return 2.0 * travel / speed


def _validate(walk: WalkParameters, params: GaitParameters) -> None:
    if not isinstance(walk.cycles, int) or walk.cycles < 1:
        raise GaitParameterError("cycles", f"must be an integer >= 1, is {walk.cycles!r}")
    for name in ("start_duration", "stop_duration"):
        value = getattr(walk, name)
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
            raise GaitParameterError(name, f"must be a positive duration in s, is {value!r}")
    for name in ("start_hip_ratio", "stop_hip_ratio"):
        value = getattr(walk, name)
        if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
            raise GaitParameterError(name, f"must lie in [0, 1] (rear to front ankle), is {value!r}")
    height = walk.standing_hip_height
    if height is not None and not (math.isfinite(height) and height > 0.0):
        raise GaitParameterError("standing_hip_height", f"must be a positive height in m, is {height!r}")
    if params.toe_roll_start_time < params.heel_roll_time:
        raise GaitParameterError(
            "toe_roll_start_ratio",
            "a complete walk starts and stops in a double support with both feet flat; "
            f"T_dm2 = {params.toe_roll_start_time:.6g} s precedes T_dm1 = {params.heel_roll_time:.6g} s",
        )


def plan_walk(
    params: GaitParameters,
    model: RobotModel,
    walk: WalkParameters | None = None,
    min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE,
) -> CompleteWalk:
    """Plan a complete walk sampled at ``params.sample_rate`` from rest (t = 0) to rest."""
    trajectory = WalkTrajectory(params, model, walk)
    return trajectory.evaluate(trajectory.sample_times(), min_knee_angle)
