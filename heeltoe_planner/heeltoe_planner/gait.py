"""Offline walking-pattern generation (Section 2): plan one periodic gait cycle.

``plan_cycle(params, model)`` samples one period [0, 2*T_c) uniformly (see
docs/conventions.md, "A planned cycle").  ``GaitTrajectory`` evaluates the same
continuous motion at any times, e.g. for finite differences or knot checks; beyond one
period the gait repeats, advanced by 2*D_c per cycle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from heeltoe_planner.errors import GaitParameterError, GaitPlanningError, InverseKinematicsError
from heeltoe_planner.foot_trajectory import FootInterpolation, FootMotion, FootTrajectory, evaluate_feet
from heeltoe_planner.gait_parameters import GaitParameters, validate
from heeltoe_planner.hip_trajectory import HipTrajectory, evaluate_hips
from heeltoe_planner.inverse_kinematics import DEFAULT_MIN_KNEE_ANGLE, leg_motion, raise_first_failure
from heeltoe_planner.kinematics import rotate
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import RobotModel
from heeltoe_planner.sample_kernels import foot_clock
from heeltoe_planner.splines import SystemSolver, solve_system

__all__ = [
    "GaitCycle",
    "GaitParameterError",
    "GaitPlanningError",
    "GaitTrajectory",
    "InverseKinematicsError",
    "PlannedSamples",
    "minimum_foot_height",
    "plan_cycle",
    "plan_cycles",
    "solve_motion",
]


@dataclass(frozen=True, eq=False)
class PlannedSamples:
    """Samples of a planned motion (SI units, world frame REP 103).

    ``time`` (N,) s; ``q, qd, qdd`` (N, 9) in Eq. 8's order; ``ankle, ankle_d,
    ankle_dd`` (N, 2, 3) per side (0 right, 1 left) ankle x, z, foot pitch; ``knee``
    (N, 2, 2) world knee x, z; ``phase`` (N, 2) int8 FootPhase per side.
    """

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    ankle: np.ndarray
    ankle_d: np.ndarray
    ankle_dd: np.ndarray
    knee: np.ndarray
    phase: np.ndarray


@dataclass(frozen=True, eq=False)
class GaitCycle(PlannedSamples):
    """The samples of a planned gait cycle of ``params`` on ``model``; from ``plan_cycle`` the
    times are uniform over [0, 2*T_c)."""

    params: GaitParameters
    model: RobotModel


class GaitTrajectory:
    """The continuous planned motion of hip, feet and joints for ``params`` on ``model``.

    ``interpolation`` selects the feet's curves between the paper's knots (default: the
    planner's original); ``spline_solver`` solves the splines' linear systems
    (``splines.SystemSolver``).  Raises GaitParameterError if ``validate`` rejects the parameters.
    """

    def __init__(self, params: GaitParameters, model: RobotModel,
                 interpolation: FootInterpolation = FootInterpolation(),
                 spline_solver: SystemSolver = solve_system) -> None:
        validate(params, model)
        self.params = params
        self.model = model
        self.hip = HipTrajectory(params, spline_solver)
        right = FootTrajectory(params, model.right, interpolation, spline_solver)
        left = right if alike_feet(model) else FootTrajectory(params, model.left, interpolation, spline_solver)
        self.feet = (right, left)
        """Right and left foot motions (one shared object when the feet are alike)."""

    def evaluate(self, times: np.ndarray, min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE) -> GaitCycle:
        """All coordinates, their analytic rates and accelerations at ``times`` (s), any order.

        Raises InverseKinematicsError (side, sample index into ``times``, time, amount)
        for the earliest sample at which a leg cannot reach its ankle or its knee angle
        would fall below ``min_knee_angle`` (rad).
        """
        return _planned(evaluate_trajectories([self], [np.asarray(times, dtype=float)], min_knee_angle)[0])

    def evaluate_feet(self, times: np.ndarray) -> FootMotion:
        """Both feet at ``times``, right then left stacked along the sample axis (2N)."""
        return _feet_at([self], [np.asarray(times, dtype=float)])

    def sample_times(self) -> np.ndarray:
        """The uniform sample times of one cycle: k * 2*T_c / N, k = 0..N-1 (s)."""
        count = self.params.sample_count
        return np.arange(count) * (self.params.cycle_period / count)


def alike_feet(model: RobotModel) -> bool:
    """Whether both feet have the same sole, toe and heel points, and so the same motion."""
    return all(getattr(model.left, name) == getattr(model.right, name) for name in ("sole", "toe", "heel"))


def alike_legs(model: RobotModel) -> bool:
    """Whether both legs have the same links, joints and foot points (a robot symmetric about
    its sagittal plane): then the left step of a planned cycle is the right step's motion one
    step period later with the legs swapped and D_c ahead, and so are its dynamics."""
    return model.left == model.right


MIRRORED_JOINTS = np.array([3, 4, 5, 0, 1, 2, 6, 7, 8])
"""Eq. 8's coordinates with the legs swapped: q[:, MIRRORED_JOINTS] puts each leg's joints where the other's were."""


def with_mirrored_step(first: GaitCycle, times: np.ndarray) -> GaitCycle:
    """The cycle at ``times`` (2n,) (s) from the samples ``first`` of its first n: sample k + n is
    sample k with the legs swapped (``MIRRORED_JOINTS``) and every world x (hip, ankles, knees)
    D_c ahead, the left foot's motion being the right's one step period later (``alike_legs``,
    ``foot_clock``); rates, accelerations, heights and pitches are equal.  The trajectory at
    those times gives the same to rounding, but for a sample on a phase boundary (to
    rounding), whose phase its time's rounding would choose: here it is the phase the other
    foot had at that instant of the first step."""
    shift, count = first.params.step_length, first.q.shape[0]
    coordinates = np.empty((3, 2 * count, 9))  # [q, qd, qdd], as gait_cycle's arrays
    coordinates[:, :count] = first.q, first.qd, first.qdd
    coordinates[:, count:] = coordinates[:, :count, MIRRORED_JOINTS]
    coordinates[0, count:, 6] += shift
    ankle = np.empty((3, 2 * count, 2, 3))  # [position, rate, acceleration] x sample x side x [x, z, pitch]
    ankle[:, :count] = first.ankle, first.ankle_d, first.ankle_dd
    ankle[:, count:] = ankle[:, :count, ::-1]
    ankle[0, count:, :, 0] += shift
    knee = np.empty((2 * count, 2, 2))
    knee[:count] = first.knee
    knee[count:] = first.knee[:, ::-1]
    knee[count:, :, 0] += shift
    phase = np.empty((2 * count, 2), dtype=np.int8)
    phase[:count] = first.phase
    phase[count:] = first.phase[:, ::-1]
    return GaitCycle(time=times, q=coordinates[0], qd=coordinates[1], qdd=coordinates[2], ankle=ankle[0],
                     ankle_d=ankle[1], ankle_dd=ankle[2], knee=knee, phase=phase, params=first.params,
                     model=first.model)


def computed_times(model: RobotModel, times: np.ndarray) -> np.ndarray:
    """The leading part of a cycle's uniform sample ``times`` (an even number of them,
    ``GaitParameters.sample_count``) that planning computes: the first step's when the legs
    are alike (the rest is ``with_mirrored_step``), else all."""
    return times[: times.shape[0] // 2] if alike_legs(model) else times


def whole_cycle(planned: GaitCycle, times: np.ndarray) -> GaitCycle:
    """The cycle at all of ``times`` from its samples ``planned`` at their ``computed_times``:
    those, or those and the second step mirrored from them (``with_mirrored_step``)."""
    return planned if planned.time.shape[0] == times.shape[0] else with_mirrored_step(planned, times)


def gait_cycle(params: GaitParameters, model: RobotModel, times: np.ndarray, coordinates: np.ndarray,
               ankle: np.ndarray, phase: np.ndarray, knee: np.ndarray) -> GaitCycle:
    """A GaitCycle from sample arrays: ``coordinates`` (3, N, 9) [q, qd, qdd]; ``ankle``
    (3, 3, 2, N) [order] x [x, z, pitch] x side; ``phase`` (N, 2); ``knee`` (2, 2, N) [x, z] x side."""
    ankle_by_sample = ankle.transpose(0, 3, 2, 1)
    return GaitCycle(
        time=times,
        q=coordinates[0],
        qd=coordinates[1],
        qdd=coordinates[2],
        ankle=ankle_by_sample[0],
        ankle_d=ankle_by_sample[1],
        ankle_dd=ankle_by_sample[2],
        knee=knee.transpose(2, 1, 0),
        phase=np.asarray(phase, dtype=np.int8),
        params=params,
        model=model,
    )


def solve_motion(
    params: GaitParameters,
    model: RobotModel,
    times: np.ndarray,
    hip: np.ndarray,
    ankle: np.ndarray,
    phase: np.ndarray,
    min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE,
) -> GaitCycle:
    """The samples of a motion given by its hip and ankle paths, the joints by inverse kinematics.

    ``hip`` (3, 2, N): [position, velocity, acceleration] x world [x, z] of the hip (m, s);
    ``ankle`` (3, 3, 2, N): the same for [x, z, foot pitch] x [right, left]; ``phase``
    (N, 2) FootPhase per side.  The trunk stays upright.  Raises InverseKinematicsError
    as ``GaitTrajectory.evaluate`` does.
    """
    return _planned(_solve_motions([params], model, [times], hip, ankle, phase, min_knee_angle)[0])


def _solve_motions(params: Sequence[GaitParameters], model: RobotModel, times: Sequence[np.ndarray], hip: np.ndarray,
                   ankle: np.ndarray, phase: np.ndarray, min_knee_angle: float
                   ) -> list[GaitCycle | InverseKinematicsError]:
    """``solve_motion`` of several motions in one numpy pass: ``hip``, ``ankle`` and ``phase`` hold
    their samples one after another (the motion of ``params[k]`` at ``times[k]``); each gets its
    GaitCycle or the InverseKinematicsError ``solve_motion`` raises for it."""
    count = hip.shape[-1]
    hip_joints = np.empty((3, 2, 2, count))
    hip_joints[:] = hip[:, :, None, :]
    hip_joints[0] += np.array([leg.hip for leg in model.legs]).T[:, :, None]
    joints, shortfalls = leg_motion(model.legs, hip_joints, ankle, min_knee_angle)
    coordinates = np.zeros((3, count, 9))
    by_leg = coordinates.reshape(3, count, 3, 3)  # [order, sample, right/left/base, 3]
    by_leg[:, :, :2] = joints.motion.transpose(0, 3, 2, 1)
    by_leg[:, :, 2, :2] = hip.transpose(0, 2, 1)
    outcomes: list[GaitCycle | InverseKinematicsError] = []
    start = 0
    for gait, at in zip(params, times):
        part = slice(start, start + at.shape[0])
        start = part.stop
        try:
            raise_first_failure(at, **{kind: amount[:, part] for kind, amount in shortfalls.items()})
        except InverseKinematicsError as error:
            outcomes.append(error)
            continue
        outcomes.append(gait_cycle(gait, model, at, coordinates[:, part], ankle[..., part], phase[part],
                                   joints.knee[..., part]))
    return outcomes


def evaluate_trajectories(trajectories: Sequence[GaitTrajectory], times: Sequence[np.ndarray],
                          min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE) -> list[GaitCycle | InverseKinematicsError]:
    """``GaitTrajectory.evaluate`` of several trajectories of one robot model, each at its own float
    ``times``, in one numpy pass over all their samples: each gets its GaitCycle (the same numbers
    as evaluating it alone) or the InverseKinematicsError that would raise."""
    total = sum(at.shape[0] for at in times)
    feet = _feet_at(trajectories, times)
    hip = evaluate_hips([trajectory.hip for trajectory in trajectories], times)
    return _solve_motions([trajectory.params for trajectory in trajectories], trajectories[0].model, times, hip,
                          feet.state.reshape(3, 3, 2, total), feet.phase.reshape(2, total).T, min_knee_angle)


def _feet_at(trajectories: Sequence[GaitTrajectory], times: Sequence[np.ndarray]) -> FootMotion:
    """Both feet of each trajectory at its ``times``: the right feet's samples of every trajectory
    in turn, then the left feet's, along the sample axis."""
    feet, local, x_offset = [], [], []
    for side in (0, 1):
        for trajectory, at in zip(trajectories, times):
            clock = foot_clock(at, side, trajectory.params.step_period, trajectory.params.step_length)
            feet.append(trajectory.feet[side])
            local.append(clock[0])
            x_offset.append(clock[1])
    return evaluate_feet(feet, local, x_offset)


def _planned(outcome: GaitCycle | InverseKinematicsError) -> GaitCycle:
    """The cycle, or raise its error."""
    if isinstance(outcome, InverseKinematicsError):
        raise outcome
    return outcome


def plan_cycle(
    params: GaitParameters, model: RobotModel, min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE,
    interpolation: FootInterpolation = FootInterpolation(),
) -> GaitCycle:
    """Plan one gait cycle sampled at ``params.sample_rate`` (docs/conventions.md), the feet
    interpolated between their knots as ``interpolation`` says; on a robot whose legs are alike
    the second step is the first's mirrored (``computed_times``, ``with_mirrored_step``)."""
    trajectory = GaitTrajectory(params, model, interpolation)
    times = trajectory.sample_times()
    return whole_cycle(trajectory.evaluate(computed_times(model, times), min_knee_angle), times)


PLANNING_BLOCK_SAMPLES = 20_000
"""Samples ``plan_cycles`` computes in one numpy pass at most (a longer cycle alone): planning
peaks at ~1.1 kB per sample, so a pass stays near 20 MB whatever the batch."""


def plan_cycles(
    params: Sequence[GaitParameters], model: RobotModel, min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE,
    interpolation: FootInterpolation = FootInterpolation(),
) -> list[GaitCycle | GaitPlanningError]:
    """``plan_cycle`` of each gait, the samples of consecutive gaits computed in one numpy pass
    (up to PLANNING_BLOCK_SAMPLES samples): each gait gets the cycle ``plan_cycle`` returns for
    it, number for number, or the GaitPlanningError it raises.  One numpy call then serves
    many gaits, where planning one 200 Hz cycle at a time spends about half its time in the
    calls' own overhead."""
    outcomes: dict[int, GaitCycle | GaitPlanningError] = {}
    blocks: list[list[tuple[int, GaitTrajectory, np.ndarray]]] = [[]]  # index, trajectory, its sample times
    samples = 0
    for index, gait in enumerate(params):
        try:
            trajectory = GaitTrajectory(gait, model, interpolation)
        except GaitPlanningError as error:
            outcomes[index] = error
            continue
        if blocks[-1] and samples + gait.sample_count > PLANNING_BLOCK_SAMPLES:
            blocks.append([])
            samples = 0
        blocks[-1].append((index, trajectory, trajectory.sample_times()))
        samples += gait.sample_count
    for block in blocks:
        if block:
            planned = evaluate_trajectories([trajectory for _, trajectory, _ in block],
                                            [computed_times(model, times) for _, _, times in block], min_knee_angle)
            outcomes.update((index, outcome if isinstance(outcome, GaitPlanningError) else whole_cycle(outcome, times))
                            for (index, _, times), outcome in zip(block, planned))
    return [outcomes[index] for index in range(len(params))]


def minimum_foot_height(cycle: GaitCycle, phase: FootPhase | None = None) -> float:
    """Lowest height (m) of any foot's sole, toe or heel point over the cycle's samples.

    With ``phase`` given, only samples where that foot is in that phase count (e.g.
    SWING for the swing clearance); negative means a foot point below the ground, which
    the planner reports rather than rejects.  Returns +inf if no sample qualifies.
    """
    lowest = np.inf
    for index, leg in enumerate(cycle.model.legs):
        pose = cycle.ankle[:, index, :]
        if phase is not None:
            pose = pose[cycle.phase[:, index] == phase]
        if pose.shape[0] == 0:
            continue
        for point in (leg.sole, leg.toe, leg.heel):
            heights = pose[:, 1] + rotate(pose[:, 2], point)[1]
            lowest = min(lowest, float(heights.min()))
    return lowest
