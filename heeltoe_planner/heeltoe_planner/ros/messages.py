"""Conversions between heeltoe's arrays and its ROS messages (used by every node).

The numerical core never imports this module; nodes use it to turn messages into
arrays and back.  A pattern's samples travel either as two trajectory_msgs/JointTrajectory
(GaitPattern: the six joints, URDF names, and the floating base, hip_x, hip_z in m, world
frame, trunk_pitch in rad, with the same time_from_start) or packed as one SampledCycle of
row-major float64 arrays, which rclpy converts by copying bytes where a trajectory costs it
one Python object per point.  ``unpacked_pattern`` turns the packed form into the trajectory
form; ``motion_from_message`` and ``motion_from_sampled_message`` read either into arrays.
"""

from __future__ import annotations

import array
import dataclasses
from dataclasses import dataclass

import numpy as np
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from heeltoe_msgs.msg import GaitParameters as GaitParametersMsg
from heeltoe_msgs.msg import GaitPattern, SampledCycle
from heeltoe_planner.gait import GaitCycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import BASE_COORDINATES, JOINT_NAMES
from heeltoe_ros.ros_time import duration_from_seconds, seconds_from_duration

WORLD_FRAME = "world"
"""frame_id of the base trajectory: the fixed ground frame, REP 103."""

COORDINATES: tuple[str, ...] = JOINT_NAMES + BASE_COORDINATES
"""The nine columns of q, qd, qdd (Eq. 8's order)."""


class PatternMessageError(ValueError):
    """A GaitPattern message cannot be turned into a consistent sampled cycle."""


def float64_field(values: np.ndarray) -> array.array:
    """A float64[] message field holding ``values`` flattened row-major.

    Built by one copy of the bytes: handed a numpy array, the generated message setter
    would convert it element by element (0.5 ms for a 200 Hz cycle's positions).
    """
    field = array.array("d")
    # ndarray has the buffer protocol; numpy declares __buffer__ only for Python >= 3.12
    field.frombytes(memoryview(np.ascontiguousarray(values, dtype=np.float64)).cast("B"))  # type: ignore[arg-type]
    return field


def parameters_to_message(params: GaitParameters) -> GaitParametersMsg:
    """GaitParameters (SI) to its message, field by field."""
    return GaitParametersMsg(**{f.name: float(getattr(params, f.name)) for f in dataclasses.fields(params)})


def parameters_from_message(message: GaitParametersMsg) -> GaitParameters:
    """The message's fields as GaitParameters (not validated: the planner validates)."""
    return GaitParameters(**{f.name: float(getattr(message, f.name)) for f in dataclasses.fields(GaitParameters)})


def joint_trajectory(names: tuple[str, ...], time: np.ndarray, positions: np.ndarray,
                     velocities: np.ndarray, accelerations: np.ndarray,
                     frame_id: str = "") -> JointTrajectory:
    """A JointTrajectory with one point per row (time s; columns in ``names`` order)."""
    trajectory = JointTrajectory(joint_names=list(names))
    trajectory.header.frame_id = frame_id
    trajectory.points = [
        JointTrajectoryPoint(positions=p.tolist(), velocities=v.tolist(), accelerations=a.tolist(),
                             time_from_start=duration_from_seconds(t))
        for t, p, v, a in zip(time, positions, velocities, accelerations)
    ]
    return trajectory


def samples_to_message(time: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, phase: np.ndarray,
                       model_fingerprint: str, parameters: GaitParametersMsg | None = None,
                       objective: str = "") -> GaitPattern:
    """Sampled motion as a GaitPattern (metrics left unset: feasible=false until scored).

    ``time`` (N,) s from the cycle start; ``q, qd, qdd`` (N, 9) in Eq. 8's order (the six
    joints in rad, then hip_x, hip_z in m, world frame, and trunk_pitch in rad, with their
    rates); ``phase`` (N, 2) FootPhase per side (0 right, 1 left).
    """
    pattern = GaitPattern()
    if parameters is not None:
        pattern.parameters = parameters
    joints, base = slice(0, 6), slice(6, 9)
    pattern.joint_trajectory = joint_trajectory(JOINT_NAMES, time, q[:, joints], qd[:, joints], qdd[:, joints])
    pattern.base_trajectory = joint_trajectory(
        BASE_COORDINATES, time, q[:, base], qd[:, base], qdd[:, base], WORLD_FRAME)
    pattern.right_foot_phase = np.asarray(phase[:, 0]).astype(np.uint8).tobytes()
    pattern.left_foot_phase = np.asarray(phase[:, 1]).astype(np.uint8).tobytes()
    pattern.robot_model_fingerprint = model_fingerprint
    pattern.objective = objective
    return pattern


def cycle_to_message(cycle: GaitCycle, objective: str = "") -> GaitPattern:
    """A planned cycle as a GaitPattern (metrics left unset: feasible=false until scored)."""
    return samples_to_message(cycle.time, cycle.q, cycle.qd, cycle.qdd, cycle.phase, cycle.model.fingerprint,
                              parameters_to_message(cycle.params), objective)


@dataclass(frozen=True)
class SampledMotion:
    """What the dynamics needs from a pattern: times (N,) s, q/qd/qdd (N, 9), phase (N, 2)."""

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    phase: np.ndarray


def motion_from_message(pattern: GaitPattern, minimum_samples: int = 3) -> SampledMotion:
    """Read a GaitPattern's samples, refusing anything malformed with a specific reason.

    Checked: the six URDF joints and three base coordinates each present exactly once
    (any order), equal sample counts, strictly increasing times, finite values,
    positions, velocities and accelerations all present, and foot phases of the same
    length with known values.
    """
    time, joints = _trajectory_arrays(pattern.joint_trajectory, JOINT_NAMES, "joint_trajectory", minimum_samples)
    base_time, base = _trajectory_arrays(pattern.base_trajectory, BASE_COORDINATES, "base_trajectory",
                                         minimum_samples)
    if base_time.shape != time.shape or not np.allclose(base_time, time, rtol=0.0, atol=1e-9):
        raise PatternMessageError("base_trajectory and joint_trajectory must share their sample times")
    q, qd, qdd = (np.concatenate([j, b], axis=1) for j, b in zip(joints, base))
    return SampledMotion(time=time, q=q, qd=qd, qdd=qdd, phase=_phases(pattern, time.shape[0]))


def samples_to_sampled_message(time: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                               phase: np.ndarray, model_fingerprint: str) -> SampledCycle:
    """Sampled motion (as for ``samples_to_message``) as the compact SampledCycle, columns in COORDINATES order."""
    return SampledCycle(
        coordinate_names=list(COORDINATES), time=float64_field(time), positions=float64_field(q),
        velocities=float64_field(qd), accelerations=float64_field(qdd),
        right_foot_phase=np.asarray(phase[:, 0]).astype(np.uint8).tobytes(),
        left_foot_phase=np.asarray(phase[:, 1]).astype(np.uint8).tobytes(),
        robot_model_fingerprint=model_fingerprint)


def cycle_to_sampled_message(cycle: GaitCycle) -> SampledCycle:
    """A planned cycle as the compact SampledCycle of the batch services."""
    return samples_to_sampled_message(cycle.time, cycle.q, cycle.qd, cycle.qdd, cycle.phase, cycle.model.fingerprint)


def unpacked_pattern(pattern: GaitPattern, samples: SampledCycle) -> GaitPattern:
    """A packed get_pattern answer (``pattern`` without its samples, ``samples`` holding them) as the
    GaitPattern the same request without ``packed`` is answered with: the samples in its two
    trajectories and foot phases.  PatternMessageError if ``samples`` is malformed."""
    motion = motion_from_sampled_message(samples)
    unpacked = samples_to_message(motion.time, motion.q, motion.qd, motion.qdd, motion.phase,
                                  pattern.robot_model_fingerprint, pattern.parameters, pattern.objective)
    unpacked.metrics = pattern.metrics
    return unpacked


def motion_from_sampled_message(cycle: SampledCycle, minimum_samples: int = 3) -> SampledMotion:
    """Read a SampledCycle, with the same checks as ``motion_from_message``."""
    names = list(cycle.coordinate_names)
    _check_names(names, COORDINATES, "coordinate_names")
    time = np.asarray(cycle.time, dtype=float)
    if time.shape[0] < minimum_samples:
        raise PatternMessageError(f"time: {time.shape[0]} samples, at least {minimum_samples} needed")
    _finite(time, "time")
    order = [names.index(name) for name in COORDINATES]
    arrays = []
    for attribute in ("positions", "velocities", "accelerations"):
        values = np.asarray(getattr(cycle, attribute), dtype=float)
        if values.shape != (time.shape[0] * len(names),):
            raise PatternMessageError(f"{attribute}: {values.shape[0]} values for {time.shape[0]} samples "
                                      f"of {len(names)} coordinates")
        rows = _finite(values.reshape(time.shape[0], len(names)), attribute)
        arrays.append(rows if names == list(COORDINATES) else rows[:, order])  # columns in order: no copy
    _check_increasing(time, "time")
    return SampledMotion(time=time, q=arrays[0], qd=arrays[1], qdd=arrays[2], phase=_phases(cycle, time.shape[0]))


def _check_names(names: list[str], expected: tuple[str, ...], field: str) -> None:
    unknown = sorted(set(names) - set(expected))
    missing = [name for name in expected if name not in names]
    if unknown or missing or len(names) != len(expected):
        detail = []
        if unknown:
            detail.append(f"unknown joints {unknown}")
        if missing:
            detail.append(f"missing joints {missing}")
        if len(names) != len(set(names)):
            detail.append("duplicate joint names")
        raise PatternMessageError(f"{field}: " + ", ".join(detail))


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    if not np.isfinite(values).all():
        row = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise PatternMessageError(f"non-finite {what} at sample {row}")
    return values


def _check_increasing(time: np.ndarray, field: str) -> None:
    steps = np.diff(time)
    if np.any(steps <= 0.0):
        row = int(np.argmax(steps <= 0.0)) + 1
        raise PatternMessageError(f"{field} not strictly increasing at sample {row}")


_LAST_PHASE = max(FootPhase)


def _phases(message: GaitPattern | SampledCycle, count: int) -> np.ndarray:
    """(N, 2) int8 foot phases of a message, checked for length and known values."""
    phases = np.empty((count, 2), dtype=np.int8)
    for column, side in enumerate(("right", "left")):
        raw = np.frombuffer(getattr(message, f"{side}_foot_phase"), dtype=np.uint8)  # array.array or bytes
        if raw.shape[0] != count:
            raise PatternMessageError(f"{side}_foot_phase has {raw.shape[0]} entries for {count} samples")
        if raw.size and raw.max() > _LAST_PHASE:
            raise PatternMessageError(f"{side}_foot_phase holds unknown phase {int(raw.max())}")
        phases[:, column] = raw
    return phases


def _trajectory_arrays(trajectory: JointTrajectory, expected: tuple[str, ...], field: str,
                       minimum_samples: int) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    names = list(trajectory.joint_names)
    _check_names(names, expected, field)
    points = trajectory.points
    if len(points) < minimum_samples:
        raise PatternMessageError(f"{field}: {len(points)} samples, at least {minimum_samples} needed")
    order = [names.index(name) for name in expected]
    arrays = []
    for attribute in ("positions", "velocities", "accelerations"):
        try:
            values = np.array([getattr(point, attribute) for point in points], dtype=float)
        except ValueError as error:
            raise PatternMessageError(f"{field}: {attribute} have differing lengths") from error
        if values.shape != (len(points), len(expected)):
            raise PatternMessageError(f"{field}: every point needs {len(expected)} {attribute}")
        arrays.append(_finite(values, f"{attribute} in {field}")[:, order])
    time = np.array([seconds_from_duration(point.time_from_start) for point in points])
    _check_increasing(time, f"{field}: time_from_start")
    return time, (arrays[0], arrays[1], arrays[2])
