"""ROS 2 node running gait optimisations: the OptimizeGait action and EvaluateGaits.

Each GA generation is evaluated as one batch, through the planner and dynamics
services (``evaluation: service_loop``, the default) or in this process
(``in_process``); both score with the same code.  Feedback after every generation
(generation, best and mean fitness, evaluations per second); a cancelled goal stops
after the running generation and keeps its checkpoint.  Results go to
``results_file`` (JSON lines) and, when ``pattern_store`` names one, into the pattern
store with the full sampled pattern.
Parameters and their defaults: config/optimizer.yaml.

The action runs in its own callback group on a multithreaded executor, so that the
service clients' responses are processed while a goal waits for them.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from heeltoe_dynamics.contacts import SPLITS
from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.msg import GaitMetrics as GaitMetricsMsg
from heeltoe_msgs.msg import GaitPattern
from heeltoe_msgs.srv import EvaluateGaits
from heeltoe_optimizer.evaluation import CONSTRAINT_SETTINGS, OBJECTIVES, EvaluationSettings, GaitMetrics, evaluate_gait
from heeltoe_optimizer.genetic import GAConfig, GenerationReport
from heeltoe_optimizer.optimisation import GaitOptimum, RunOptions, optimise_gait, problem_key
from heeltoe_optimizer.optimum_pattern import walking_pattern
from heeltoe_optimizer.pareto import (
    GaitFront,
    MetricsLoopPoints,
    ParetoConfig,
    ParetoReport,
    optimise_front,
)
from heeltoe_optimizer.pattern_store import FRONT_OBJECTIVE, PatternStore, PatternStoreError
from heeltoe_optimizer.realisability import RealisabilityLimits
from heeltoe_optimizer.search_space import decode
from heeltoe_optimizer.service_client import ServiceCallError
from heeltoe_optimizer.service_loop import ServiceLoopConfig, ServiceLoopEvaluator
from heeltoe_planner.errors import GaitPlanningError
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.messages import cycle_to_message, parameters_from_message, parameters_to_message
from heeltoe_planner.node_main import run_node
from heeltoe_planner.node_parameters import declare_from_yaml
from heeltoe_planner.robot_model import JOINT_NAMES, RobotModelError, load_robot_model

EVALUATION_MODES = ("service_loop", "in_process")


def metrics_to_message(metrics: GaitMetrics) -> GaitMetricsMsg:
    """GaitMetrics as its message (margin converted from mm to m; NaN where unplanned)."""
    checks = () if metrics.realisability is None else metrics.realisability.checks
    return GaitMetricsMsg(
        energy_per_metre=metrics.energy_per_metre,
        energy_per_metre_absolute=metrics.energy_per_metre_absolute,
        net_work_per_metre=metrics.net_work_per_metre,
        stability_margin=metrics.stability_margin_mm / 1000.0,
        feasible=metrics.feasible,
        infeasibility_reasons=metrics.reasons,
        joint_names=list(JOINT_NAMES),
        peak_torque=[float(v) for v in metrics.peak_torque],
        peak_power=[float(v) for v in metrics.peak_power],
        double_support_split=metrics.double_support_split,
        constraints=metrics.constraints,
        realisable=metrics.realisable,
        checks_passed=[str(check.kind) for check in checks if check.passed],
        realisability_reasons=([v.reason for v in metrics.violations] if metrics.realisability is None else
                               [f"{check.kind}: {check.detail}" for check in checks if not check.passed]),
    )


class OptimizerNode(Node):
    def __init__(self) -> None:
        super().__init__("optimizer_node")
        settings = declare_from_yaml(self, "heeltoe_optimizer", "optimizer.yaml")
        self.settings = settings
        self.model = load_robot_model(settings["urdf_path"] or None)
        if settings["evaluation"] not in EVALUATION_MODES:
            raise ValueError(f"evaluation must be one of {EVALUATION_MODES}, is '{settings['evaluation']}'")
        if settings["constraints"] not in CONSTRAINT_SETTINGS:
            raise ValueError(f"constraints must be one of {CONSTRAINT_SETTINGS}, is '{settings['constraints']}'")
        self.loop_config = ServiceLoopConfig(
            planner_service=settings["planner_service"], dynamics_service=settings["dynamics_service"],
            timeout=float(settings["service_timeout"]), retries=int(settings["service_retries"]))
        self.results_file = Path(settings["results_file"])
        self.store_path = settings["pattern_store"]
        self.checkpoint_dir = Path(settings["checkpoint_dir"])
        group = MutuallyExclusiveCallbackGroup()
        self.action_server = ActionServer(
            self, OptimizeGait, "optimize_gait", execute_callback=self.execute_optimisation,
            goal_callback=lambda _: GoalResponse.ACCEPT, cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=group)
        self.create_service(EvaluateGaits, "evaluate_gaits", self.handle_evaluate_gaits, callback_group=group)

    def wait_for_feedback_subscribers(self) -> None:
        """Hold a goal until this node has discovered ``feedback_subscribers`` subscribers of
        its feedback (at most ``feedback_subscriber_wait`` s).

        A subscriber's own view of this node says nothing of this node's view of it, and
        only a subscriber this node has discovered receives feedback: a recorder started
        shortly before would otherwise lose a fast goal's first generations.
        """
        wanted = int(self.settings["feedback_subscribers"])
        topic = self.resolve_topic_name("optimize_gait/_action/feedback")
        deadline = time.monotonic() + float(self.settings["feedback_subscriber_wait"])
        while self.count_subscribers(topic) < wanted:
            if time.monotonic() > deadline:
                self.get_logger().warning(f"{self.count_subscribers(topic)} of {wanted} feedback subscribers "
                                          f"after {self.settings['feedback_subscriber_wait']} s; optimising anyway")
                return
            time.sleep(0.02)

    def evaluation_settings(self, objective: str, split: str) -> EvaluationSettings:
        return EvaluationSettings(
            objective=objective,
            energy_measure=self.settings["energy_measure"],
            split=split or self.settings["double_support_split"],
            friction_coefficient=float(self.settings["friction_coefficient"]),
            constraints=self.settings["constraints"],
            limits=RealisabilityLimits(zmp_margin=float(self.settings["zmp_margin"]),
                                       knee_min_angle=float(self.settings["knee_min_angle"]),
                                       power_limit=float(self.settings["power_limit"])),
            base=GaitParameters(sample_rate=float(self.settings["sample_rate"])),
            urdf_path=self.settings["urdf_path"] or None,
        )

    def goal_error(self, goal: OptimizeGait.Goal) -> str:
        """'' for a goal that can run, else what is wrong with it."""
        if not (math.isfinite(goal.speed) and goal.speed > 0.0):
            return f"speed must be a positive number of m/s, is {goal.speed}"
        if goal.objective not in (*OBJECTIVES, FRONT_OBJECTIVE):
            return f"objective must be one of {(*OBJECTIVES, FRONT_OBJECTIVE)}, is '{goal.objective}'"
        try:
            self.pareto_config(goal) if goal.objective == FRONT_OBJECTIVE else self.ga_config(goal)
        except ValueError as error:
            return f"GA settings: {error}"
        for name in ("crossover_probability", "mutation_probability"):
            value = getattr(goal, name)
            if value >= 0.0 and not value <= 1.0:
                return f"{name} must lie in [0, 1], is {value}"
        if goal.double_support_split not in ("", *SPLITS):
            return f"double_support_split must be pseudoinverse or constrained, is '{goal.double_support_split}'"
        return ""

    def ga_config(self, goal: OptimizeGait.Goal) -> GAConfig:
        defaults = GAConfig(population_size=int(self.settings["population_size"]),
                            max_generations=int(self.settings["max_generations"]),
                            patience=int(self.settings["patience"]))
        return replace(
            defaults,
            population_size=goal.population_size or defaults.population_size,
            max_generations=goal.max_generations or defaults.max_generations,
            crossover_probability=(goal.crossover_probability if goal.crossover_probability >= 0.0
                                   else float(self.settings["crossover_probability"])),
            mutation_probability=(goal.mutation_probability if goal.mutation_probability >= 0.0
                                  else float(self.settings["mutation_probability"])),
        )

    def execute_optimisation(self, goal_handle) -> OptimizeGait.Result:
        goal: OptimizeGait.Goal = goal_handle.request
        result = OptimizeGait.Result()
        problem = self.goal_error(goal)
        if problem:
            goal_handle.abort()
            result.message = problem
            return result
        self.wait_for_feedback_subscribers()
        if goal.objective == FRONT_OBJECTIVE:
            return self.execute_front_search(goal_handle, goal, result)
        settings = self.evaluation_settings(goal.objective, goal.double_support_split)
        loop = None
        if self.settings["evaluation"] == "service_loop":
            loop = ServiceLoopEvaluator(self, self.model, goal.speed, settings, self.loop_config)
        config = self.ga_config(goal)
        identity = hashlib.sha256(f"{problem_key(goal.speed, settings)}|{config!r}|{goal.seed}".encode()).hexdigest()
        checkpoint = self.checkpoint_dir / f"{goal.objective}_{3.6 * goal.speed:.3f}kmh_{identity[:16]}.pkl"
        checkpoint.parent.mkdir(parents=True, exist_ok=True)

        def feedback(report: GenerationReport) -> None:
            goal_handle.publish_feedback(OptimizeGait.Feedback(
                generation=report.record.generation, best_fitness=report.record.best_fitness,
                mean_fitness=report.record.mean_fitness, evaluations_per_second=report.evaluations_per_second,
                best_parameters=parameters_to_message(decode(report.best_individual, goal.speed, self.model,
                                                             settings.base))))

        options = RunOptions(evaluator=loop, processes=int(self.settings["in_process_workers"]) or None,
                             checkpoint_path=checkpoint, on_generation=feedback,
                             should_cancel=lambda: goal_handle.is_cancel_requested, progress=False,
                             seed_reference_gaits=bool(self.settings["seed_reference_gaits"]))
        try:
            optimum = optimise_gait(goal.speed, settings, config, goal.seed, options)
        except ServiceCallError as error:  # the service loop's, or one of its calls'
            goal_handle.abort()
            result.message = f"{error}; the checkpoint {checkpoint} is kept: send the same goal to resume"
            return result
        except Exception as error:  # e.g. an unreadable checkpoint: report it, never an empty result
            self.get_logger().error(f"optimisation failed: {error!r}")
            goal_handle.abort()
            result.message = f"optimisation failed: {error}"
            return result
        finally:
            if loop is not None:
                loop.close()
        result.generations = optimum.result.generations
        first = optimum.first_realisable_generation
        result.first_realisable_generation = -1 if first is None else first
        result.best = self.pattern_of(optimum.parameters, optimum.metrics, goal.objective)
        self.record_result(goal, optimum, settings)
        if goal_handle.is_cancel_requested:  # best so far, not an optimum: returned, not stored
            goal_handle.canceled()
            result.message = f"cancelled after generation {optimum.result.generations}; best so far returned"
            return result
        stored = self.store_result(goal, optimum, settings, config)
        goal_handle.succeed()
        result.success = True
        result.message = f"stopped: {optimum.result.stop_reason}; {stored}"
        return result

    def pareto_config(self, goal: OptimizeGait.Goal) -> ParetoConfig:
        """NSGA-II settings of a goal: the GA's population, generations and variation."""
        ga = self.ga_config(goal)
        return ParetoConfig(population_size=ga.population_size, crossover_probability=ga.crossover_probability,
                            mutation_probability=ga.mutation_probability, max_generations=ga.max_generations,
                            patience=ga.patience)

    def execute_front_search(self, goal_handle, goal: OptimizeGait.Goal,
                             result: OptimizeGait.Result) -> OptimizeGait.Result:
        """A "pareto" goal: NSGA-II at the goal's speed; feedback carries hypervolume and front size."""
        settings = self.evaluation_settings("min_energy", goal.double_support_split)  # objective unused
        config = self.pareto_config(goal)
        loop = None
        if self.settings["evaluation"] == "service_loop":
            loop = ServiceLoopEvaluator(self, self.model, goal.speed, settings, self.loop_config)
        identity = hashlib.sha256(f"{problem_key(goal.speed, settings)}|{config!r}|{goal.seed}".encode()).hexdigest()
        checkpoint = self.checkpoint_dir / f"pareto_{3.6 * goal.speed:.3f}kmh_{identity[:16]}.ckpt"
        checkpoint.parent.mkdir(parents=True, exist_ok=True)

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
                             processes=int(self.settings["in_process_workers"]) or None, checkpoint_path=checkpoint,
                             on_generation=feedback,  # type: ignore[arg-type]  # a ParetoReport callback
                             should_cancel=lambda: goal_handle.is_cancel_requested, progress=False)
        try:
            front = optimise_front(goal.speed, settings, config, goal.seed, options)
        except ServiceCallError as error:
            goal_handle.abort()
            result.message = f"{error}; the checkpoint {checkpoint} is kept: send the same goal to resume"
            return result
        except Exception as error:  # e.g. an unreadable checkpoint: report it, never an empty result
            self.get_logger().error(f"front search failed: {error!r}")
            goal_handle.abort()
            result.message = f"front search failed: {error}"
            return result
        finally:
            if loop is not None:
                loop.close()
        result.generations = front.result.generations
        result.front = [self.pattern_of(p, m, FRONT_OBJECTIVE) for p, m in zip(front.parameters, front.metrics)]
        if result.front:
            result.best = result.front[0]
        result.hypervolume = front.result.history[-1].hypervolume / 1000.0
        result.reference_energy = config.reference.energy_per_metre
        result.reference_margin = config.reference.stability_margin_mm / 1000.0
        self.record_front(goal, front, settings)
        if goal_handle.is_cancel_requested:  # a front so far: returned, not stored
            goal_handle.canceled()
            result.message = f"cancelled after generation {front.result.generations}; front so far returned"
            return result
        stored = self.store_front(goal, front, settings, config)
        goal_handle.succeed()
        result.success = True
        result.message = f"stopped: {front.result.stop_reason}; {len(front.result.front)} front members; {stored}"
        return result

    def store_front(self, goal: OptimizeGait.Goal, front: GaitFront, settings: EvaluationSettings,
                    config: ParetoConfig) -> str:
        """Put every front member into the pattern store as one front, if a store is configured."""
        if not self.store_path:
            return "no pattern store configured"
        if not front.parameters:
            return "empty front not stored"
        try:
            members = [replace(walking_pattern(p, m, self.model, settings, config, goal.seed), objective=FRONT_OBJECTIVE)
                       for p, m in zip(front.parameters, front.metrics)]
            Path(self.store_path).parent.mkdir(parents=True, exist_ok=True)
            with PatternStore(self.store_path, self.model.fingerprint) as store:
                front_id = store.put_front(
                    members, seed=goal.seed, hypervolume=front.result.history[-1].hypervolume,
                    reference=asdict(front.result.reference),
                    settings={"split": settings.split, "energy_measure": settings.energy_measure, **asdict(config)})
        except (GaitPlanningError, PatternStoreError) as error:
            self.get_logger().error(f"front not stored: {error}")
            return f"front not stored: {error}"
        return f"stored as front {front_id} in {self.store_path}"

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
                     config: GAConfig) -> str:
        """Put the optimum into the pattern store, if one is configured; says what happened."""
        if not self.store_path:
            return "no pattern store configured"
        try:
            pattern = walking_pattern(optimum.parameters, optimum.metrics, self.model, settings, config, goal.seed)
            Path(self.store_path).parent.mkdir(parents=True, exist_ok=True)
            with PatternStore(self.store_path, self.model.fingerprint) as store:
                pattern_id = store.put(pattern)
        except (GaitPlanningError, PatternStoreError) as error:
            self.get_logger().error(f"optimum not stored: {error}")
            return f"optimum not stored: {error}"
        return f"stored as pattern {pattern_id} in {self.store_path}"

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
        if self.settings["evaluation"] == "in_process":
            return [evaluate_gait(gait, self.model, settings) for gait in gaits]
        loop = ServiceLoopEvaluator(self, self.model, gaits[0].speed if gaits else 0.0, settings, self.loop_config)
        try:
            return loop.evaluate(gaits)
        finally:
            loop.close()

    def record_result(self, goal: OptimizeGait.Goal, optimum: GaitOptimum, settings: EvaluationSettings) -> None:
        """Append the result to the results file (JSON lines)."""
        metrics = optimum.metrics
        line = {
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "objective": goal.objective, "speed": goal.speed, "seed": goal.seed,
            "generations": optimum.result.generations, "stop_reason": str(optimum.result.stop_reason),
            "double_support_split": settings.split, "parameters": asdict(optimum.parameters),
            "energy_per_metre": metrics.energy_per_metre, "stability_margin_mm": metrics.stability_margin_mm,
            "feasible": metrics.feasible, "reasons": metrics.reasons, "constraints": settings.constraints,
            "realisable": metrics.realisable, "first_realisable_generation": optimum.first_realisable_generation,
            "checks": [] if metrics.realisability is None else metrics.realisability.to_dicts(),
            "robot_model_fingerprint": self.model.fingerprint,
        }
        self.results_file.parent.mkdir(parents=True, exist_ok=True)
        with open(self.results_file, "a") as results:
            results.write(json.dumps(line) + "\n")

    def handle_evaluate_gaits(self, request: EvaluateGaits.Request,
                              response: EvaluateGaits.Response) -> EvaluateGaits.Response:
        split = request.double_support_split
        if split not in ("", *SPLITS):
            response.message = f"double_support_split must be pseudoinverse or constrained, is '{split}'"
            return response
        settings = self.evaluation_settings("min_energy", split)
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
    return run_node("optimizer_node", OptimizerNode, args, (RobotModelError, ValueError), threads=4)


if __name__ == "__main__":
    raise SystemExit(main())
