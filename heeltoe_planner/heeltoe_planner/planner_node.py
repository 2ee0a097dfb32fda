"""ROS 2 node serving gait plans: thin glue around heeltoe_planner.gait.

Services ``plan_gait`` (heeltoe_msgs/PlanGait) and ``plan_gaits`` (PlanGaits, a batch);
topic ``planned_gait`` (heeltoe_msgs/GaitPattern, transient local) carrying the latest
single plan.  Parameters and their defaults: config/planner.yaml.  Work per request is bounded
(``max_samples_per_cycle``, ``max_gaits_per_batch``, ``max_samples_per_batch``): a
request beyond a bound is refused with the reason before anything is planned.
"""

from __future__ import annotations

import dataclasses

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from heeltoe_msgs.msg import GaitPattern, SampledCycle
from heeltoe_msgs.srv import PlanGait, PlanGaits
from heeltoe_planner.errors import GaitParameterError, GaitPlanningError
from heeltoe_planner.gait import GaitCycle, plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters, check_sample_budget, planned_samples
from heeltoe_planner.messages import cycle_to_message, cycle_to_sampled_message, parameters_from_message
from heeltoe_planner.node_main import run_node
from heeltoe_planner.node_parameters import declare_from_yaml
from heeltoe_planner.robot_model import RobotModelError, load_robot_model

LATEST_PLAN_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""A subscriber that joins late still receives the latest plan."""


@dataclasses.dataclass(frozen=True)
class PlanOutcome:
    """A planned cycle or why there is none: message, the field at fault if one is, and
    the failure's kind and amount (GaitPlanningError)."""

    cycle: GaitCycle | None
    message: str = ""
    field: str = ""
    failure_kind: str = ""
    failure_amount: float = 0.0


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__("planner_node")
        settings = declare_from_yaml(self, "heeltoe_planner", "planner.yaml")
        self.model = load_robot_model(settings["urdf_path"] or None)
        self.min_knee_angle = float(settings["min_knee_angle"])
        self.max_samples_per_cycle = int(settings["max_samples_per_cycle"])
        self.max_gaits_per_batch = int(settings["max_gaits_per_batch"])
        self.max_samples_per_batch = int(settings["max_samples_per_batch"])
        self.default_gait = GaitParameters(**{
            f.name: float(settings[f"default_gait.{f.name}"]) for f in dataclasses.fields(GaitParameters)})
        self.plan_publisher = self.create_publisher(GaitPattern, settings["plan_topic"], LATEST_PLAN_QOS)
        self.create_service(PlanGait, "plan_gait", self.handle_plan_gait)
        self.create_service(PlanGaits, "plan_gaits", self.handle_plan_gaits)
        if settings["publish_default_plan"]:
            outcome = self.plan(self.default_gait)
            if outcome.cycle is None:
                self.get_logger().error(f"default gait cannot be planned: {outcome.message}")
            else:
                self.plan_publisher.publish(cycle_to_message(outcome.cycle))
        self.get_logger().info(f"planning for robot '{self.model.name}' ({self.model.fingerprint[:12]})")

    def plan(self, params: GaitParameters) -> PlanOutcome:
        """Plan one cycle; every failure becomes a reason, never an exception."""
        try:
            check_sample_budget(params, self.max_samples_per_cycle)
            cycle = plan_cycle(params, self.model, self.min_knee_angle)
        except GaitPlanningError as error:
            field = error.field if isinstance(error, GaitParameterError) else ""
            return PlanOutcome(None, str(error), field, error.kind, error.amount)
        except MemoryError:  # a bound set too high for this machine: answer, do not die
            self.get_logger().error("planning ran out of memory")
            return PlanOutcome(None, "out of memory while planning: lower max_samples_per_cycle", "",
                               "internal_error", 1.0)
        except Exception as error:  # a bug must not take the service down
            self.get_logger().error(f"planning failed unexpectedly: {error!r}")
            return PlanOutcome(None, f"internal error: {error!r}", "", "internal_error", 1.0)
        return PlanOutcome(cycle)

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
        count = len(request.parameters)
        if count > self.max_gaits_per_batch:
            return f"parameters: {count} gaits in one batch, more than max_gaits_per_batch {self.max_gaits_per_batch}"
        samples = sum(min(planned_samples(parameters_from_message(message)), self.max_samples_per_cycle)
                      for message in request.parameters)
        if samples > self.max_samples_per_batch:
            return (f"parameters: the batch would hold {samples:.6g} samples, more than max_samples_per_batch "
                    f"{self.max_samples_per_batch}")
        return ""

    def handle_plan_gaits(self, request: PlanGaits.Request, response: PlanGaits.Response) -> PlanGaits.Response:
        response.message = self.batch_error(request)
        if response.message:
            response.success = False
            return response
        outcomes = [self.plan(parameters_from_message(message)) for message in request.parameters]
        response.success = True
        response.planned = [outcome.cycle is not None for outcome in outcomes]
        response.messages = [outcome.message for outcome in outcomes]
        response.failure_kinds = [outcome.failure_kind for outcome in outcomes]
        response.failure_amounts = [outcome.failure_amount for outcome in outcomes]
        response.cycles = [SampledCycle() if outcome.cycle is None else cycle_to_sampled_message(outcome.cycle)
                           for outcome in outcomes]
        return response


def main(args: list[str] | None = None) -> int:
    return run_node("planner_node", PlannerNode, args, (RobotModelError,))


if __name__ == "__main__":
    raise SystemExit(main())
