"""Evaluate GA generations through the planner and dynamics services (the service loop).

A generation goes in chunks (``ServiceLoopConfig.chunk_size`` gaits), each one ``plan_gaits``
call and one ``compute_dynamics`` call (a second, with the constrained split, when the
torques come from the pseudoinverse and the realisability constraints need to know whether
physical contact forces exist), pipelined: the planner plans the next chunk while the
dynamics node computes this one and this process scores the last.  The metrics are computed
here by the same scoring code as in-process evaluation, so both give the same fitness values.  Every call has a deadline and begins with a
handshake (heeltoe_optimizer.ros.service_client); a late call is withdrawn and retried, and
after the retries it raises ServiceCallError instead of hanging.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass

from rclpy.node import Node

from heeltoe_dynamics.contacts import Split
from heeltoe_dynamics.ros.result_message import DynamicsMessageError, arrays_from_message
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
from heeltoe_planner.ros.messages import PatternMessageError, motion_from_sampled_message, parameters_to_message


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
    chunk_size: int = 20
    """Gaits per plan_gaits and compute_dynamics call: a batch is pipelined in chunks of this size."""


def metrics_from_messages(params: GaitParameters, model: RobotModel, cycle: SampledCycle,
                          result: DynamicsResultMsg, settings: EvaluationSettings,
                          physical: DynamicsResultMsg | None = None) -> GaitMetrics:
    """Score a gait from the planner's sampled cycle and the dynamics node's result.

    ``physical`` is the constrained split's result of the same cycle, whose ``feasible``
    says whether physical contact forces exist; None takes ``result``'s when its split is
    the constrained one, and leaves the contact check out otherwise.  DynamicsMessageError
    (PatternMessageError) if a result (the cycle) is malformed.
    """
    motion = motion_from_sampled_message(cycle)
    count = motion.time.shape[0]
    dynamics = arrays_from_message(result, count)
    contact = dynamics if physical is None and dynamics.split == Split.CONSTRAINED else (
        None if physical is None else arrays_from_message(physical, count))
    return score_motion(
        params, model, motion.q, motion.qd, tau=dynamics.tau, zmp=dynamics.zmp_kinematic,
        support_interval=dynamics.support_interval,
        contact_feasible=None if contact is None else contact.feasible,
        contact_reasons=[] if contact is None else list(contact.infeasibility_reasons),
        settings=settings, foot_point_height=dynamics.foot_point_height,
    )


@dataclass(frozen=True)
class _ChunkAnswers:
    """The services' answers for one chunk of a batch: its plans, the dynamics of its planned
    gaits (None if none was planned) and, when needed, their constrained split's."""

    plans: PlanGaits.Response
    planned: list[int]
    dynamics: ComputeDynamics.Response | None
    physical: ComputeDynamics.Response | None


class ServiceLoopEvaluator:
    """A GA batch evaluator: genomes -> fitness values, through the planner and dynamics nodes.

    A batch goes to the services in chunks of ``config.chunk_size`` gaits, as a pipeline: one
    thread asks the planner for each chunk in turn, a second sends each planned chunk to the
    dynamics node as soon as it arrives, and the calling thread scores each answered chunk,
    so the three processes work on different chunks at once.  The metrics come back in the
    batch's order and are those of scoring the whole batch at once (each gait is scored alone).
    """

    def __init__(self, node: Node, model: RobotModel, speed: float, settings: EvaluationSettings,
                 config: ServiceLoopConfig = ServiceLoopConfig()) -> None:
        self.model, self.speed, self.settings, self.config = model, speed, settings, config
        self.planner = ServiceClient(node, PlanGaits, config.planner_service)
        self.dynamics = ServiceClient(node, ComputeDynamics, config.dynamics_service)
        # One worker each: the planner's calls go out in chunk order, and so do the dynamics'.
        self.planning = ThreadPoolExecutor(max_workers=1, thread_name_prefix="service_loop_plan")
        self.computing = ThreadPoolExecutor(max_workers=1, thread_name_prefix="service_loop_dynamics")

    def evaluate(self, parameters: Sequence[GaitParameters]) -> list[GaitMetrics]:
        """Metrics of each gait, in order; ServiceCallError (ServiceLoopError) if a call fails."""
        size = self.config.chunk_size
        chunks = [list(parameters[start:start + size]) for start in range(0, len(parameters), size)]
        futures: list[Future] = []
        try:
            for chunk in chunks:
                planned = self.planning.submit(self.plan, chunk)
                futures += [planned, self.computing.submit(self.compute_chunk, planned)]
            outcomes: list[GaitMetrics] = []
            for chunk, answered in zip(chunks, futures[1::2]):
                outcomes += self.score(chunk, answered.result(), len(outcomes))
            return outcomes
        finally:  # after a failure: nothing more is sent, and no call is left running
            for future in futures:
                future.cancel()
            wait(futures)

    def plan(self, parameters: Sequence[GaitParameters]) -> PlanGaits.Response:
        """One plan_gaits call; ServiceLoopError if it refuses the whole batch."""
        plans = self.planner.call(
            PlanGaits.Request(parameters=[parameters_to_message(p) for p in parameters]), self.config.timeout,
            self.config.retries, self.config.availability_timeout)
        if not plans.success:
            raise ServiceLoopError(f"{self.config.planner_service} refused the batch: {plans.message}")
        answered = (plans.planned, plans.messages, plans.failure_kinds, plans.failure_amounts, plans.cycles)
        if any(len(entries) != len(parameters) for entries in answered):
            raise ServiceLoopError(f"{self.config.planner_service} answered {len(plans.planned)} entries (planned) "
                                   f"for {len(parameters)} gaits")
        return plans

    def compute_chunk(self, planning: Future) -> _ChunkAnswers:
        """The dynamics of a chunk's planned gaits, once ``planning`` (its plan call) is done."""
        plans: PlanGaits.Response = planning.result()
        planned = [index for index, ok in enumerate(plans.planned) if ok]
        if not planned:
            return _ChunkAnswers(plans, planned, None, None)
        request = ComputeDynamics.Request(cycles=[plans.cycles[i] for i in planned],
                                          double_support_split=self.settings.split,
                                          friction_coefficient=self.settings.friction_coefficient)
        dynamics = self.compute(request)
        physical = None
        if self.settings.split != Split.CONSTRAINED and needs_physical_contact_check(self.settings):
            request.double_support_split = Split.CONSTRAINED
            physical = self.compute(request)
        return _ChunkAnswers(plans, planned, dynamics, physical)

    def score(self, parameters: Sequence[GaitParameters], answers: _ChunkAnswers, first: int) -> list[GaitMetrics]:
        """Metrics of a chunk's gaits (the batch's from index ``first`` on) from its services' answers."""
        plans = answers.plans
        outcomes = [unplanned_metrics(reported_planning_violation(plans.failure_kinds[i], plans.failure_amounts[i],
                                                                  plans.messages[i]), self.settings)
                    for i in range(len(parameters))]
        if answers.dynamics is None:
            return outcomes
        dynamics = answers.dynamics
        physical = [None] * len(answers.planned) if answers.physical is None else answers.physical.results
        for index, computed, message, result, constrained in zip(answers.planned, dynamics.computed,
                                                                  dynamics.messages, dynamics.results, physical):
            if not computed:  # this gait fails with the reason; the rest of the batch is scored
                outcomes[index] = unplanned_metrics(reported_planning_violation(
                    "invalid_parameters", 1.0, f"{self.config.dynamics_service} rejected the planned gait: "
                                               f"{message}"), self.settings)
                continue
            try:
                outcomes[index] = metrics_from_messages(parameters[index], self.model, plans.cycles[index], result,
                                                        self.settings, constrained)
            except (DynamicsMessageError, PatternMessageError) as error:
                raise ServiceLoopError(f"malformed answer for gait {first + index} of the batch: {error}") from None
        return outcomes

    def compute(self, request: ComputeDynamics.Request) -> ComputeDynamics.Response:
        """One compute_dynamics batch call; ServiceLoopError if it refuses the whole batch."""
        dynamics = self.dynamics.call(request, self.config.timeout, self.config.retries,
                                      self.config.availability_timeout)
        if not dynamics.success:
            raise ServiceLoopError(f"{self.config.dynamics_service} refused the batch: {dynamics.message}")
        if any(len(entries) != len(request.cycles) for entries in (dynamics.computed, dynamics.messages,
                                                                    dynamics.results)):
            raise ServiceLoopError(f"{self.config.dynamics_service} answered {len(dynamics.results)} results for "
                                   f"{len(request.cycles)} cycles")
        return dynamics

    def __call__(self, genomes: list[list[float]]) -> list[float]:
        gaits = [decode(genome, self.speed, self.model, self.settings.base) for genome in genomes]
        return [metrics.fitness(self.settings.objective, self.settings.energy_measure)
                for metrics in self.evaluate(gaits)]

    def close(self) -> None:
        self.planning.shutdown()
        self.computing.shutdown()
        self.planner.destroy()
        self.dynamics.destroy()
