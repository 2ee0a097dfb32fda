"""ROS 2 node publishing torques, ground reactions and ZMP of planned gaits.

Subscribes to the planner's ``planned_gait`` (heeltoe_msgs/GaitPattern, transient
local) and publishes, for every sample, stamped with trajectory time:
``joint_states`` (sensor_msgs/JointState: position rad, velocity rad/s, effort N m),
``right_foot_wrench`` / ``left_foot_wrench`` (geometry_msgs/WrenchStamped in the
``{side}_sole`` frame) and ``zmp`` / ``zmp_kinematic`` (geometry_msgs/PointStamped in
``world``).  Service ``compute_dynamics`` (heeltoe_msgs/ComputeDynamics) serves batches.
Parameters and their defaults: config/dynamics.yaml.  A ``compute_dynamics`` batch
beyond ``max_cycles_per_batch`` or ``max_samples_per_batch`` is refused with the
reason before any cycle is read.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from heeltoe_dynamics.contacts import SPLITS
from heeltoe_dynamics.dynamics import DynamicsResult, compute_dynamics_from_arrays
from heeltoe_msgs.msg import DynamicsResult as DynamicsResultMsg
from heeltoe_msgs.msg import GaitPattern, SampledCycle
from heeltoe_msgs.srv import ComputeDynamics
from heeltoe_planner.messages import (
    COORDINATES,
    WORLD_FRAME,
    PatternMessageError,
    SampledMotion,
    float64_field,
    motion_from_message,
    motion_from_sampled_message,
)
from heeltoe_planner.errors import quoted
from heeltoe_planner.node_main import run_node
from heeltoe_planner.node_parameters import declare_from_yaml
from heeltoe_planner.planner_node import LATEST_PLAN_QOS
from heeltoe_planner.robot_model import JOINT_NAMES, SIDES, RobotModel, RobotModelError, load_robot_model

EVERY_SAMPLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
"""A cycle's samples are published in a burst: keep all so none is dropped."""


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


def stamp(seconds: float) -> Time:
    sec, nanosec = divmod(int(round(seconds * 1e9)), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def result_to_message(result: DynamicsResult) -> DynamicsResultMsg:
    """Flatten a DynamicsResult into its message (row-major arrays)."""
    return DynamicsResultMsg(
        joint_names=list(JOINT_NAMES),
        time=float64_field(result.time),
        effort=float64_field(result.tau),
        right_wrench=float64_field(result.wrench[:, 0, :]),
        left_wrench=float64_field(result.wrench[:, 1, :]),
        zmp_kinematic=float64_field(result.zmp_kinematic),
        zmp_reaction=float64_field(result.zmp_reaction),
        support_min=float64_field(result.support_interval[:, 0]),
        support_max=float64_field(result.support_interval[:, 1]),
        feasible=result.feasible.tolist(),
        infeasibility_reasons=sorted(set(result.reason.tolist()) - {""}),  # np.unique's result, 0.006 ms instead of 0.11
        double_support_split=result.split,
    )


class DynamicsNode(Node):
    def __init__(self) -> None:
        super().__init__("dynamics_node")
        settings = declare_from_yaml(self, "heeltoe_dynamics", "dynamics.yaml")
        self.model: RobotModel = load_robot_model(settings["urdf_path"] or None)
        self.split = str(settings["double_support_split"])
        self.friction_coefficient = float(settings["friction_coefficient"])
        self.rate_tolerance = float(settings["rate_consistency_tolerance"])
        self.minimum_samples = int(settings["minimum_samples"])
        self.max_cycles_per_batch = int(settings["max_cycles_per_batch"])
        self.max_samples_per_batch = int(settings["max_samples_per_batch"])
        if self.split not in SPLITS:
            raise ValueError(f"double_support_split must be one of {SPLITS}, is '{self.split}'")
        self.joint_state_publisher = self.create_publisher(JointState, "joint_states", EVERY_SAMPLE_QOS)
        self.wrench_publishers = [
            self.create_publisher(WrenchStamped, f"{side}_foot_wrench", EVERY_SAMPLE_QOS) for side in SIDES]
        self.zmp_publisher = self.create_publisher(PointStamped, "zmp", EVERY_SAMPLE_QOS)
        self.kinematic_zmp_publisher = self.create_publisher(PointStamped, "zmp_kinematic", EVERY_SAMPLE_QOS)
        self.create_subscription(GaitPattern, settings["plan_topic"], self.handle_planned_gait, LATEST_PLAN_QOS)
        self.create_service(ComputeDynamics, "compute_dynamics", self.handle_compute_dynamics)

    def dynamics_of(self, message: GaitPattern | SampledCycle, split: str, friction_coefficient: float
                    ) -> tuple[SampledMotion | None, DynamicsResult | None, str]:
        """Check a pattern or cycle and compute its dynamics; (motion, result, '') or (.., None, reason)."""
        if message.robot_model_fingerprint and message.robot_model_fingerprint != self.model.fingerprint:
            return None, None, "planned for another robot model (fingerprint differs)"
        read = motion_from_message if isinstance(message, GaitPattern) else motion_from_sampled_message
        try:
            motion = read(message, self.minimum_samples)
        except PatternMessageError as error:
            return None, None, str(error)
        reason = check_rates(motion, self.rate_tolerance)
        if reason:
            return motion, None, reason
        try:
            result = compute_dynamics_from_arrays(motion.time, motion.q, motion.qd, motion.qdd, motion.phase,
                                                  self.model, split=split, friction_coefficient=friction_coefficient)
        except ValueError as error:
            return motion, None, str(error)
        except Exception as error:  # a bug must not take the node down
            self.get_logger().error(f"dynamics failed unexpectedly: {error!r}")
            return motion, None, f"internal error: {error!r}"
        return motion, result, ""

    def handle_planned_gait(self, pattern: GaitPattern) -> None:
        motion, result, reason = self.dynamics_of(pattern, self.split, self.friction_coefficient)
        if result is None:
            self.get_logger().error(f"planned gait rejected: {reason}")
            return
        self.publish_samples(pattern, motion, result)

    def publish_samples(self, pattern: GaitPattern, motion: SampledMotion, result: DynamicsResult) -> None:
        """One JointState, two WrenchStamped and two PointStamped per sample."""
        origin = pattern.joint_trajectory.header.stamp
        start = origin.sec + origin.nanosec * 1e-9
        foot_pitch = motion.q[:, [0, 3]] + motion.q[:, [1, 4]] + motion.q[:, [2, 5]] + motion.q[:, [8]]
        for k, t in enumerate(motion.time):
            time_stamp = stamp(start + t)
            state = JointState(name=list(JOINT_NAMES), position=motion.q[k, :6].tolist(),
                               velocity=motion.qd[k, :6].tolist(), effort=result.tau[k].tolist())
            state.header.stamp = time_stamp
            self.joint_state_publisher.publish(state)
            for index, (side, publisher) in enumerate(zip(SIDES, self.wrench_publishers)):
                fx, fz, my = result.wrench[k, index]
                pitch = foot_pitch[k, index]
                wrench = WrenchStamped()
                wrench.header.stamp, wrench.header.frame_id = time_stamp, f"{side}_sole"
                # World-aligned (Fx, Fz) turned into the sole frame, rotated by the foot pitch about +y.
                wrench.wrench.force.x = fx * math.cos(pitch) - fz * math.sin(pitch)
                wrench.wrench.force.z = fx * math.sin(pitch) + fz * math.cos(pitch)
                wrench.wrench.torque.y = float(my)
                publisher.publish(wrench)
            for publisher, x in ((self.zmp_publisher, result.zmp_reaction[k]),
                                 (self.kinematic_zmp_publisher, result.zmp_kinematic[k])):
                point = PointStamped()
                point.header.stamp, point.header.frame_id = time_stamp, WORLD_FRAME
                point.point.x = float(x)
                publisher.publish(point)

    def batch_error(self, request: ComputeDynamics.Request) -> str:
        """'' if the batch is within the node's bounds, else why it is refused (counted, not read)."""
        if len(request.cycles) > self.max_cycles_per_batch:
            return (f"cycles: {len(request.cycles)} in one batch, more than max_cycles_per_batch "
                    f"{self.max_cycles_per_batch}")
        samples = sum(len(cycle.time) for cycle in request.cycles)
        if samples > self.max_samples_per_batch:
            return f"cycles: {samples} samples in one batch, more than max_samples_per_batch {self.max_samples_per_batch}"
        return ""

    def handle_compute_dynamics(self, request: ComputeDynamics.Request,
                                response: ComputeDynamics.Response) -> ComputeDynamics.Response:
        split = request.double_support_split or self.split
        friction = request.friction_coefficient or self.friction_coefficient
        if split not in SPLITS:
            response.success = False
            response.message = f"double_support_split must be one of {SPLITS}, is {quoted(split)}"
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
                _, result, reason = self.dynamics_of(cycle, split, friction)
            except MemoryError:  # a bound set too high for this machine: answer, do not die
                result, reason = None, "out of memory computing this cycle: lower max_samples_per_batch"
            response.computed.append(result is not None)
            response.messages.append(reason)
            response.results.append(DynamicsResultMsg() if result is None else result_to_message(result))
        response.success = True
        return response


def main(args: list[str] | None = None) -> int:
    return run_node("dynamics_node", DynamicsNode, args, (RobotModelError, ValueError))


if __name__ == "__main__":
    raise SystemExit(main())
