"""ROS 2 node serving gait plans: thin glue around heeltoe_planner.gait.

Services ``plan_gait`` (heeltoe_msgs/PlanGait) and ``plan_gaits`` (PlanGaits, a batch, planned
in one numpy pass over its gaits' samples: ``heeltoe_planner.gait.plan_cycles``);
topic ``planned_gait`` (heeltoe_msgs/GaitPattern, transient local) carrying the latest
single plan.  Parameters and their defaults: config/planner.yaml.  Work per request is bounded
(``max_samples_per_cycle``, ``max_gaits_per_batch``, ``max_samples_per_batch``): a
request beyond a bound is refused with the reason before anything is planned.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from rclpy.node import Node

from heeltoe_msgs.msg import GaitPattern, SampledCycle
from heeltoe_msgs.srv import PlanGait, PlanGaits
from heeltoe_planner.errors import GaitParameterError, GaitPlanningError
from heeltoe_planner.gait import GaitCycle, plan_cycle, plan_cycles
from heeltoe_planner.gait_parameters import GaitParameters, check_sample_budget, planned_samples, validate
from heeltoe_planner.robot_model import RobotModelError, load_robot_model
from heeltoe_planner.ros.messages import cycle_to_message, cycle_to_sampled_message, parameters_from_message
from heeltoe_ros.node_main import run_node
from heeltoe_ros.node_parameters import NodeSettings, ParameterError, ParameterSpec
from heeltoe_ros.process_memory import retain_freed_memory
from heeltoe_ros.qos import LATEST_PLAN_QOS


@dataclasses.dataclass(frozen=True)
class PlanOutcome:
    """A planned cycle or why there is none: message, the field at fault if one is, and
    the failure's kind and amount (GaitPlanningError)."""

    cycle: GaitCycle | None
    message: str = ""
    field: str = ""
    failure_kind: str = ""
    failure_amount: float = 0.0


def refused(error: GaitPlanningError) -> PlanOutcome:
    """The outcome of a gait the planner refused with ``error``."""
    field = error.field if isinstance(error, GaitParameterError) else ""
    return PlanOutcome(None, str(error), field, error.kind, error.amount)


PARAMETERS = (
    ParameterSpec("urdf_path", str, "robot URDF file; empty: the SURENA III planar URDF shipped with heeltoe_planner"),
    ParameterSpec("plan_topic", str, "topic of the latest single plan (heeltoe_msgs/GaitPattern, transient local)"),
    ParameterSpec("publish_default_plan", bool, "plan the default gait at start-up and publish it"),
    ParameterSpec("min_knee_angle", float, "rad; a knee straighter than this is an inverse-kinematics failure",
                  minimum=0.0, maximum=math.pi / 2, read_only=False),
    ParameterSpec("max_samples_per_cycle", int, "samples one planned cycle may have; more is refused before planning",
                  minimum=1, maximum=10_000_000, read_only=False),
    ParameterSpec("max_gaits_per_batch", int, "plan_gaits entries in one request; more is refused before planning",
                  minimum=1, maximum=100_000, read_only=False),
    ParameterSpec("max_samples_per_batch", int, "samples summed over a plan_gaits request; more is refused",
                  minimum=1, maximum=100_000_000, read_only=False),
    *(ParameterSpec(f"default_gait.{field.name}", float,
                    f"the gait planned at start-up: GaitParameters.{field.name} (SI units)")
      for field in dataclasses.fields(GaitParameters)),
)


@dataclasses.dataclass(frozen=True)
class PlannerSettings:
    """What the planner node reads, built from its declared parameters."""

    urdf_path: str
    plan_topic: str
    publish_default_plan: bool
    min_knee_angle: float
    max_samples_per_cycle: int
    max_gaits_per_batch: int
    max_samples_per_batch: int
    default_gait: GaitParameters

    @classmethod
    def from_parameters(cls, values) -> PlannerSettings:
        return cls(urdf_path=values["urdf_path"], plan_topic=values["plan_topic"],
                   publish_default_plan=values["publish_default_plan"], min_knee_angle=values["min_knee_angle"],
                   max_samples_per_cycle=values["max_samples_per_cycle"],
                   max_gaits_per_batch=values["max_gaits_per_batch"],
                   max_samples_per_batch=values["max_samples_per_batch"],
                   default_gait=GaitParameters(**{field.name: values[f"default_gait.{field.name}"]
                                                  for field in dataclasses.fields(GaitParameters)}))


class PlannerNode(Node):
    def __init__(self, node_name: str = "planner_node") -> None:
        super().__init__(node_name)
        self.parameters = NodeSettings(self, "heeltoe_planner", "planner.yaml", PARAMETERS,
                                       PlannerSettings.from_parameters)
        settings = self.parameters.current
        self.model = load_robot_model(settings.urdf_path or None)
        self.default_gait = settings.default_gait
        try:
            validate(self.default_gait, self.model)
        except GaitParameterError as error:
            raise ParameterError(f"default_gait.{error}") from None
        self.plan_publisher = self.create_publisher(GaitPattern, settings.plan_topic, LATEST_PLAN_QOS)
        self.create_service(PlanGait, "plan_gait", self.handle_plan_gait)
        self.create_service(PlanGaits, "plan_gaits", self.handle_plan_gaits)
        if settings.publish_default_plan:
            outcome = self.plan(self.default_gait)
            if outcome.cycle is None:
                self.get_logger().error(f"default gait cannot be planned: {outcome.message}")
            else:
                self.plan_publisher.publish(cycle_to_message(outcome.cycle))
        self.get_logger().info(f"planning for robot '{self.model.name}' ({self.model.fingerprint[:12]})")

    def plan(self, params: GaitParameters) -> PlanOutcome:
        """Plan one cycle; every failure becomes a reason, never an exception."""
        try:
            check_sample_budget(params, self.parameters.current.max_samples_per_cycle)
            cycle = plan_cycle(params, self.model, self.parameters.current.min_knee_angle)
        except GaitPlanningError as error:
            return refused(error)
        except MemoryError:  # a bound set too high for this machine: answer, do not die
            self.get_logger().error("planning ran out of memory")
            return PlanOutcome(None, "out of memory while planning: lower max_samples_per_cycle", "",
                               "internal_error", 1.0)
        except Exception as error:  # a bug must not take the service down
            self.get_logger().error(f"planning failed unexpectedly: {error!r}")
            return PlanOutcome(None, f"internal error: {error!r}", "", "internal_error", 1.0)
        return PlanOutcome(cycle)

    def plan_batch(self, batch: Sequence[GaitParameters]) -> list[PlanOutcome]:
        """``plan`` of each gait, the samples of many computed in one numpy pass (``plan_cycles``).
        Should that pass fail unexpectedly (out of memory, a bug), each gait is planned alone
        instead, so that only the gait at fault gets the reason."""
        settings = self.parameters.current
        outcomes: dict[int, PlanOutcome] = {}
        for index, params in enumerate(batch):
            try:
                check_sample_budget(params, settings.max_samples_per_cycle)
            except GaitPlanningError as error:
                outcomes[index] = refused(error)
        within = [index for index in range(len(batch)) if index not in outcomes]
        try:
            planned = plan_cycles([batch[index] for index in within], self.model, settings.min_knee_angle)
        except Exception as error:  # MemoryError included
            self.get_logger().warning(f"planning the batch at once failed ({error!r}); planning each gait alone")
            return [self.plan(params) for params in batch]
        for index, cycle in zip(within, planned):
            outcomes[index] = refused(cycle) if isinstance(cycle, GaitPlanningError) else PlanOutcome(cycle)
        return [outcomes[index] for index in range(len(batch))]

    def handle_plan_gait(self, request: PlanGait.Request, response: PlanGait.Response) -> PlanGait.Response:
        outcome = self.plan(parameters_from_message(request.parameters))
        response.success = outcome.cycle is not None
        response.message, response.field = outcome.message, outcome.field
        response.failure_kind, response.failure_amount = outcome.failure_kind, outcome.failure_amount
        if outcome.cycle is not None:
            response.pattern = cycle_to_message(outcome.cycle)
            self.plan_publisher.publish(response.pattern)
        return response

    def batch_error(self, request: PlanGaits.Request) -> str:
        """'' if the batch is within the node's bounds, else why it is refused (nothing planned yet)."""
        count, limits = len(request.parameters), self.parameters.current
        if count > limits.max_gaits_per_batch:
            return f"parameters: {count} gaits in one batch, more than max_gaits_per_batch {limits.max_gaits_per_batch}"
        samples = sum(min(planned_samples(parameters_from_message(message)), limits.max_samples_per_cycle)
                      for message in request.parameters)
        if samples > limits.max_samples_per_batch:
            return (f"parameters: the batch would hold {samples:.6g} samples, more than max_samples_per_batch "
                    f"{limits.max_samples_per_batch}")
        return ""

    def handle_plan_gaits(self, request: PlanGaits.Request, response: PlanGaits.Response) -> PlanGaits.Response:
        response.message = self.batch_error(request)
        if response.message:
            response.success = False
            return response
        outcomes = self.plan_batch([parameters_from_message(message) for message in request.parameters])
        response.success = True
        response.planned = [outcome.cycle is not None for outcome in outcomes]
        response.messages = [outcome.message for outcome in outcomes]
        response.failure_kinds = [outcome.failure_kind for outcome in outcomes]
        response.failure_amounts = [outcome.failure_amount for outcome in outcomes]
        response.cycles = [SampledCycle() if outcome.cycle is None else cycle_to_sampled_message(outcome.cycle)
                           for outcome in outcomes]
        return response


def main(args: list[str] | None = None) -> int:
    retain_freed_memory()  # a batch of plans allocates MBs per request: no fresh pages each time
    return run_node("planner_node", PlannerNode, args, (RobotModelError,))


if __name__ == "__main__":
    raise SystemExit(main())
