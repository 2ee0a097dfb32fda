"""A walking pattern as the trajectory ros2_control's joint_trajectory_controller (JTC) accepts.

What a controller is sent is a complete walk (heeltoe_planner.walk): the robot starts
standing, walks whole gait cycles and stops standing, planned with the same machinery
and dynamics as the cycle.  Its six joints (URDF names of
``heeltoe_planner.robot_model.JOINT_NAMES``) are sampled uniformly: ``time (N,)`` s from
the start, positions rad, velocities rad/s, accelerations rad/s^2; the first and last
samples are exactly at rest.  So a trajectory ends with zero velocity, as the JTC by
default (``allow_nonzero_velocity_at_trajectory_end`` false) requires, because the
robot has come to a stand, not because its joints are frozen mid-stride.

Streaming: chunk ``k`` holds the walk's samples from stream time ``k * period`` to the
end of the walk, so every chunk ends standing and a stream whose publisher dies leaves
the robot finishing its walk and standing; its ``header.stamp`` is the stream start
plus the time of its first sample, so every chunk lies on the same sample grid and
replaces the rest of the one before it.  The stream ends with the walk.

:func:`controller_rejection` mirrors the JTC's own validation (Jazzy), and
:func:`sender_problems` what the JTC does not check but a sender must (NaN, Inf,
duplicate joint names).  :func:`serialised_trajectory` is a trajectory's wire form for
publishing it again and again without rclpy converting it point by point each time;
:class:`SerialisedStream` keeps a walk's stream chunks so, stamping each stream's own.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import JointTrajectory

from heeltoe_planner.robot_model import JOINT_NAMES
from heeltoe_planner.ros.messages import joint_trajectory
from heeltoe_ros.ros_time import seconds_from_duration, time_from_nanoseconds

VELOCITY_EPSILON = 1e-6
"""|velocity| (rad/s) above which the JTC counts a final point as moving."""


class ControllerTrajectoryError(ValueError):
    """A walk or a request cannot be made into a controller trajectory."""


@dataclass(frozen=True)
class JointWalk:
    """A complete walk of the six joints: ``time (N,)`` s, uniform from 0, step ``dt`` s;
    ``positions, velocities, accelerations (N, 6)`` in JOINT_NAMES order (rad, rad/s, rad/s^2),
    at rest in the first and last samples."""

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @classmethod
    def from_arrays(cls, time: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> JointWalk:
        """From a complete walk's ``time (N,)`` and ``q, qd, qdd (N, 9)`` (Eq. 8 order: joints first)."""
        time = np.asarray(time, dtype=float)
        n = time.shape[0] if time.ndim == 1 else 0
        if n < 2:
            raise ControllerTrajectoryError(f"a walk needs at least 2 samples, has {n}")
        for name, array in (("q", q), ("qd", qd), ("qdd", qdd)):
            if np.shape(array) != (n, len(JOINT_NAMES) + 3):
                raise ControllerTrajectoryError(f"{name} has shape {np.shape(array)}, expected ({n}, 9)")
        steps = np.diff(time)
        dt = float(time[-1] / (n - 1))
        if time[0] != 0.0 or not np.allclose(steps, dt, rtol=1e-6, atol=1e-12) or dt <= 0.0:
            raise ControllerTrajectoryError("walk times must be uniform from 0 and strictly increasing")
        joints = slice(0, len(JOINT_NAMES))
        for sample in (0, n - 1):
            if np.any(np.asarray(qd)[sample, joints] != 0.0) or np.any(np.asarray(qdd)[sample, joints] != 0.0):
                raise ControllerTrajectoryError(f"a complete walk is at rest at both ends; sample {sample} moves")
        return cls(time, np.asarray(q)[:, joints], np.asarray(qd)[:, joints], np.asarray(qdd)[:, joints])

    @property
    def samples(self) -> int:
        return self.time.shape[0]

    @property
    def dt(self) -> float:
        """Sample step, s."""
        return float(self.time[-1] / (self.samples - 1))


def walk_trajectory(walk: JointWalk, first_sample: int = 0) -> JointTrajectory:
    """Samples ``first_sample`` to the end of ``walk``; ``time_from_start`` counts from ``first_sample``."""
    if not 0 <= first_sample < walk.samples:
        raise ControllerTrajectoryError(f"first sample {first_sample} is outside the walk's {walk.samples} samples")
    rows = slice(first_sample, walk.samples)
    offsets = (np.arange(first_sample, walk.samples) - first_sample) * walk.dt
    return joint_trajectory(JOINT_NAMES, offsets, walk.positions[rows], walk.velocities[rows],
                            walk.accelerations[rows])


def stream_chunk(walk: JointWalk, chunk: int, period: float, stream_start_ns: int) -> JointTrajectory | None:
    """Chunk ``chunk`` (0, 1, ...) of a stream begun at ``stream_start_ns`` (ROS time, ns), or
    None once the walk is over.

    ``period`` s between chunks; ``header.stamp`` is the stream time of the chunk's first sample.
    """
    if not (math.isfinite(period) and period > 0.0):
        raise ControllerTrajectoryError(f"the stream period must be > 0 s, is {period}")
    first = math.ceil(chunk * period / walk.dt - 1e-9)
    if first >= walk.samples:
        return None
    trajectory = walk_trajectory(walk, first)
    trajectory.header.stamp = time_from_nanoseconds(stream_start_ns + round(first * walk.dt * 1e9))
    return trajectory


CDR_ENCAPSULATION = 4
"""Bytes of the CDR encapsulation header that starts a serialised ROS 2 message."""
CDR_LITTLE_ENDIAN = b"\x00\x01"
"""The encapsulation header's representation identifier of plain little-endian CDR."""
_STAMP = struct.Struct("<iI")
"""header.stamp (int32 sec, uint32 nanosec), the first field after the encapsulation header."""


def stamped(serialised: bytes, stamp_ns: int) -> bytes:
    """A serialised message whose first field is a ``std_msgs/Header`` (a JointTrajectory), with
    ``header.stamp`` set to ``stamp_ns`` (ROS time, ns) and every other byte as it was."""
    if serialised[:2] != CDR_LITTLE_ENDIAN:
        raise ControllerTrajectoryError(f"not little-endian CDR: encapsulation {serialised[:CDR_ENCAPSULATION]!r}")
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    buffer = bytearray(serialised)
    _STAMP.pack_into(buffer, CDR_ENCAPSULATION, sec, nanosec)
    return bytes(buffer)


class SerialisedStream:
    """The chunks of streams of one walk at one period (s), each made, checked by ``check``
    (raising ``ControllerTrajectoryError`` for a chunk not to send) and serialised once, on
    its first use; later streams of the walk reuse the bytes, only their stamps differ."""

    def __init__(self, walk: JointWalk, period: float, check: Callable[[JointTrajectory], None]) -> None:
        self.walk, self.period, self.check = walk, period, check
        self._chunks: dict[int, tuple[int, bytes]] = {}
        """chunk -> (its first sample's time from the stream start in ns, its bytes stamped with that)."""

    def chunk(self, chunk: int, stream_start_ns: int) -> bytes | None:
        """``stream_chunk(walk, chunk, period, stream_start_ns)`` serialised, or None once the walk is over."""
        known = self._chunks.get(chunk)
        if known is None:
            trajectory = stream_chunk(self.walk, chunk, self.period, 0)
            if trajectory is None:
                return None
            self.check(trajectory)
            offset_ns = trajectory.header.stamp.sec * 1_000_000_000 + trajectory.header.stamp.nanosec
            known = self._chunks[chunk] = (offset_ns, serialised_trajectory(trajectory))
        offset_ns, serialised = known
        return stamped(serialised, stream_start_ns + offset_ns)


def cdr_length(trajectory: JointTrajectory) -> int:
    """Bytes of ``trajectory`` in plain little-endian CDR (XCDR1) as rmw_fastrtps encodes it:
    each primitive aligned to its size from the end of the encapsulation header, a string
    or sequence preceded by its uint32 length, the elements of an empty sequence not aligned."""

    def aligned(offset: int, size: int) -> int:
        return offset + -offset % size

    def after_string(offset: int, text: str) -> int:
        return aligned(offset, 4) + 4 + len(text.encode()) + 1

    offset = after_string(8, trajectory.header.frame_id)  # after header.stamp (int32 sec, uint32 nanosec)
    offset = aligned(offset, 4) + 4
    for name in trajectory.joint_names:
        offset = after_string(offset, name)
    offset = aligned(offset, 4) + 4
    for point in trajectory.points:
        for values in (point.positions, point.velocities, point.accelerations, point.effort):
            offset = aligned(offset, 4) + 4
            if len(values):
                offset = aligned(offset, 8) + 8 * len(values)
        offset = aligned(offset, 4) + 8  # time_from_start: int32 sec, uint32 nanosec
    return CDR_ENCAPSULATION + offset


def serialised_trajectory(trajectory: JointTrajectory) -> bytes:
    """``trajectory`` serialised exactly as a publisher sends it, for ``Publisher.publish`` to send as is.

    rclpy's ``serialize_message`` returns as many bytes as rmw_fastrtps estimated, which for a
    JointTrajectory is more than the encoding (by 11956 bytes, 8 per point, for a 1495-point
    walk), the rest being uninitialised memory; published so, a strict reader such as rosbags
    refuses the message.  So the bytes are cut to the encoding's length.
    """
    serialised = serialize_message(trajectory)
    length = cdr_length(trajectory)
    if length > len(serialised):
        raise ControllerTrajectoryError(f"the trajectory's CDR encoding is {len(serialised)} bytes, fewer than the "
                                        f"{length} its fields need")
    return serialised[:length]


def controller_rejection(trajectory: JointTrajectory, controller_joints: tuple[str, ...] = JOINT_NAMES, *,
                         allow_partial_joints_goal: bool = False,
                         allow_nonzero_velocity_at_trajectory_end: bool = False,
                         has_effort_command_interface: bool = False) -> str:
    """Why the JTC would reject ``trajectory`` ('' if it would accept it).

    The rules of joint_trajectory_controller's ``validate_trajectory_msg`` (Jazzy):
    joint count equal to the controller's (unless partial goals are allowed), non-empty
    ``joint_names`` and ``points``, only known joint names, ``time_from_start`` strictly
    increasing, ``positions`` of the joint count, ``velocities`` and ``accelerations``
    empty or of the joint count, no ``effort`` without an effort command interface, and
    (unless allowed) zero final velocity. Like the JTC, NaN passes every rule here.
    """
    names = list(trajectory.joint_names)
    if not names:
        return "empty joint_names"
    if not trajectory.points:
        return "empty points"
    if len(names) != len(controller_joints) and not allow_partial_joints_goal:
        return f"{len(names)} joints given, the controller has {len(controller_joints)}"
    unknown = [name for name in names if name not in controller_joints]
    if unknown:
        return f"unknown joints {unknown}"
    previous = -math.inf
    for index, point in enumerate(trajectory.points):
        moment = seconds_from_duration(point.time_from_start)
        if index > 0 and not moment > previous:
            return f"time_from_start not strictly increasing at point {index}"
        previous = moment
        if len(point.positions) != len(names):
            return f"point {index}: {len(point.positions)} positions for {len(names)} joints"
        for field in ("velocities", "accelerations"):
            size = len(getattr(point, field))
            if size not in (0, len(names)):
                return f"point {index}: {size} {field} for {len(names)} joints"
        if len(point.effort) and not has_effort_command_interface:
            return f"point {index}: effort given but the controller has no effort command interface"
    final = trajectory.points[-1].velocities
    if not allow_nonzero_velocity_at_trajectory_end and any(abs(v) > VELOCITY_EPSILON for v in final):
        return "the last point has non-zero velocity"
    return ""


def sender_problems(trajectory: JointTrajectory) -> str:
    """What the JTC lets through but a sender must refuse: duplicate names, NaN or Inf ('' if none)."""
    names = list(trajectory.joint_names)
    if len(set(names)) != len(names):
        return "duplicate joint names"
    for index, point in enumerate(trajectory.points):
        for field in ("positions", "velocities", "accelerations", "effort"):
            if not all(math.isfinite(value) for value in getattr(point, field)):
                return f"point {index}: non-finite {field}"
    return ""
