"""Evaluate GA generations through the planner and dynamics services (the service loop).

One generation is one ``plan_gaits`` call and one ``compute_dynamics`` call (a second,
with the constrained split, when the torques come from the pseudoinverse and the
realisability constraints need to know whether physical contact forces exist); the
metrics are then computed here by the same scoring code as in-process evaluation,
so both give identical fitness values.  Every call has a deadline and begins with a
handshake (heeltoe_optimizer.ros.service_client); a late call is withdrawn and retried, and
after the retries it raises ServiceCallError instead of hanging.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node

from heeltoe_dynamics.contacts import Split
from heeltoe_msgs.msg import DynamicsResult as DynamicsResultMsg
from heeltoe_msgs.msg import SampledCycle
from heeltoe_msgs.srv import ComputeDynamics, PlanGaits
from heeltoe_optimizer.evaluation import (
    EvaluationSettings,
    GaitMetrics,
    needs_physical_contact_check,
    score_motion,
    unplanned_metrics,
)
from heeltoe_optimizer.penalties import reported_planning_violation
from heeltoe_optimizer.ros.service_client import ServiceCallError, ServiceClient
from heeltoe_optimizer.search_space import decode
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import RobotModel
from heeltoe_planner.ros.messages import motion_from_sampled_message, parameters_to_message


class ServiceLoopError(ServiceCallError):
    """A service of the loop refused a batch, or one of its gaits (a missed deadline is a
    ServiceCallError of the call itself)."""


@dataclass(frozen=True)
class ServiceLoopConfig:
    planner_service: str = "plan_gaits"
    dynamics_service: str = "compute_dynamics"
    timeout: float = 60.0
    """Deadline of one batch call (s)."""
    retries: int = 2
    """Further attempts after a call missed its deadline."""
    availability_timeout: float = 5.0
    """s a server may be absent from the ROS graph, before or during a call, before the attempt fails."""


def metrics_from_messages(params: GaitParameters, model: RobotModel, cycle: SampledCycle,
                          result: DynamicsResultMsg, settings: EvaluationSettings,
                          physical: DynamicsResultMsg | None = None) -> GaitMetrics:
    """Score a gait from the planner's sampled cycle and the dynamics node's result.

    ``physical`` is the constrained split's result of the same cycle, whose ``feasible``
    says whether physical contact forces exist; None takes ``result``'s when its split is
    the constrained one, and leaves the contact check out otherwise.
    """
    if physical is None and result.double_support_split == Split.CONSTRAINED:
        physical = result
    motion = motion_from_sampled_message(cycle)
    count = motion.time.shape[0]
    return score_motion(
        params, model, motion.q, motion.qd,
        tau=np.asarray(result.effort).reshape(count, -1),
        zmp=np.asarray(result.zmp_kinematic),
        support_interval=np.stack([result.support_min, result.support_max], axis=1),
        contact_feasible=None if physical is None else np.asarray(physical.feasible, dtype=bool),
        contact_reasons=[] if physical is None else list(physical.infeasibility_reasons),
        settings=settings,
    )


class ServiceLoopEvaluator:
    """A GA batch evaluator: genomes -> fitness values, through the planner and dynamics nodes."""

    def __init__(self, node: Node, model: RobotModel, speed: float, settings: EvaluationSettings,
                 config: ServiceLoopConfig = ServiceLoopConfig()) -> None:
        self.model, self.speed, self.settings, self.config = model, speed, settings, config
        self.planner = ServiceClient(node, PlanGaits, config.planner_service)
        self.dynamics = ServiceClient(node, ComputeDynamics, config.dynamics_service)

    def evaluate(self, parameters: Sequence[GaitParameters]) -> list[GaitMetrics]:
        """Metrics of each gait, in order."""
        plans = self.planner.call(
            PlanGaits.Request(parameters=[parameters_to_message(p) for p in parameters]), self.config.timeout,
            self.config.retries, self.config.availability_timeout)
        if not plans.success:
            raise ServiceLoopError(f"{self.config.planner_service} refused the batch: {plans.message}")
        planned = [index for index, ok in enumerate(plans.planned) if ok]
        outcomes = [unplanned_metrics(reported_planning_violation(plans.failure_kinds[i], plans.failure_amounts[i],
                                                                  plans.messages[i]), self.settings)
                    for i in range(len(parameters))]
        if planned:
            request = ComputeDynamics.Request(cycles=[plans.cycles[i] for i in planned],
                                              double_support_split=self.settings.split,
                                              friction_coefficient=self.settings.friction_coefficient)
            dynamics = self.compute(request)
            physical = [None] * len(planned)
            if self.settings.split != Split.CONSTRAINED and needs_physical_contact_check(self.settings):
                request.double_support_split = Split.CONSTRAINED
                physical = self.compute(request).results
            for index, computed, message, result, constrained in zip(planned, dynamics.computed, dynamics.messages,
                                                                      dynamics.results, physical):
                if not computed:  # this gait fails with the reason; the rest of the batch is scored
                    outcomes[index] = unplanned_metrics(reported_planning_violation(
                        "invalid_parameters", 1.0, f"{self.config.dynamics_service} rejected the planned gait: "
                                                   f"{message}"), self.settings)
                    continue
                outcomes[index] = metrics_from_messages(parameters[index], self.model, plans.cycles[index], result,
                                                        self.settings, constrained)
        return outcomes

    def compute(self, request: ComputeDynamics.Request) -> ComputeDynamics.Response:
        """One compute_dynamics batch call; ServiceLoopError if it refuses the whole batch."""
        dynamics = self.dynamics.call(request, self.config.timeout, self.config.retries,
                                      self.config.availability_timeout)
        if not dynamics.success:
            raise ServiceLoopError(f"{self.config.dynamics_service} refused the batch: {dynamics.message}")
        return dynamics

    def __call__(self, genomes: list[list[float]]) -> list[float]:
        gaits = [decode(genome, self.speed, self.model, self.settings.base) for genome in genomes]
        return [metrics.fitness(self.settings.objective, self.settings.energy_measure)
                for metrics in self.evaluate(gaits)]

    def close(self) -> None:
        self.planner.destroy()
        self.dynamics.destroy()
