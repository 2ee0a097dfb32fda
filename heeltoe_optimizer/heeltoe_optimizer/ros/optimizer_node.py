"""ROS 2 node running gait optimisations: the OptimizeGait action and EvaluateGaits.

Each GA generation is evaluated as one batch, through the planner and dynamics
services (``evaluation: service_loop``, the default) or in this process
(``in_process``); both score with the same code.  Feedback after every generation
(generation, best and mean fitness, evaluations per second); a cancelled goal stops
after the running generation and keeps its checkpoint.  Results go to
``results_file`` (JSON lines) and, when ``pattern_store`` names one, into the pattern
store with the full sampled pattern, after the MuJoCo check of its complete walk
(``physics_check``, see PHYSICS_CHECKS): the verdict, the start and stop samples and
their own metrics are stored with it.  Under the realisable constraints, an optimum that
fails the check is replaced in the store by the best realisable runner-up of the GA's hall
of fame that passes, if one does, and the result's message says so (its ``best`` stays the
GA's optimum); the paper's setting stores its optimum as it is.
Parameters: PARAMETERS below (a run-time change applies to the next goal or
request); defaults in config/optimizer.yaml.

Concurrency: at most ``max_concurrent_goals`` goals run at once; a goal beyond that,
or one identical to a running goal (same problem, GA settings and seed, hence the same
checkpoint), is accepted and at once aborted with the reason in its message, so a client
learns why (an action's goal response carries no reason).  Each running goal holds one
executor thread while it waits for its service calls; the action's own services, the
``evaluate_gaits`` service (one request at a time) and the service clients' responses
each have a callback group of their own, and the executor has ``EXECUTOR_THREADS``
threads, enough for them all beside ``MAX_CONCURRENT_GOALS_LIMIT`` goals: neither
``evaluate_gaits`` nor a goal's status, cancel or result waits on a running goal.

Bounded work: a goal's population, generations and their product, its speed, and an
``evaluate_gaits`` batch are checked against parameters before anything is allocated.

Outputs: an optimum is never lost to a disk fault.  When the pattern store or the
results file cannot be written, the goal ends with ``success=false`` and a message saying
what failed, and the optimum is still in the result (``best``) and in whichever output
could be written.
"""

from __future__ import annotations

import hashlib
import json
import math
import sqlite3
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from heeltoe_dynamics.contacts import SPLITS, Split
from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.msg import GaitMetrics as GaitMetricsMsg
from heeltoe_msgs.msg import GaitPattern
from heeltoe_msgs.srv import EvaluateGaits
from heeltoe_optimizer.evaluation import (
    CONSTRAINT_SETTINGS,
    Constraints,
    EvaluationSettings,
    GaitMetrics,
    evaluate_gait,
)
from heeltoe_optimizer.evaluators import EvaluationMode
from heeltoe_optimizer.genetic import GAConfig, GenerationReport
from heeltoe_optimizer.objectives import ENERGY_MEASURES, EnergyMeasure
from heeltoe_optimizer.optimisation import GaitOptimum, RunOptions, optimise_gait, problem_key
from heeltoe_optimizer.optimum_pattern import PhysicsCheck, pattern_metrics, runner_up_patterns, walking_pattern
from heeltoe_optimizer.pareto import (
    GaitFront,
    MetricsLoopPoints,
    ParetoConfig,
    ParetoReport,
    optimise_front,
)
from heeltoe_optimizer.realisability import RealisabilityLimits
from heeltoe_optimizer.ros.service_client import ServiceCallError
from heeltoe_optimizer.ros.service_loop import ServiceLoopConfig, ServiceLoopEvaluator
from heeltoe_optimizer.search_space import decode
from heeltoe_patterns.pattern_store import FRONT_OBJECTIVE, OBJECTIVES, Objective, PatternStore, PatternStoreError
from heeltoe_patterns.ros.metrics_message import metrics_message
from heeltoe_planner.errors import GaitPlanningError, quoted
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import RobotModelError, load_robot_model
from heeltoe_planner.ros.messages import cycle_to_message, parameters_from_message, parameters_to_message
from heeltoe_ros.node_main import run_node
from heeltoe_ros.node_parameters import NodeSettings, ParameterError, ParameterSpec

MAX_CONCURRENT_GOALS_LIMIT = 3
"""Highest ``max_concurrent_goals``: each running goal blocks one executor thread."""

EXECUTOR_THREADS = MAX_CONCURRENT_GOALS_LIMIT + 3
"""Running goals, one ``evaluate_gaits`` request, the action's services and the clients' responses."""


PHYSICS_CHECKS: tuple[PhysicsCheck, ...] = tuple(PhysicsCheck)
"""Values of ``physics_check``.  A pattern is stored as good only once its complete walk passed
the MuJoCo replay (heeltoe_optimizer.walk_check); one not checked is stored unverified and the
pattern server refuses it unless asked with allow_unverified.  The check of a 3-cycle walk costs
0.5-1.2 s at 1 km/h and about 2 s at 0.5 km/h on a busy 2-core machine (bench/bench_physics_check.py;
0.75 s a member over the main job's 56 front members), so a front of 20 members costs 10-40 s;
"optima" leaves the members unverified for a quicker run."""


PARAMETERS = (
    ParameterSpec("urdf_path", str, "robot URDF file; empty: the SURENA III planar URDF shipped with heeltoe_planner"),
    ParameterSpec("evaluation", str, "how a generation is evaluated: through the planner and dynamics services "
                  "or in this process", choices=tuple(EvaluationMode), read_only=False),
    ParameterSpec("planner_service", str, "heeltoe_msgs/PlanGaits service of the service loop"),
    ParameterSpec("dynamics_service", str, "heeltoe_msgs/ComputeDynamics service of the service loop"),
    ParameterSpec("service_timeout", float, "s, deadline of one batch call", above=0.0, read_only=False),
    ParameterSpec("service_retries", int, "further attempts after a missed deadline", minimum=0, maximum=10,
                  read_only=False),
    ParameterSpec("service_availability_timeout", float, "s a service may be absent from the ROS graph before "
                  "an attempt fails", above=0.0, read_only=False),
    ParameterSpec("service_loop_chunk_size", int, "gaits per plan_gaits and compute_dynamics call; a generation goes "
                  "in chunks, pipelined", minimum=1, maximum=100_000, read_only=False),
    ParameterSpec("max_concurrent_goals", int, "goals running at once; more, or one identical to a running goal, "
                  "is aborted at once with the reason", minimum=1, maximum=3, read_only=False),
    ParameterSpec("min_goal_speed", float, "m/s: slowest goal speed accepted", above=0.0, read_only=False),
    ParameterSpec("max_goal_speed", float, "m/s: fastest goal speed accepted", above=0.0, read_only=False),
    ParameterSpec("max_population_size", int, "largest goal population_size accepted", minimum=2,
                  maximum=1_000_000, read_only=False),
    ParameterSpec("max_goal_generations", int, "largest goal max_generations accepted", minimum=1,
                  maximum=1_000_000, read_only=False),
    ParameterSpec("max_goal_evaluations", int, "largest population_size * max_generations accepted", minimum=1,
                  maximum=1_000_000_000, read_only=False),
    ParameterSpec("max_gaits_per_evaluation", int, "evaluate_gaits entries in one request", minimum=1,
                  maximum=1_000_000, read_only=False),
    ParameterSpec("population_size", int, "GA population (Eq. 19; even)", minimum=2, maximum=100_000,
                  read_only=False),
    ParameterSpec("crossover_probability", float, "GA crossover probability (Eq. 19)", minimum=0.0, maximum=1.0,
                  read_only=False),
    ParameterSpec("mutation_probability", float, "GA mutation probability (Eq. 19)", minimum=0.0, maximum=1.0,
                  read_only=False),
    ParameterSpec("max_generations", int, "GA generation cap", minimum=1, maximum=100_000, read_only=False),
    ParameterSpec("patience", int, "generations without improvement before stopping", minimum=1, maximum=100_000,
                  read_only=False),
    ParameterSpec("double_support_split", str, "default double-support force split", choices=SPLITS,
                  read_only=False),
    ParameterSpec("friction_coefficient", float, "Coulomb friction coefficient of the constrained split",
                  above=0.0, read_only=False),
    ParameterSpec("constraints", str, "realisable (every realisability check, feasibility-first ranking) or paper "
                  "(only the paper's three printed penalties)", choices=CONSTRAINT_SETTINGS, read_only=False),
    ParameterSpec("zmp_margin", float, "m the ZMP must keep inside the support interval (realisability)",
                  minimum=0.0, maximum=0.2, read_only=False),
    ParameterSpec("seed_reference_gaits", bool, "under realisable constraints, start the GA from Table 3's gait "
                  "and a stable reference gait too", read_only=False),
    ParameterSpec("energy_measure", str, "energy objective: consumed (positive), absolute or signed work",
                  choices=ENERGY_MEASURES, read_only=False),
    ParameterSpec("knee_min_angle", float, "rad: the singularity penalty's knee angle", minimum=0.0,
                  maximum=math.pi / 2, read_only=False),
    ParameterSpec("power_limit", float, "W per joint: an assumed actuator limit (see penalties.py)", above=0.0,
                  read_only=False),
    ParameterSpec("sample_rate", float, "Hz of the evaluated cycles", minimum=10.0, maximum=10_000.0,
                  read_only=False),
    ParameterSpec("in_process_workers", int, "processes for in_process evaluation (0: all cores, 1: serial)",
                  minimum=0, maximum=256, read_only=False),
    ParameterSpec("results_file", str, "JSON-lines file every result is appended to"),
    ParameterSpec("pattern_store", str, "SQLite pattern store each optimum is put into; empty: none"),
    ParameterSpec("physics_check", str, "which stored patterns get the MuJoCo check of their complete walk first: "
                  "all (optima and front members), optima (front members stored unverified), none",
                  choices=PHYSICS_CHECKS, read_only=False),
    ParameterSpec("physics_check_cycles", int, "gait cycles of the checked complete walk (the pattern server's "
                  "served_cycles)", minimum=1, maximum=20, read_only=False),
    ParameterSpec("checkpoint_dir", str, "folder of the goals' checkpoints"),
    ParameterSpec("feedback_subscribers", int, "before a goal's first generation, wait until this many feedback "
                  "subscribers are discovered (0: do not wait)", minimum=0, maximum=100, read_only=False),
    ParameterSpec("feedback_subscriber_wait", float, "s, longest such wait", minimum=0.0, maximum=600.0,
                  read_only=False),
)


_Found = TypeVar("_Found")
"""What a goal's search returns (an optimum or a front)."""


@dataclass(frozen=True)
class OptimizerSettings:
    """What the optimiser node reads, built from its declared parameters (SI units)."""

    urdf_path: str
    evaluation: EvaluationMode
    planner_service: str
    dynamics_service: str
    service_timeout: float
    service_retries: int
    service_availability_timeout: float
    service_loop_chunk_size: int
    max_concurrent_goals: int
    min_goal_speed: float
    max_goal_speed: float
    max_population_size: int
    max_goal_generations: int
    max_goal_evaluations: int
    max_gaits_per_evaluation: int
    population_size: int
    crossover_probability: float
    mutation_probability: float
    max_generations: int
    patience: int
    double_support_split: Split
    friction_coefficient: float
    constraints: Constraints
    zmp_margin: float
    seed_reference_gaits: bool
    energy_measure: EnergyMeasure
    knee_min_angle: float
    power_limit: float
    sample_rate: float
    in_process_workers: int
    results_file: str
    pattern_store: str
    physics_check: PhysicsCheck
    physics_check_cycles: int
    checkpoint_dir: str
    feedback_subscribers: int
    feedback_subscriber_wait: float

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> OptimizerSettings:  # values checked against the declared parameter types
        settings = cls(**{**values, "double_support_split": Split(values["double_support_split"]),
                          "energy_measure": EnergyMeasure(values["energy_measure"]),
                          "constraints": Constraints(values["constraints"]),
                          "evaluation": EvaluationMode(values["evaluation"]),
                          "physics_check": PhysicsCheck(values["physics_check"])})
        try:
            GAConfig(population_size=settings.population_size, max_generations=settings.max_generations,
                     patience=settings.patience)
        except ValueError as error:
            raise ParameterError(f"population_size, max_generations or patience: {error}") from None
        if settings.min_goal_speed > settings.max_goal_speed:
            raise ParameterError(f"min_goal_speed {settings.min_goal_speed} exceeds max_goal_speed "
                                 f"{settings.max_goal_speed}")
        return settings

    @property
    def loop_config(self) -> ServiceLoopConfig:
        return ServiceLoopConfig(planner_service=self.planner_service, dynamics_service=self.dynamics_service,
                                 timeout=self.service_timeout, retries=self.service_retries,
                                 availability_timeout=self.service_availability_timeout,
                                 chunk_size=self.service_loop_chunk_size)


def physics_note(metrics) -> str:
    """The stored pattern's physics verdict in a result message."""
    if metrics.physics is None:
        return "not physics-checked: served only with allow_unverified"
    if metrics.physics_passed:
        return "passed the physics check of its complete walk"
    return f"FAILED the physics check of its complete walk: {metrics.physics_reason}; served only with allow_unverified"


def metrics_to_message(metrics: GaitMetrics) -> GaitMetricsMsg:
    """GaitMetrics as its message, through the pattern record the store and server use."""
    return metrics_message(pattern_metrics(metrics), metrics.double_support_split)


class OptimizerNode(Node):
    def __init__(self, node_name: str = "optimizer_node", **node_options: Any) -> None:
        """``node_options``: rclpy ``Node``'s keyword arguments (e.g. ``parameter_overrides``)."""
        super().__init__(node_name, **node_options)
        self.parameters = NodeSettings(self, "heeltoe_optimizer", "optimizer.yaml", PARAMETERS,
                                       OptimizerSettings.from_parameters)
        settings = self.settings
        self.model = load_robot_model(settings.urdf_path or None)
        self.results_file = Path(settings.results_file)
        self.store_path = settings.pattern_store
        self.checkpoint_dir = Path(settings.checkpoint_dir)
        self.goals_lock = threading.Lock()
        self.running_goals: set[str] = set()
        """Identities (checkpoint names) of the goals running now."""
        # A goal's execution runs as an executor task outside these groups (rclpy's
        # ActionServer), so the action's goal, cancel and result services answer while it runs.
        self.action_server = ActionServer(
            self, OptimizeGait, "optimize_gait", execute_callback=self.execute_optimisation,
            goal_callback=lambda _: GoalResponse.ACCEPT, cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(EvaluateGaits, "evaluate_gaits", self.handle_evaluate_gaits,
                            callback_group=MutuallyExclusiveCallbackGroup())

    @property
    def settings(self) -> OptimizerSettings:
        """The latest accepted settings (read-only parameters never change)."""
        return self.parameters.current

    def wait_for_feedback_subscribers(self) -> None:
        """Hold a goal until this node has discovered ``feedback_subscribers`` subscribers of
        its feedback (at most ``feedback_subscriber_wait`` s).

        A subscriber's own view of this node says nothing of this node's view of it, and
        only a subscriber this node has discovered receives feedback: a recorder started
        shortly before would otherwise lose a fast goal's first generations.
        """
        wanted = self.settings.feedback_subscribers
        topic = self.resolve_topic_name("optimize_gait/_action/feedback")
        deadline = time.monotonic() + self.settings.feedback_subscriber_wait
        while self.count_subscribers(topic) < wanted:
            if time.monotonic() > deadline:
                self.get_logger().warning(f"{self.count_subscribers(topic)} of {wanted} feedback subscribers "
                                          f"after {self.settings.feedback_subscriber_wait} s; optimising anyway")
                return
            time.sleep(0.02)

    def evaluation_settings(self, objective: Objective, split: str) -> EvaluationSettings:
        """The node's evaluation settings for ``objective``, under ``split`` ('' the node's default)."""
        return EvaluationSettings(
            objective=objective,
            energy_measure=self.settings.energy_measure,
            split=Split(split) if split else self.settings.double_support_split,
            friction_coefficient=self.settings.friction_coefficient,
            constraints=self.settings.constraints,
            limits=RealisabilityLimits(zmp_margin=self.settings.zmp_margin,
                                       knee_min_angle=self.settings.knee_min_angle,
                                       power_limit=self.settings.power_limit),
            base=GaitParameters(sample_rate=self.settings.sample_rate),
            urdf_path=self.settings.urdf_path or None,
        )

    def goal_error(self, goal: OptimizeGait.Goal) -> str:
        """'' for a goal that can run, else what is wrong with it."""
        if not (math.isfinite(goal.speed) and goal.speed > 0.0):
            return f"speed must be a positive number of m/s, is {goal.speed}"
        low, high = self.settings.min_goal_speed, self.settings.max_goal_speed
        if not low <= goal.speed <= high:
            return f"speed {goal.speed:.6g} m/s lies outside the optimised range [{low:g}, {high:g}] m/s"
        if goal.objective not in (*OBJECTIVES, FRONT_OBJECTIVE):
            return f"objective must be one of {', '.join((*OBJECTIVES, FRONT_OBJECTIVE))}, is {quoted(goal.objective)}"
        population = goal.population_size or self.settings.population_size
        generations = goal.max_generations or self.settings.max_generations
        for name, value, limit in (
                ("population_size", population, self.settings.max_population_size),
                ("max_generations", generations, self.settings.max_goal_generations),
                ("population_size * max_generations", population * generations,
                 self.settings.max_goal_evaluations)):
            if value > limit:
                return f"{name} is {value}, more than this node's limit of {limit}"
        try:
            self.pareto_config(goal) if goal.objective == FRONT_OBJECTIVE else self.ga_config(goal)
        except ValueError as error:
            return f"GA settings: {error}"
        for name in ("crossover_probability", "mutation_probability"):
            value = getattr(goal, name)
            if value >= 0.0 and not value <= 1.0:
                return f"{name} must lie in [0, 1], is {value}"
        if goal.double_support_split not in ("", *SPLITS):
            return f"double_support_split must be {' or '.join(SPLITS)}, is {quoted(goal.double_support_split)}"
        return ""

    def ga_config(self, goal: OptimizeGait.Goal) -> GAConfig:
        defaults = GAConfig(population_size=self.settings.population_size,
                            max_generations=self.settings.max_generations,
                            patience=self.settings.patience)
        return replace(
            defaults,
            population_size=goal.population_size or defaults.population_size,
            max_generations=goal.max_generations or defaults.max_generations,
            crossover_probability=(goal.crossover_probability if goal.crossover_probability >= 0.0
                                   else self.settings.crossover_probability),
            mutation_probability=(goal.mutation_probability if goal.mutation_probability >= 0.0
                                  else self.settings.mutation_probability),
        )

    def execute_optimisation(self, goal_handle) -> OptimizeGait.Result:
        goal: OptimizeGait.Goal = goal_handle.request
        result = OptimizeGait.Result()
        problem = self.goal_error(goal)
        if problem:
            goal_handle.abort()
            result.message = problem
            return result
        if goal.objective == FRONT_OBJECTIVE:  # NSGA-II; the evaluation's objective is unused
            settings = self.evaluation_settings(Objective.MIN_ENERGY, goal.double_support_split)
            return self.run_admitted(goal_handle, goal, settings, self.pareto_config(goal), result,
                                     self.run_front_search)
        settings = self.evaluation_settings(goal.objective, goal.double_support_split)
        return self.run_admitted(goal_handle, goal, settings, self.ga_config(goal), result, self.run_goal)

    def run_admitted(self, goal_handle, goal: OptimizeGait.Goal, settings: EvaluationSettings,
                     config: GAConfig | ParetoConfig, result: OptimizeGait.Result,
                     run: Callable[..., OptimizeGait.Result]) -> OptimizeGait.Result:
        """Admit a goal by the goal policy (its identity, which names its checkpoint, must not be
        running), wait for feedback subscribers, make the checkpoint folder and the service loop (if
        evaluation is ``service_loop``), ``run(goal_handle, goal, settings, config, checkpoint, loop,
        result)`` it, release it."""
        identity = hashlib.sha256(f"{problem_key(goal.speed, settings)}|{config!r}|{goal.seed}".encode()).hexdigest()
        checkpoint = self.checkpoint_dir / f"{goal.objective}_{identity[:24]}.json"
        refusal = self.admit(checkpoint.name)
        if refusal:
            goal_handle.abort()
            result.message = refusal
            return result
        try:
            self.wait_for_feedback_subscribers()
            try:
                checkpoint.parent.mkdir(parents=True, exist_ok=True)
            except OSError as error:
                goal_handle.abort()
                result.message = f"checkpoint folder {checkpoint.parent} cannot be made: {error}"
                return result
            loop = None
            if self.settings.evaluation == EvaluationMode.SERVICE_LOOP:
                loop = ServiceLoopEvaluator(self, self.model, goal.speed, settings, self.settings.loop_config)
            return run(goal_handle, goal, settings, config, checkpoint, loop, result)
        finally:
            with self.goals_lock:
                self.running_goals.discard(checkpoint.name)

    def admit(self, identity: str) -> str:
        """Register a goal as running; '' if admitted, else why not (the goal policy)."""
        with self.goals_lock:
            if identity in self.running_goals:
                return (f"an identical goal is already running (checkpoint {identity}): wait for its result, "
                        "or send this goal again once it has ended to get the same optimum")
            if len(self.running_goals) >= self.settings.max_concurrent_goals:
                return (f"busy: {len(self.running_goals)} goal(s) running, max_concurrent_goals is "
                        f"{self.settings.max_concurrent_goals}; send the goal again when one has ended")
            self.running_goals.add(identity)
            return ""

    def run_search(self, search: Callable[[], _Found], what: str, goal_handle, result: OptimizeGait.Result,
                   checkpoint: Path, loop) -> _Found | None:
        """``search()`` under the goal's failure handling, or None with the goal aborted and the
        reason in ``result.message``: a service-loop failure keeps the checkpoint for a resume,
        any other error (e.g. an unreadable checkpoint) is reported, never an empty result.
        The service loop (if any) is closed either way."""
        try:
            return search()
        except ServiceCallError as error:  # the service loop's, or one of its calls'
            goal_handle.abort()
            result.message = f"{error}; the checkpoint {checkpoint} is kept: send the same goal to resume"
        except Exception as error:
            self.get_logger().error(f"{what} failed: {error!r}")
            goal_handle.abort()
            result.message = f"{what} failed: {error}"
        finally:
            if loop is not None:
                loop.close()
        return None

    def run_goal(self, goal_handle, goal: OptimizeGait.Goal, settings: EvaluationSettings, config: GAConfig,
                 checkpoint: Path, loop: ServiceLoopEvaluator | None,
                 result: OptimizeGait.Result) -> OptimizeGait.Result:
        """Run an admitted goal to its end (evaluated by ``loop``, or in process if None); every
        outcome is a result with a message."""
        feedback_sent = False

        def feedback(report: GenerationReport) -> None:
            nonlocal feedback_sent
            feedback_sent = True
            goal_handle.publish_feedback(OptimizeGait.Feedback(
                generation=report.record.generation, best_fitness=report.record.best_fitness,
                mean_fitness=report.record.mean_fitness, evaluations_per_second=report.evaluations_per_second,
                best_parameters=parameters_to_message(decode(report.best_individual, goal.speed, self.model,
                                                             settings.base))))

        options = RunOptions(evaluator=loop, processes=self.settings.in_process_workers or None,
                             checkpoint_path=checkpoint, on_generation=feedback,
                             should_cancel=lambda: goal_handle.is_cancel_requested, progress=False,
                             seed_reference_gaits=self.settings.seed_reference_gaits)
        optimum = self.run_search(lambda: optimise_gait(goal.speed, settings, config, goal.seed, options),
                                  "optimisation", goal_handle, result, checkpoint, loop)
        if optimum is None:
            return result
        if not feedback_sent and optimum.result.history:  # resumed from a finished checkpoint: no generation ran
            feedback(GenerationReport(optimum.result.history[-1], optimum.result.best_individual, 0.0))
        result.generations = optimum.result.generations
        first = optimum.first_realisable_generation
        result.first_realisable_generation = -1 if first is None else first
        result.best = self.pattern_of(optimum.parameters, optimum.metrics, goal.objective)
        recorded = self.record_result(goal, optimum, settings)
        if goal_handle.is_cancel_requested:  # best so far, not an optimum: returned, not stored
            goal_handle.canceled()
            result.message = f"cancelled after generation {optimum.result.generations}; best so far returned"
            result.message += f"; {recorded}" if recorded else ""
            return result
        if not result.best.joint_trajectory.points:  # e.g. a speed no gait of the box can walk
            goal_handle.abort()
            reasons = "; ".join(optimum.metrics.reasons) or "unknown"
            result.message = (f"no plannable gait found at {goal.speed:g} m/s after {optimum.result.generations} "
                              f"generations (best: {reasons}); nothing stored")
            result.message += f"; {recorded}" if recorded else ""
            return result
        stored, stored_message = self.store_result(goal, optimum, settings, config)
        problems = [text for text in (recorded, "" if stored else stored_message) if text]
        if problems:  # the optimum is in this result (best) and in the output that could be written
            goal_handle.abort()
            result.message = (f"stopped: {optimum.result.stop_reason}; " + "; ".join(problems)
                              + "; the optimum is kept in this result's best pattern")
            return result
        goal_handle.succeed()
        result.success = True
        result.message = f"stopped: {optimum.result.stop_reason}; {stored_message}"
        return result

    def pareto_config(self, goal: OptimizeGait.Goal) -> ParetoConfig:
        """NSGA-II settings of a goal: the GA's population, generations and variation."""
        ga = self.ga_config(goal)
        return ParetoConfig(population_size=ga.population_size, crossover_probability=ga.crossover_probability,
                            mutation_probability=ga.mutation_probability, max_generations=ga.max_generations,
                            patience=ga.patience)

    def run_front_search(self, goal_handle, goal: OptimizeGait.Goal, settings: EvaluationSettings,
                         config: ParetoConfig, checkpoint: Path, loop: ServiceLoopEvaluator | None,
                         result: OptimizeGait.Result) -> OptimizeGait.Result:
        """Run an admitted "pareto" goal (NSGA-II at the goal's speed; feedback carries hypervolume
        and front size; evaluated by ``loop``, or in process if None) to its end; every outcome is a
        result with a message."""
        def feedback(report: ParetoReport) -> None:
            message = OptimizeGait.Feedback(generation=report.record.generation,
                                            evaluations_per_second=report.evaluations_per_second,
                                            hypervolume=report.record.hypervolume / 1000.0,
                                            front_size=report.record.front_size)
            if report.front:
                message.best_parameters = parameters_to_message(
                    decode(report.front[0].genome, goal.speed, self.model, settings.base))
            goal_handle.publish_feedback(message)

        options = RunOptions(evaluator=MetricsLoopPoints(loop) if loop is not None else None,
                             processes=self.settings.in_process_workers or None, checkpoint_path=checkpoint,
                             on_generation=feedback,  # type: ignore[arg-type]  # a ParetoReport callback
                             should_cancel=lambda: goal_handle.is_cancel_requested, progress=False)
        front = self.run_search(lambda: optimise_front(goal.speed, settings, config, goal.seed, options),
                                "front search", goal_handle, result, checkpoint, loop)
        if front is None:
            return result
        result.generations = front.result.generations
        result.front = [self.pattern_of(p, m, FRONT_OBJECTIVE) for p, m in zip(front.parameters, front.metrics)]
        if result.front:
            result.best = result.front[0]
        result.hypervolume = front.result.history[-1].hypervolume / 1000.0
        result.reference_energy = config.reference.energy_per_metre
        result.reference_margin = config.reference.stability_margin_mm / 1000.0
        try:
            self.record_front(goal, front, settings)
            recorded = ""
        except OSError as error:
            recorded = f"results file {self.results_file} not written: {error}"
            self.get_logger().error(recorded)
        if goal_handle.is_cancel_requested:  # a front so far: returned, not stored
            goal_handle.canceled()
            result.message = f"cancelled after generation {front.result.generations}; front so far returned"
            return result
        stored_ok, stored = self.store_front(goal, front, settings, config)
        goal_handle.succeed()
        result.success = stored_ok and not recorded
        result.message = "; ".join(part for part in (
            f"stopped: {front.result.stop_reason}; {len(front.result.front)} front members; {stored}", recorded) if part)
        if not result.success:
            result.message += " (the front is in this result)"
        return result

    def store_front(self, goal: OptimizeGait.Goal, front: GaitFront, settings: EvaluationSettings,
                    config: ParetoConfig) -> tuple[bool, str]:
        """Put every front member into the pattern store as one front, if a store is configured:
        (stored or nothing to store, what happened)."""
        if not self.store_path:
            return True, "no pattern store configured"
        if not front.parameters:
            return True, "empty front not stored"
        try:
            members = [replace(walking_pattern(p, m, self.model, settings, config, goal.seed), objective=FRONT_OBJECTIVE)
                       for p, m in zip(front.parameters, front.metrics)]
            if self.settings.physics_check == PhysicsCheck.ALL:
                from heeltoe_optimizer.walk_check import verified_pattern  # MuJoCo: imported once first needed

                members = [verified_pattern(member, self.model, self.settings.physics_check_cycles)
                           for member in members]
            Path(self.store_path).parent.mkdir(parents=True, exist_ok=True)
            with PatternStore(self.store_path, self.model.fingerprint) as store:
                front_id = store.put_front(
                    members, seed=goal.seed, hypervolume=front.result.history[-1].hypervolume,
                    reference=asdict(front.result.reference),
                    settings={"split": settings.split, "energy_measure": settings.energy_measure, **asdict(config)})
        except (GaitPlanningError, PatternStoreError, OSError, sqlite3.Error) as error:
            self.get_logger().error(f"front not stored: {error}")
            return False, f"front not stored: {error}"
        passed = sum(member.metrics.physics_passed for member in members)
        checked = (f"{passed} of {len(members)} passed the physics check" if self.settings.physics_check == PhysicsCheck.ALL
                   else "members not physics-checked (physics_check: " + self.settings.physics_check + ")")
        return True, f"stored as front {front_id} in {self.store_path} ({checked})"

    def record_front(self, goal: OptimizeGait.Goal, front: GaitFront, settings: EvaluationSettings) -> None:
        """Append a front search's outcome to the results file (JSON line): per-generation
        hypervolume (J/m x mm) and front size, and every member."""
        line = {
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "objective": FRONT_OBJECTIVE, "speed": goal.speed, "seed": goal.seed,
            "generations": front.result.generations, "stop_reason": str(front.result.stop_reason),
            "double_support_split": settings.split, "reference": asdict(front.result.reference),
            "hypervolume_per_generation": [r.hypervolume for r in front.result.history],
            "front_size_per_generation": [r.front_size for r in front.result.history],
            "front": [{"parameters": asdict(p), "energy_per_metre": m.energy_per_metre,
                       "stability_margin_mm": m.stability_margin_mm} for p, m in zip(front.parameters, front.metrics)],
            "robot_model_fingerprint": self.model.fingerprint,
        }
        self.results_file.parent.mkdir(parents=True, exist_ok=True)
        with open(self.results_file, "a") as results:
            results.write(json.dumps(line) + "\n")

    def store_result(self, goal: OptimizeGait.Goal, optimum: GaitOptimum, settings: EvaluationSettings,
                     config: GAConfig) -> tuple[bool, str]:
        """Put the optimum into the pattern store, if one is configured: (stored or none configured, what happened)."""
        if not self.store_path:
            return True, "no pattern store configured"
        replaced = ""
        try:
            pattern = walking_pattern(optimum.parameters, optimum.metrics, self.model, settings, config, goal.seed)
            if self.settings.physics_check != PhysicsCheck.NONE:
                from heeltoe_optimizer.walk_check import first_passing, verified_pattern  # MuJoCo: imported once

                pattern = verified_pattern(pattern, self.model, self.settings.physics_check_cycles)
                # The paper's literal setting keeps its own optimum, labelled, for reproduction.
                fall_back = settings.constraints == Constraints.REALISABLE and not pattern.metrics.physics_passed
                runner_up = None if not fall_back else first_passing(
                    runner_up_patterns(optimum.result, goal.speed, self.model, settings, config, goal.seed),
                    self.model, self.settings.physics_check_cycles)
                if runner_up is not None:
                    rank, chosen = runner_up
                    replaced = (f"the GA's optimum failed the physics check of its complete walk "
                                f"({pattern.metrics.physics_reason}); stored instead its realisable runner-up "
                                f"{rank + 1} of the hall of fame ({chosen.metrics.energy_per_metre:.2f} J/m, margin "
                                f"{chosen.metrics.stability_margin_mm:.1f} mm), which ")
                    pattern = chosen
            Path(self.store_path).parent.mkdir(parents=True, exist_ok=True)
            with PatternStore(self.store_path, self.model.fingerprint) as store:
                pattern_id = store.put(pattern)
        except (GaitPlanningError, PatternStoreError, sqlite3.Error, OSError) as error:  # e.g. a full disk
            self.get_logger().error(f"optimum not stored: {error}")
            return False, f"optimum NOT stored in {self.store_path}: {error}"
        return True, f"stored as pattern {pattern_id} in {self.store_path} ({replaced}{physics_note(pattern.metrics)})"

    def pattern_of(self, params: GaitParameters, metrics: GaitMetrics, objective: str) -> GaitPattern:
        """The planned pattern of ``params`` with its metrics (parameters only if unplannable)."""
        try:
            pattern = cycle_to_message(plan_cycle(params, self.model), objective)
        except GaitPlanningError:
            pattern = GaitPattern(parameters=parameters_to_message(params), objective=objective)
        pattern.metrics = metrics_to_message(metrics)
        return pattern

    def evaluate(self, gaits: list[GaitParameters], settings: EvaluationSettings) -> list[GaitMetrics]:
        """Metrics of each gait, by the configured evaluation mode."""
        if self.settings.evaluation == EvaluationMode.IN_PROCESS:
            return [evaluate_gait(gait, self.model, settings) for gait in gaits]
        loop = ServiceLoopEvaluator(self, self.model, gaits[0].speed if gaits else 0.0, settings, self.settings.loop_config)
        try:
            return loop.evaluate(gaits)
        finally:
            loop.close()

    def record_result(self, goal: OptimizeGait.Goal, optimum: GaitOptimum, settings: EvaluationSettings) -> str:
        """Append the result to the results file (JSON lines); '' if written, else why not.
        Its metrics are ``PatternMetrics.to_dict``'s, as the store keeps them (before the physics check)."""
        line = {
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "objective": goal.objective, "speed": goal.speed, "seed": goal.seed,
            "generations": optimum.result.generations, "stop_reason": str(optimum.result.stop_reason),
            "double_support_split": settings.split, "parameters": asdict(optimum.parameters),
            **pattern_metrics(optimum.metrics).to_dict(),
            "first_realisable_generation": optimum.first_realisable_generation,
            "robot_model_fingerprint": self.model.fingerprint,
        }
        try:
            self.results_file.parent.mkdir(parents=True, exist_ok=True)
            with open(self.results_file, "a") as results:
                results.write(json.dumps(line) + "\n")
        except OSError as error:  # e.g. a full disk or a read-only folder
            self.get_logger().error(f"results file not written: {error}")
            return f"results file {self.results_file} NOT written: {error}"
        return ""

    def handle_evaluate_gaits(self, request: EvaluateGaits.Request,
                              response: EvaluateGaits.Response) -> EvaluateGaits.Response:
        split = request.double_support_split
        if split not in ("", *SPLITS):
            response.message = f"double_support_split must be {' or '.join(SPLITS)}, is {quoted(split)}"
            return response
        limit = self.settings.max_gaits_per_evaluation
        if len(request.parameters) > limit:
            response.message = f"parameters: {len(request.parameters)} gaits, more than max_gaits_per_evaluation {limit}"
            return response
        settings = self.evaluation_settings(Objective.MIN_ENERGY, split)
        try:
            outcomes = self.evaluate([parameters_from_message(p) for p in request.parameters], settings)
        except ServiceCallError as error:  # the service loop's, or one of its calls'
            response.message = str(error)
            return response
        except Exception as error:  # a bug must not take the node down
            self.get_logger().error(f"evaluate_gaits failed unexpectedly: {error!r}")
            response.message = f"internal error: {error!r}"
            return response
        response.metrics = [metrics_to_message(metrics) for metrics in outcomes]
        response.success = True
        return response


def main(args: list[str] | None = None) -> int:
    return run_node("optimizer_node", OptimizerNode, args, (RobotModelError,), threads=EXECUTOR_THREADS)


if __name__ == "__main__":
    raise SystemExit(main())
