"""ROS 2 node publishing torques, ground reactions and ZMP of planned gaits.

Subscribes to the planner's ``planned_gait`` (heeltoe_msgs/GaitPattern, transient
local) and plays each plan back sample by sample, paced in ROS time: sample k is
published when the node's clock reaches ``start + t_k / playback_rate`` and stamped
with that time (``start`` is the clock when the plan arrived, or just after the last
published sample, so stamps increase strictly from plan to plan; the node clock
follows ``/clock`` with ``use_sim_time``).  Per sample: ``joint_states``
(sensor_msgs/JointState: position rad, velocity rad/s, effort N m),
``right_foot_wrench`` / ``left_foot_wrench`` (geometry_msgs/WrenchStamped in the
``{side}_sole`` frame), ``zmp`` / ``zmp_kinematic`` (geometry_msgs/PointStamped in
``world``) and ``walk_markers`` (visualization_msgs/MarkerArray in ``world``: stick
figure, ZMP, support interval).  ``robot_description`` (std_msgs/String, transient
local) carries the URDF, as robot_state_publisher publishes it.  A new plan replaces
the one playing.  Service ``compute_dynamics`` (heeltoe_msgs/ComputeDynamics) answers
whole cycles in one message.

Publishing never takes the node down: the per-sample publishers keep a bounded
history (SAMPLE_QOS), and a failed publish (e.g. a reliable subscriber that takes
nothing) is counted and logged at most every few seconds.  Playback runs in its own
callback group, so services are answered while a plan plays.
A ``compute_dynamics`` batch beyond ``max_cycles_per_batch`` or ``max_samples_per_batch``
is refused with the reason before any cycle is read.
Parameters: PARAMETERS below; defaults in config/dynamics.yaml.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy._rclpy_pybind11 import RCLError
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from heeltoe_dynamics.contacts import SPLITS, Split
from heeltoe_dynamics.dynamics import DynamicsResult, compute_dynamics_from_arrays, wrench_in_sole_frame
from heeltoe_dynamics.ros.result_message import result_to_message
from heeltoe_dynamics.ros.walk_markers import WalkGeometry, walk_markers
from heeltoe_msgs.msg import DynamicsResult as DynamicsResultMsg
from heeltoe_msgs.msg import GaitPattern, SampledCycle
from heeltoe_msgs.srv import ComputeDynamics
from heeltoe_planner.errors import quoted
from heeltoe_planner.robot_model import (
    JOINT_NAMES,
    SIDES,
    RobotModel,
    RobotModelError,
    default_urdf_path,
    load_robot_model,
)
from heeltoe_planner.ros.messages import (
    COORDINATES,
    WORLD_FRAME,
    PatternMessageError,
    SampledMotion,
    motion_from_message,
    motion_from_sampled_message,
)
from heeltoe_ros.choices import choice_list
from heeltoe_ros.node_main import run_node
from heeltoe_ros.node_parameters import NodeSettings, ParameterSpec
from heeltoe_ros.process_memory import retain_freed_memory
from heeltoe_ros.qos import LATEST_PLAN_QOS, ROBOT_DESCRIPTION_QOS, SAMPLE_QOS
from heeltoe_ros.ros_time import time_from_nanoseconds

MAX_SAMPLES_PER_TICK = 4
"""A late playback tick catches up by at most this many samples per topic, well inside a
default subscriber's queue (depth 10; 5 for the sensor-data profile)."""

PUBLISH_FAILURE_LOG_PERIOD = 5.0
"""s between log lines about failed publishes."""

PARAMETERS = (
    ParameterSpec("urdf_path", str, "robot URDF file; empty: the SURENA III planar URDF shipped with heeltoe_planner"),
    ParameterSpec("plan_topic", str, "planned gaits to play back (heeltoe_msgs/GaitPattern from the planner node)"),
    ParameterSpec("double_support_split", str, "default double-support force split: Eq. 14's pseudoinverse or "
                  "constrained (Fz >= 0, friction, CoP under the foot)", choices=SPLITS, read_only=False),
    ParameterSpec("friction_coefficient", float, "Coulomb friction coefficient of the constrained split",
                  above=0.0, read_only=False),
    ParameterSpec("rate_consistency_tolerance", float, "largest |change - trapezoid integral of its rate| per "
                  "step, as a fraction of a step at peak rate", above=0.0, read_only=False),
    ParameterSpec("minimum_samples", int, "a shorter trajectory is refused", minimum=3, maximum=1_000_000,
                  read_only=False),
    ParameterSpec("max_cycles_per_batch", int, "compute_dynamics cycles in one request; more is refused before "
                  "reading", minimum=1, maximum=100_000, read_only=False),
    ParameterSpec("max_samples_per_batch", int, "samples summed over a compute_dynamics request; more is refused "
                  "before reading", minimum=1, maximum=100_000_000, read_only=False),
    ParameterSpec("playback_rate", float, "multiple of real time at which a plan's samples are published "
                  "(applies to the next plan)", minimum=0.01, maximum=100.0, read_only=False),
)


@dataclass(frozen=True)
class DynamicsSettings:
    """What the dynamics node reads, built from its declared parameters (SI units)."""

    urdf_path: str
    plan_topic: str
    double_support_split: Split
    friction_coefficient: float
    rate_consistency_tolerance: float
    minimum_samples: int
    max_cycles_per_batch: int
    max_samples_per_batch: int
    playback_rate: float

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> DynamicsSettings:  # values checked against the declared parameter types
        return cls(**{**values, "double_support_split": Split(values["double_support_split"])})


@dataclass
class Playback:
    """A plan being published: its samples, their stamps (ns of the node clock) and the next one due."""

    motion: SampledMotion
    result: DynamicsResult
    geometry: WalkGeometry
    foot_pitch: np.ndarray
    stamps_ns: np.ndarray
    next_sample: int = 0


def check_rates(motion: SampledMotion, tolerance: float) -> str:
    """'' if velocities and accelerations integrate to the positions and velocities, else why not.

    Each step's change of q is compared with the trapezoid integral of qd over the
    step (and likewise qd with qdd); the allowed error is ``tolerance`` times the
    step length times the rate's largest magnitude (plus a floor for still joints).
    The trapezoid rule's own error is h^3/12 times the third derivative; a C2 gait's
    jerk jumps at its knots, so planned 200 Hz gaits reach 0.23 on accelerations (GA
    search box, 0.5 and 2 km/h) and the check is for gross errors: wrong units, stale
    or missing derivatives.
    """
    step = np.diff(motion.time)[:, None]
    names = COORDINATES
    for name, values, rates in (("velocities", motion.q, motion.qd), ("accelerations", motion.qd, motion.qdd)):
        mismatch = np.diff(values, axis=0) - step * (rates[1:] + rates[:-1]) / 2.0
        scale = step.max() * (np.max(np.abs(rates), axis=0) + 1e-3)
        error = np.max(np.abs(mismatch), axis=0) / scale
        worst = int(np.argmax(error))
        if error[worst] > tolerance:
            return (f"{name} of {names[worst]} disagree with the change of their integral by "
                    f"{100 * error[worst]:.0f}% of a step at their peak rate (tolerance {100 * tolerance:.0f}%)")
    return ""


class DynamicsNode(Node):
    def __init__(self, node_name: str = "dynamics_node") -> None:
        super().__init__(node_name)
        self.parameters = NodeSettings(self, "heeltoe_dynamics", "dynamics.yaml", PARAMETERS,
                                       DynamicsSettings.from_parameters)
        settings = self.parameters.current
        self.model: RobotModel = load_robot_model(settings.urdf_path or None)
        self.joint_state_publisher = self.create_publisher(JointState, "joint_states", SAMPLE_QOS)
        self.wrench_publishers = [
            self.create_publisher(WrenchStamped, f"{side}_foot_wrench", SAMPLE_QOS) for side in SIDES]
        self.zmp_publisher = self.create_publisher(PointStamped, "zmp", SAMPLE_QOS)
        self.kinematic_zmp_publisher = self.create_publisher(PointStamped, "zmp_kinematic", SAMPLE_QOS)
        self.marker_publisher = self.create_publisher(MarkerArray, "walk_markers", SAMPLE_QOS)
        self.description_publisher = self.create_publisher(String, "robot_description", ROBOT_DESCRIPTION_QOS)
        self.publish_failures = 0
        self.publish(self.description_publisher,
                     String(data=(Path(settings.urdf_path) if settings.urdf_path else default_urdf_path()).read_text()))
        # Playback (the plan subscription and its timer) in a group of its own, so the
        # service is answered by another executor thread while a plan plays.
        self.playback_group = MutuallyExclusiveCallbackGroup()
        self.playback: Playback | None = None
        self.playback_timer: Timer | None = None
        self.last_stamp_ns = 0
        self.create_subscription(GaitPattern, settings.plan_topic, self.handle_planned_gait, LATEST_PLAN_QOS,
                                 callback_group=self.playback_group)
        self.create_service(ComputeDynamics, "compute_dynamics", self.handle_compute_dynamics)

    def dynamics_of(self, message: GaitPattern | SampledCycle, split: Split, friction_coefficient: float,
                    settings: DynamicsSettings) -> tuple[SampledMotion | None, DynamicsResult | None, str]:
        """Check a pattern or cycle and compute its dynamics; (motion, result, '') or (.., None, reason)."""
        if message.robot_model_fingerprint and message.robot_model_fingerprint != self.model.fingerprint:
            return None, None, "planned for another robot model (fingerprint differs)"
        read = motion_from_message if isinstance(message, GaitPattern) else motion_from_sampled_message
        try:
            motion = read(message, settings.minimum_samples)
        except PatternMessageError as error:
            return None, None, str(error)
        reason = check_rates(motion, settings.rate_consistency_tolerance)
        if reason:
            return motion, None, reason
        try:
            # A planned cycle's second step mirrors its first (as in-process evaluation solves it).
            result = compute_dynamics_from_arrays(motion.time, motion.q, motion.qd, motion.qdd, motion.phase,
                                                  self.model, split=split, friction_coefficient=friction_coefficient,
                                                  mirror_steps=True)
        except ValueError as error:
            return motion, None, str(error)
        except Exception as error:  # a bug must not take the node down
            self.get_logger().error(f"dynamics failed unexpectedly: {error!r}")
            return motion, None, f"internal error: {error!r}"
        return motion, result, ""

    def handle_planned_gait(self, pattern: GaitPattern) -> None:
        settings = self.parameters.current
        motion, result, reason = self.dynamics_of(pattern, settings.double_support_split,
                                                  settings.friction_coefficient, settings)
        if result is None or motion is None:
            self.get_logger().error(f"planned gait rejected: {reason}")
            return
        self.start_playback(motion, result, settings.playback_rate)

    def start_playback(self, motion: SampledMotion, result: DynamicsResult, rate: float) -> None:
        """Schedule every sample at ``start + t / rate`` in ROS time and start the playback timer."""
        offsets_ns = np.round((motion.time - motion.time[0]) / rate * 1e9).astype(np.int64)
        period_ns = max(int(offsets_ns[1]), 1_000_000)  # ticks at the sample period, 1 ms at most often
        start_ns = max(self.get_clock().now().nanoseconds, self.last_stamp_ns + period_ns)
        foot_pitch = motion.q[:, [0, 3]] + motion.q[:, [1, 4]] + motion.q[:, [2, 5]] + motion.q[:, [8]]
        self.playback = Playback(motion, result, WalkGeometry.of(motion.q, self.model, result.zmp_reaction,
                                                                 result.support_interval),
                                 foot_pitch, start_ns + offsets_ns)
        if self.playback_timer is not None:
            self.destroy_timer(self.playback_timer)
        self.playback_timer = self.create_timer(period_ns * 1e-9, self.publish_due_samples,
                                                callback_group=self.playback_group)
        self.publish_due_samples()

    def publish_due_samples(self) -> None:
        """Publish the samples whose time has come (at most MAX_SAMPLES_PER_TICK); stop at the end."""
        playback = self.playback
        if playback is None:
            return
        now_ns = self.get_clock().now().nanoseconds
        count = len(playback.stamps_ns)
        for _ in range(MAX_SAMPLES_PER_TICK):
            if playback.next_sample >= count or playback.stamps_ns[playback.next_sample] > now_ns:
                break
            self.publish_sample(playback, playback.next_sample)
            self.last_stamp_ns = int(playback.stamps_ns[playback.next_sample])
            playback.next_sample += 1
        if playback.next_sample >= count:
            self.playback = None
            if self.playback_timer is not None:
                self.playback_timer.cancel()

    def publish_sample(self, playback: Playback, k: int) -> None:
        """One JointState, two WrenchStamped, two PointStamped and a MarkerArray, stamped alike."""
        motion, result = playback.motion, playback.result
        time_stamp = time_from_nanoseconds(playback.stamps_ns[k])
        state = JointState(name=list(JOINT_NAMES), position=motion.q[k, :6].tolist(),
                           velocity=motion.qd[k, :6].tolist(), effort=result.tau[k].tolist())
        state.header.stamp = time_stamp
        self.publish(self.joint_state_publisher, state)
        for index, (side, publisher) in enumerate(zip(SIDES, self.wrench_publishers)):
            fx, fz, my = wrench_in_sole_frame(result.wrench[k, index], playback.foot_pitch[k, index])
            wrench = WrenchStamped()
            wrench.header.stamp, wrench.header.frame_id = time_stamp, f"{side}_sole"
            wrench.wrench.force.x, wrench.wrench.force.z, wrench.wrench.torque.y = float(fx), float(fz), float(my)
            self.publish(publisher, wrench)
        for publisher, x in ((self.zmp_publisher, result.zmp_reaction[k]),
                             (self.kinematic_zmp_publisher, result.zmp_kinematic[k])):
            point = PointStamped()
            point.header.stamp, point.header.frame_id = time_stamp, WORLD_FRAME
            point.point.x = float(x)
            self.publish(publisher, point)
        self.publish(self.marker_publisher, walk_markers(playback.geometry, k, time_stamp))

    def publish(self, publisher: Publisher, message) -> None:
        """Publish; a failure (e.g. a reliable subscriber that takes nothing) is counted and logged, never raised."""
        try:
            publisher.publish(message)
        except RCLError as error:
            self.publish_failures += 1
            self.get_logger().warning(
                f"publishing on {publisher.topic_name} failed ({str(error).strip()}); "
                f"{self.publish_failures} failed publishes so far", throttle_duration_sec=PUBLISH_FAILURE_LOG_PERIOD)

    def batch_error(self, request: ComputeDynamics.Request) -> str:
        """'' if the batch is within the node's bounds, else why it is refused (counted, not read)."""
        limits = self.parameters.current
        if len(request.cycles) > limits.max_cycles_per_batch:
            return (f"cycles: {len(request.cycles)} in one batch, more than max_cycles_per_batch "
                    f"{limits.max_cycles_per_batch}")
        samples = sum(len(cycle.time) for cycle in request.cycles)
        if samples > limits.max_samples_per_batch:
            return (f"cycles: {samples} samples in one batch, more than max_samples_per_batch "
                    f"{limits.max_samples_per_batch}")
        return ""

    def handle_compute_dynamics(self, request: ComputeDynamics.Request,
                                response: ComputeDynamics.Response) -> ComputeDynamics.Response:
        settings = self.parameters.current
        split = request.double_support_split or settings.double_support_split
        friction = request.friction_coefficient or settings.friction_coefficient
        if split not in SPLITS:
            response.success = False
            response.message = f"double_support_split must be one of {choice_list(Split)}, is {quoted(split)}"
            return response
        response.message = self.batch_error(request)
        if response.message:
            response.success = False
            return response
        if not (math.isfinite(friction) and friction > 0.0):
            response.success, response.message = False, f"friction_coefficient must be positive, is {friction}"
            return response
        for cycle in request.cycles:
            try:
                _, result, reason = self.dynamics_of(cycle, split, friction, settings)
            except MemoryError:  # a bound set too high for this machine: answer, do not die
                result, reason = None, "out of memory computing this cycle: lower max_samples_per_batch"
            response.computed.append(result is not None)
            response.messages.append(reason)
            response.results.append(DynamicsResultMsg() if result is None else result_to_message(result))
        response.success = True
        return response


def main(args: list[str] | None = None) -> int:
    retain_freed_memory()  # each request allocates MBs of arrays: no fresh pages each time
    return run_node("dynamics_node", DynamicsNode, args, (RobotModelError,), threads=2)


if __name__ == "__main__":
    raise SystemExit(main())
