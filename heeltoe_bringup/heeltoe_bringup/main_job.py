"""The main job: run the node suite, optimise, store, serve to a controller, record, report.

``scripts/run.sh`` calls this.  It starts the planner, dynamics, optimiser and
recorder nodes as separate processes (as on a robot), optimises both objectives at
each default speed through the service loop, stores every optimum, starts the
pattern server, has a sample controller client request a pattern and check the
JointTrajectory it receives (the pattern's complete walk, from standing to standing)
against joint_trajectory_controller's rules and its walk in MuJoCo, plans the
best gait once more so its torques, wrenches and ZMP are recorded, stops the
recorder (the bag is closed), and writes a report folder.  At each speed it also
computes a Pareto front (energy against realisability margin, NSGA-II, goal objective
"pareto"), stores it, and the sample controller asks the front for "least energy with a
margin of at least 20 mm".  The optimiser checks the complete walk of every pattern it
stores, optima and front members, in MuJoCo first (``physics_check: all``), so the front
request is answered from members that passed.  The summary gives every stored pattern's
verdict.  ``--single-process``
composes the same nodes in one executor instead.  Ctrl-C stops everything cleanly.

Defaults are small enough for a few minutes on 2 cores and optimise REALISABLE gaits
(constrained double-support split, every realisability check a constraint, see
heeltoe_optimizer.realisability); only realisable patterns are served.  Two switches:

- ``--paper`` selects the paper's GA SIZE (population 100, crossover 0.8, mutation 0.2; the
  GA's default cap of 100 generations, the paper gives none; 0.5-2 km/h);
- ``--paper-setting`` selects the paper's MODELLING, its literal reading: the
  pseudoinverse split (Eq. 14, not physically consistent) and only the three printed
  penalties.  Its optima are still checked, labelled in every output, and the sample
  controller asks for the served one with ``allow_unrealisable`` (reproduction only).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from heeltoe_bringup.node_table import NODES, SUITE, wired_parameters
from heeltoe_dynamics.contacts import SPLITS, Split
from heeltoe_optimizer.evaluation import Constraints
from heeltoe_optimizer.evaluators import EvaluationMode
from heeltoe_optimizer.genetic import DEFAULT_MAX_GENERATIONS, PAPER_POPULATION_SIZE
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective
from heeltoe_ros.ros_environment import apply_to_this_process

if TYPE_CHECKING:  # rclpy is imported only once the run's ROS environment is set
    from heeltoe_optimizer.ros.service_client import ServiceClient

SERVICE_WAIT = 60.0
"""s to wait for a started node's services (the first run generates the dynamics code)."""


@dataclass(frozen=True)
class RunSettings:
    """What one run does; speeds in m/s."""

    output: Path
    speeds: tuple[float, ...]
    objectives: tuple[Objective, ...] = OBJECTIVES
    population_size: int = 16
    max_generations: int = 6
    seed: int = 1
    double_support_split: Split = Split.CONSTRAINED
    constraints: Constraints = Constraints.REALISABLE
    """REALISABLE, or PAPER (--paper-setting): see heeltoe_optimizer.evaluation."""
    single_process: bool = False
    served_speed: float = field(default=1.0 / 3.6)
    front_population: int = 24
    """NSGA-II population of the front at each speed (a multiple of 4); 0: no fronts."""
    front_generations: int = 18
    """NSGA-II generation cap of each front (fewer leave fronts of 2-9 members at the default speeds)."""
    paper_sweep: Path = Path("docs/reproduction/sweep.json")
    """The reproduction sweep whose paper-setting optima the fronts figure marks (if it exists)."""

    @property
    def store_path(self) -> Path:
        return self.output / "patterns.sqlite3"

    @property
    def bag_dir(self) -> Path:
        return self.output / "bag"

    @property
    def report_dir(self) -> Path:
        return self.output / "report"

    @property
    def results_file(self) -> Path:
        return self.output / "optimisation_results.jsonl"


def parse_arguments(argv: list[str] | None) -> RunSettings:
    parser = argparse.ArgumentParser(prog="scripts/run.sh", description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=Path("output/run"), help="folder for every output")
    parser.add_argument("--speeds-kmh", type=float, nargs="+", help="walking speeds (km/h); default 0.5 1 1.5")
    parser.add_argument("--population", type=int, help=f"GA population (default {RunSettings.population_size}; "
                                                        f"--paper: {PAPER_POPULATION_SIZE})")
    parser.add_argument("--generations", type=int, help=f"GA generation cap (default {RunSettings.max_generations}; "
                                                         f"--paper: {DEFAULT_MAX_GENERATIONS})")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--split", type=Split, choices=SPLITS,
                        help="double-support split of the dynamics (default constrained; --paper-setting: "
                             "pseudoinverse, not physically consistent)")
    parser.add_argument("--paper", action="store_true",
                        help=f"the paper's GA size: population {PAPER_POPULATION_SIZE}, up to {DEFAULT_MAX_GENERATIONS} "
                             "generations, 0.5 to 2 km/h in 0.25 steps")
    parser.add_argument("--paper-setting", action="store_true",
                        help="the paper's literal modelling: pseudoinverse split, only the three printed penalties "
                             "(optima may be unrealisable; labelled)")
    parser.add_argument("--front-population", type=int, default=RunSettings.front_population,
                        help="NSGA-II population of the Pareto front at each speed (multiple of 4; 0: no fronts)")
    parser.add_argument("--front-generations", type=int, default=RunSettings.front_generations,
                        help="NSGA-II generation cap of each front")
    parser.add_argument("--paper-sweep", type=Path, default=RunSettings.paper_sweep,
                        help="sweep.json (studies sweep) whose paper-setting optima the fronts figure marks")
    parser.add_argument("--single-process", action="store_true", help="compose the nodes in one process")
    args = parser.parse_args(argv)
    speeds_kmh = args.speeds_kmh or ([0.5 + 0.25 * k for k in range(7)] if args.paper else [0.5, 1.0, 1.5])
    if any(not (math.isfinite(v) and v > 0.0) for v in speeds_kmh):
        parser.error(f"speeds must be positive km/h, got {speeds_kmh}")
    population = args.population or (PAPER_POPULATION_SIZE if args.paper else RunSettings.population_size)
    if population < 2 or population % 2:
        parser.error(f"--population must be an even number >= 2, got {population}")
    if args.front_population < 0 or args.front_population % 4 or args.front_generations < 1:
        parser.error(f"--front-population must be 0 or a multiple of 4 and --front-generations >= 1, got "
                     f"{args.front_population} and {args.front_generations}")
    speeds = tuple(v / 3.6 for v in speeds_kmh)
    return RunSettings(
        output=args.output, speeds=speeds, population_size=population,
        max_generations=args.generations or (DEFAULT_MAX_GENERATIONS if args.paper else RunSettings.max_generations),
        seed=args.seed,
        double_support_split=args.split or (Split.PSEUDOINVERSE if args.paper_setting else Split.CONSTRAINED),
        constraints=Constraints.PAPER if args.paper_setting else Constraints.REALISABLE, single_process=args.single_process,
        served_speed=min(speeds, key=lambda v: abs(v - 1.0 / 3.6)), front_population=args.front_population,
        front_generations=args.front_generations, paper_sweep=args.paper_sweep)


def say(message: str) -> None:
    print(f"[heeltoe] {message}", flush=True)


def node_parameters(settings: RunSettings) -> dict:
    """The run's parameter overrides, one section per node (a ROS --params-file): the suite's
    wiring (node_table) of this run's paths and split, and the job's own choices."""
    wired = wired_parameters({"store_path": str(settings.store_path), "bag_dir": str(settings.bag_dir),
                              "split": str(settings.double_support_split), "results_file": str(settings.results_file),
                              "checkpoint_dir": str(settings.output / "checkpoints")})
    own: dict[str, dict[str, Any]] = {
        "planner_node": {"publish_default_plan": False},
        "optimizer_node": {"evaluation": EvaluationMode.SERVICE_LOOP.value, "in_process_workers": 1,
                           "constraints": str(settings.constraints),
                           "feedback_subscribers": 2,  # the recorder and this job's action client
                           "physics_check": "all", "physics_check_cycles": SERVED_CYCLES},
        "pattern_server_node": {"controller_output": "once", "served_cycles": SERVED_CYCLES},
    }
    return {name: {"ros__parameters": {**wired[name], **own.get(name, {})}} for name in NODES}


class ProcessSuite:
    """The nodes as separate processes, started in data-flow order, stopped in reverse."""

    def __init__(self, settings: RunSettings, parameters_file: Path, client) -> None:
        self.settings, self.parameters_file, self.client = settings, parameters_file, client
        self.processes: list = []

    def start(self, package: str, executable: str, services: list[str]) -> None:
        from heeltoe_ros.node_processes import NodeProcess, wait_for_services

        process = NodeProcess.start(package, executable, self.settings.output / "logs" / f"{executable}.log",
                                    ["--ros-args", "--params-file", str(self.parameters_file)])
        self.processes.append(process)
        missing = wait_for_services(self.client, services, SERVICE_WAIT, spin=False)
        deadline = time.monotonic() + SERVICE_WAIT
        while executable not in self.client.get_node_names() and time.monotonic() < deadline and process.running:
            time.sleep(0.1)
        if missing or not process.running or executable not in self.client.get_node_names():
            raise RuntimeError(f"{executable} did not start (missing {missing}); see {process.log_path}")
        say(f"started {executable} (pid {process.process.pid})")

    def stop(self, executable: str | None = None) -> None:
        for process in reversed(self.processes):
            if executable in (None, process.name) and process.running:
                code = process.stop()
                say(f"stopped {process.name} (exit code {code})")

    def leftovers(self) -> list[str]:
        return [process.name for process in self.processes if process.running]


class InProcessSuite:
    """The same nodes composed in this process's executor (--single-process)."""

    def __init__(self, executor) -> None:
        self.executor = executor
        self.nodes: dict[str, Any] = {}  # rclpy Nodes (rclpy has no type information)

    def start(self, package: str, executable: str, services: list[str]) -> None:
        import importlib

        entry = NODES[executable]
        node = getattr(importlib.import_module(entry.module), entry.node_class)(entry.name)
        self.executor.add_node(node)
        self.nodes[executable] = node
        say(f"composed {executable}")

    def stop(self, executable: str | None = None) -> None:
        for name in reversed(list(self.nodes)):
            if executable in (None, name):
                node = self.nodes.pop(name)
                self.executor.remove_node(node)
                if hasattr(node, "close"):
                    node.close()
                node.destroy_node()
                say(f"stopped {name}")

    def leftovers(self) -> list[str]:
        return list(self.nodes)


def optimise(client_node, settings: RunSettings) -> list[dict]:
    """One OptimizeGait goal per (speed, objective); prints progress; returns one summary per goal."""
    from heeltoe_msgs.action import OptimizeGait
    from heeltoe_optimizer.ros.service_client import OptimizeGaitClient

    action = OptimizeGaitClient(client_node)
    summaries = []
    runs = [(speed, objective) for speed in settings.speeds for objective in settings.objectives]
    started = time.monotonic()
    for index, (speed, objective) in enumerate(runs, 1):
        label = f"{objective:13s} {3.6 * speed:4.2f} km/h ({index}/{len(runs)})"

        def progress(message, label=label) -> None:
            feedback = message.feedback
            unit = "J/m" if "energy" in label else "(-mm)"
            say(f"  {label}: generation {feedback.generation:3d}/{settings.max_generations}  best "
                f"{feedback.best_fitness:10.2f} {unit}  mean {feedback.mean_fitness:12.4g}  "
                f"{feedback.evaluations_per_second:6.1f} evaluations/s")

        goal = OptimizeGait.Goal(speed=speed, objective=objective, population_size=settings.population_size,
                                 max_generations=settings.max_generations, crossover_probability=-1.0,
                                 mutation_probability=-1.0, seed=settings.seed,
                                 double_support_split=settings.double_support_split)
        handle = action.send(goal, progress, timeout=SERVICE_WAIT)
        response = action.result(handle, 3600)
        result = response.result
        metrics = result.best.metrics
        first = result.first_realisable_generation
        say(f"{label}: {'done' if result.success else 'FAILED'} after {result.generations} generations: "
            f"{metrics.energy_per_metre:.2f} J/m, margin {1000 * metrics.stability_margin:.1f} mm, "
            + (f"realisable (first realisable gait in generation {first})" if metrics.realisable else
               "NOT REALISABLE: " + "; ".join(metrics.realisability_reasons)) + f" ({result.message})")
        summaries.append({"objective": objective, "speed": speed, "success": result.success,
                          "message": result.message, "generations": result.generations,
                          "energy_per_metre": metrics.energy_per_metre,
                          "stability_margin_mm": 1000 * metrics.stability_margin, "feasible": metrics.feasible,
                          "realisable": metrics.realisable, "first_realisable_generation": first,
                          "realisability_reasons": list(metrics.realisability_reasons),
                          "parameters": {name: getattr(result.best.parameters, name)
                                         for name in ("step_length", "q_ff", "q_fb", "q_fm", "x_ed", "x_sd",
                                                      "hip_height_min", "hip_height_max")},
                          "physical": physical_check(result.best.parameters, objective)})
    say(f"optimisation finished in {time.monotonic() - started:.0f} s")
    action.destroy()
    return summaries


def optimise_fronts(client_node, settings: RunSettings) -> list[dict]:
    """One "pareto" OptimizeGait goal per speed (NSGA-II, stored as a front by the optimiser);
    prints hypervolume and front size per generation; returns one summary per goal."""
    from heeltoe_msgs.action import OptimizeGait
    from heeltoe_optimizer.ros.service_client import OptimizeGaitClient

    action = OptimizeGaitClient(client_node)
    summaries = []
    started = time.monotonic()
    for index, speed in enumerate(settings.speeds, 1):
        label = f"front {3.6 * speed:4.2f} km/h ({index}/{len(settings.speeds)})"

        def progress(message, label=label) -> None:
            feedback = message.feedback
            say(f"  {label}: generation {feedback.generation:3d}/{settings.front_generations}  hypervolume "
                f"{1000 * feedback.hypervolume:10.0f} J/m x mm  members {feedback.front_size:3d}  "
                f"{feedback.evaluations_per_second:6.1f} evaluations/s")

        goal = OptimizeGait.Goal(speed=speed, objective="pareto", population_size=settings.front_population,
                                 max_generations=settings.front_generations, crossover_probability=-1.0,
                                 mutation_probability=-1.0, seed=settings.seed,
                                 double_support_split=settings.double_support_split)
        goal_started = time.monotonic()
        result = action.result(action.send(goal, progress, timeout=SERVICE_WAIT), 3600).result
        say(f"{label}: {'done' if result.success else 'FAILED'} after {result.generations} generations: "
            f"{len(result.front)} members ({result.message})")
        summaries.append({"speed": speed, "success": result.success, "message": result.message,
                          "generations": result.generations, "members": len(result.front),
                          "wall_time_s": time.monotonic() - goal_started})
    say(f"fronts finished in {time.monotonic() - started:.0f} s")
    action.destroy()
    return summaries


FRONT_REQUEST_MARGIN = 0.020
"""m: the sample controller's front request, "least energy with a margin of at least this"."""


def request_from_front(client_node, settings: RunSettings) -> dict:
    """The sample controller asks the stored fronts for the least energy with a margin of at
    least FRONT_REQUEST_MARGIN at the served speed (the server selects among members whose
    complete walk passed the physics check)."""
    from heeltoe_msgs.srv import GetPattern
    from heeltoe_optimizer.ros.service_client import ServiceClient

    client = ServiceClient(client_node, GetPattern, "get_pattern")
    asked = (f"least energy with margin >= {1000 * FRONT_REQUEST_MARGIN:.0f} mm at "
             f"{3.6 * settings.served_speed:.2f} km/h")
    try:
        response = client.call(GetPattern.Request(speed=settings.served_speed, selection="least_energy",
                                                  min_margin=FRONT_REQUEST_MARGIN,
                                                  allow_unrealisable=settings.constraints == Constraints.PAPER),
                              SERVICE_WAIT)
    finally:
        client.destroy()
    if not response.success:
        say(f"controller client: front request ({asked}) refused: {response.message}")
        return {"asked": asked, "success": False, "message": response.message}
    metrics = response.pattern.metrics
    say(f"controller client: front request ({asked}): {response.message}, {metrics.energy_per_metre:.2f} J/m, "
        f"margin {1000 * metrics.stability_margin:.1f} mm")
    return {"asked": asked, "success": True, "message": response.message, "front_id": response.front_id,
            "energy_per_metre": metrics.energy_per_metre, "stability_margin_mm": 1000 * metrics.stability_margin,
            "realisable": metrics.realisable}


def physical_check(parameters_message, objective: str) -> dict:
    """The pattern's realisability and energy under the physical (constrained) split, whatever
    split the run used: margin (mm), contact feasibility, joint-limit headroom (deg), J/m."""
    from heeltoe_optimizer.evaluation import EvaluationSettings, cached_model, evaluate_gait
    from heeltoe_optimizer.penalties import ViolationKind
    from heeltoe_planner.ros.messages import parameters_from_message

    metrics = evaluate_gait(parameters_from_message(parameters_message), cached_model(None),
                            EvaluationSettings(objective=Objective(objective)))
    if metrics.realisability is None:
        return {"realisable": False, "reasons": metrics.reasons}
    contact = metrics.realisability.check(ViolationKind.CONTACT_FORCES)
    position = metrics.realisability.check(ViolationKind.JOINT_POSITION)
    if contact is None or position is None:  # evaluate_gait runs both on every planned gait
        raise RuntimeError(f"the realisability report lacks the contact or joint-position check: {metrics.reasons}")
    return {"realisable": metrics.realisable, "energy_per_metre": metrics.energy_per_metre,
            "stability_margin_mm": metrics.stability_margin_mm,
            "contact": "all samples" if contact.passed else
                       f"{-100 * contact.headroom:.0f} % of samples fail, first at {contact.first_time:.3f} s",
            "joint_limit_headroom_deg": math.degrees(position.headroom),
            "first_failure_time": metrics.realisability.first_failure_time,
            "failed": [f"{check.kind}: {check.detail}" for check in metrics.realisability.checks if not check.passed]}


def serve_to_controller(client_node, settings: RunSettings) -> dict:
    """A sample controller client: request a pattern, receive the JointTrajectory, check it."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory

    from heeltoe_msgs.srv import GetPattern
    from heeltoe_optimizer.ros.service_client import ServiceClient
    from heeltoe_patterns.controller_trajectory import controller_rejection, sender_problems

    received: list[JointTrajectory] = []
    arrived = threading.Event()

    def on_trajectory(message: JointTrajectory) -> None:
        received.append(message)
        arrived.set()

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    subscription = client_node.create_subscription(
        JointTrajectory, "joint_trajectory_controller/joint_trajectory", on_trajectory, qos)
    client = ServiceClient(client_node, GetPattern, "get_pattern")
    try:
        deadline = time.monotonic() + 10
        while not client_node.count_publishers(subscription.topic_name) and time.monotonic() < deadline:
            time.sleep(0.1)  # the one-shot trajectory is volatile: wait until the server's publisher is known
        time.sleep(0.2)
        allow_unrealisable = settings.constraints == Constraints.PAPER
        response = client.call(GetPattern.Request(speed=settings.served_speed, objective=Objective.MIN_ENERGY,
                                                  allow_unrealisable=allow_unrealisable), SERVICE_WAIT)
        verified = response.success
        if not response.success and "physics check" in response.message:
            say(f"controller client: {response.message}; asking again with allow_unverified, for the report")
            response = client.call(GetPattern.Request(speed=settings.served_speed, objective=Objective.MIN_ENERGY,
                                                      allow_unrealisable=allow_unrealisable, allow_unverified=True),
                                   SERVICE_WAIT)
        if not response.success:
            raise RuntimeError(f"get_pattern failed: {response.message}")
        if not arrived.wait(10):
            raise RuntimeError("the controller received no trajectory")
        trajectory = received[0]
        rejection = controller_rejection(trajectory) or sender_problems(trajectory) or standing_problem(trajectory)
        say(f"controller client: received {len(trajectory.points)} points for {len(trajectory.joint_names)} joints; "
            + ("accepted by the joint_trajectory_controller rules, from standing to standing" if not rejection
               else f"REJECTED: {rejection}"))
        physics = physics_check_of(response.pattern)
        say(f"controller client: the served walk in MuJoCo: {physics['summary']}")
        return {"speed": settings.served_speed, "points": len(trajectory.points), "exact": response.exact,
                "accepted": not rejection, "rejection": rejection, "verified": verified, "physics": physics,
                "pattern": response.pattern}
    finally:
        client_node.destroy_subscription(subscription)
        client.destroy()


SERVED_CYCLES = 3
"""Gait cycles of the complete walk served to the sample controller and checked in MuJoCo."""


def standing_problem(trajectory) -> str:
    """'' if the trajectory starts and ends with every joint exactly at rest, else why not."""
    for which, point in (("first", trajectory.points[0]), ("last", trajectory.points[-1])):
        if any(point.velocities) or any(point.accelerations):
            return f"the {which} point is not at rest"
    return ""


def physics_check_of(pattern) -> dict:
    """The served pattern's complete walk checked in MuJoCo: verdict figures and a summary line."""
    from heeltoe_optimizer.walk_check import check_walk
    from heeltoe_planner.errors import GaitPlanningError
    from heeltoe_planner.robot_model import load_robot_model
    from heeltoe_planner.ros.messages import parameters_from_message
    from heeltoe_planner.walk import WalkParameters

    try:
        check = check_walk(parameters_from_message(pattern.parameters), load_robot_model(),
                           WalkParameters(cycles=SERVED_CYCLES))
    except GaitPlanningError as error:
        return {"passed": False, "realisable": False, "summary": f"FAILED (no complete walk: {error})"}
    return {"summary": check.verdict.summary(), **check.stored_verdict()}


def verify_stored_patterns(settings: RunSettings) -> list[dict]:
    """Every stored pattern's physics verdict, one row each (optima, then front members).

    The optimiser checks each optimum before storing it; an optimum stored without a verdict
    (an optimiser with ``physics_check: none``) is checked here and stored again with the
    verdict, its start and stop and their metrics (the server serves only patterns that passed).
    """
    from heeltoe_optimizer.walk_check import verified_pattern
    from heeltoe_patterns.pattern_store import FRONT_OBJECTIVE, PatternStore
    from heeltoe_planner.robot_model import load_robot_model

    model = load_robot_model()
    rows: list[dict[str, Any]] = []
    with PatternStore(settings.store_path, model.fingerprint) as store:
        for summary in (s for objective in OBJECTIVES for s in store.list(objective)):
            if not summary.physics_checked:
                store.put(verified_pattern(store.get_by_id(summary.id), model, SERVED_CYCLES))
        for summary in (s for objective in (*OBJECTIVES, FRONT_OBJECTIVE) for s in store.list(objective)):
            metrics = store.get_by_id(summary.id).metrics
            physics = dict(metrics.physics or {})
            rows.append({"id": summary.id, "objective": summary.objective, "speed": summary.speed,
                         "front_id": summary.front_id, "front_member": summary.front_member,
                         "checked": summary.physics_checked, "passed": summary.physics_passed,
                         "reason": summary.physics_reason,
                         **{name: physics.get(name) for name in ("drift", "cop_zmp_rms", "max_trunk_pitch", "fell")},
                         "segments": metrics.segments})
            if summary.objective != FRONT_OBJECTIVE:
                say(f"physics check, {summary.objective} at {3.6 * summary.speed:.2f} km/h: "
                    + ("passed" if summary.physics_passed else f"FAILED ({summary.physics_reason})"))
    members = [row for row in rows if row["objective"] == FRONT_OBJECTIVE]
    if members:
        say(f"physics check of front members: {sum(row['checked'] for row in members)} of {len(members)} checked, "
            f"{sum(row['passed'] for row in members)} passed")
    return rows


def physics_table(verdicts: Sequence[dict]) -> list[str]:
    """summary.md lines: each stored optimum's verdict, figures and start/stop metrics; front members counted."""
    def segment(figures: dict | None) -> str:
        if figures is None:
            return "-"
        per_metre = figures["energy_per_metre"]
        return (f"{figures['duration_s']:.2f} s, {figures['energy_J']:.1f} J"
                + ("" if per_metre is None else f" ({per_metre:.0f} J/m)")
                + f", margin {figures['stability_margin_mm']:.1f} mm, peak {max(figures['peak_torque'].values()):.0f} N m")

    lines = ["## Physics check of every stored optimum (MuJoCo)", "",
             f"Each optimum's complete walk (start from standing, {SERVED_CYCLES} cycles, stop to standing) replayed "
             "with its own torques as feedforward plus joint PD (heeltoe_dynamics.physics_replay); start and stop "
             "metrics under the physical split (energy: positive joint work; margin: smallest ZMP distance to the "
             "support's edges; peak: largest joint torque).", "",
             "| pattern | verdict | drift (mm) | CoP-ZMP RMS (mm) | max trunk pitch (deg) | start | stop |",
             "|---|---|---|---|---|---|---|"]
    for row in (r for r in verdicts if r["front_id"] is None):
        verdict = "passed" if row["passed"] else f"FAILED: {row['reason']}"
        replayed = row["drift"] is not None  # a walk that could not be planned was never replayed
        figures = (f"{1000 * row['drift']:+.1f} | {1000 * row['cop_zmp_rms']:.1f} | "
                   f"{math.degrees(row['max_trunk_pitch']):.2f}") if replayed else "- | - | -"
        segments = row["segments"] or {}
        lines.append(f"| {row['objective']} at {3.6 * row['speed']:.2f} km/h (id {row['id']}) | {verdict} | "
                     f"{figures} | {segment(segments.get('start'))} | {segment(segments.get('stop'))} |")
    members = [r for r in verdicts if r["front_id"] is not None]
    if members:
        lines += ["", f"Front members: {sum(r['checked'] for r in members)} of {len(members)} physics-checked, "
                  f"{sum(r['passed'] for r in members)} passed (the server's front selection skips the others)."]
        lines += [f"- front {r['front_id']} member {r['front_member']} ({3.6 * r['speed']:.2f} km/h): FAILED: "
                  f"{r['reason']}" for r in members if r["checked"] and not r["passed"]]
    return lines + [""]


FEEDBACK_TOPIC = "/optimize_gait/_action/feedback"
SAMPLE_TOPICS = ("/joint_states", "/right_foot_wrench", "/left_foot_wrench", "/zmp", "/zmp_kinematic")


def recorder_status(status: ServiceClient) -> dict[str, dict[str, int]]:
    """The recorder's ``recorder_status``: {"recorded": {topic: n}, "publishers": {topic: n}}.

    A std_srvs Trigger has no handshake request, but this one has no side effect: it is
    simply asked again after a missed deadline."""
    from std_srvs.srv import Trigger

    return json.loads(status.call(Trigger.Request(), 10, retries=2).message)


def recorder_status_client(client_node) -> ServiceClient:
    from std_srvs.srv import Trigger

    from heeltoe_optimizer.ros.service_client import ServiceClient

    return ServiceClient(client_node, Trigger, "recorder_status")


def wait_until_recorder_hears(client_node, topics: tuple[str, ...]) -> None:
    """Block until the recorder has discovered a publisher on each of ``topics``.

    Discovery is per process: the suite seeing a publisher says nothing of the recorder,
    and what is published before the recorder matches it is lost to the bag.  The other
    direction, the optimiser discovering the recorder, is the optimiser's own
    ``feedback_subscribers`` wait (set in ``node_parameters``).
    """
    status = recorder_status_client(client_node)
    try:
        deadline = time.monotonic() + SERVICE_WAIT
        while True:
            publishers = recorder_status(status)["publishers"]
            deaf = [topic for topic in topics if not publishers.get(topic)]
            if not deaf:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"the recorder discovered no publisher on {deaf} within {SERVICE_WAIT} s")
            time.sleep(0.05)
    finally:
        status.destroy()


def record_best_gait(client_node, pattern) -> None:
    """Plan the served gait once more, and wait until its dynamics samples are all in the bag.

    The planner publishes the plan, the dynamics node publishes every sample's joint
    state, foot wrenches and ZMPs, and the recorder's ``recorder_status`` says how many
    of each it has written.
    """
    from heeltoe_msgs.srv import PlanGait
    from heeltoe_optimizer.ros.service_client import ServiceClient

    planner = ServiceClient(client_node, PlanGait, "plan_gait")
    status = recorder_status_client(client_node)
    try:
        before = recorder_status(status)["recorded"]
        response = planner.call(PlanGait.Request(parameters=pattern.parameters), SERVICE_WAIT)
        if not response.success:
            raise RuntimeError(f"re-planning the served gait failed: {response.message}")
        samples = len(response.pattern.joint_trajectory.points)
        deadline = time.monotonic() + 60
        while True:
            counts = recorder_status(status)["recorded"]
            recorded = min(counts.get(topic, 0) - before.get(topic, 0) for topic in SAMPLE_TOPICS)
            if recorded >= samples:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"the recorder wrote {recorded} of {samples} samples of the served gait")
            time.sleep(0.2)
        say(f"recorded the served gait's dynamics: {samples} samples on each of {len(SAMPLE_TOPICS)} topics")
    finally:
        planner.destroy()
        status.destroy()


def front_report(settings: RunSettings, fronts: Sequence[dict], front_request: dict | None
                 ) -> tuple[list[str], list[Path]]:
    """The stored fronts as a figure (paper-setting optima of ``settings.paper_sweep`` marked) and a
    table, and the front request's answer: (summary.md lines, figures)."""
    from heeltoe_optimizer.reproduction.pareto_study import paper_optima, stored_front_records
    from heeltoe_optimizer.reproduction.study_figures import fronts_figure
    from heeltoe_patterns.pattern_store import PatternStore
    from heeltoe_planner.robot_model import load_robot_model

    with PatternStore(settings.store_path, load_robot_model().fingerprint, create=False) as store:
        records = [{**record, "speed_kmh": round(record["speed_kmh"], 6)}  # matches the sweep's speeds
                   for record in stored_front_records(store)]
        stored = store.fronts()
        realisable = {front.id: sum(m.realisable for m in store.front_members(front.id)) for front in stored}
        verified = {front.id: sum(m.physics_passed for m in store.front_members(front.id)) for front in stored}
    references = {json.dumps(dict(front.reference), sort_keys=True) for front in stored}
    reference = dict(stored[0].reference) if len(references) == 1 else None
    optima = (paper_optima(json.loads(settings.paper_sweep.read_text())) if settings.paper_sweep.exists() else [])
    lines = ["## Pareto fronts: energy against realisability margin (NSGA-II)", "",
             f"Population {settings.front_population}, at most {settings.front_generations} generations, seed "
             f"{settings.seed}, same evaluation path and constraints as the single-objective runs; every member "
             "stored after the physics check of its complete walk. Hypervolume against the "
             "reference point "
             + (f"({reference['energy_per_metre']:g} J/m, {reference['stability_margin_mm']:g} mm)." if reference
                else "stored with each front.")
             + ("" if optima else f" No paper-setting optima marked ({settings.paper_sweep} not found)."), "",
             "| speed (km/h) | members (non-dominated) | realisable | passed MuJoCo | hypervolume (J/m x mm) | "
             "least energy (J/m) | largest margin (mm) | time (s) |", "|---|---|---|---|---|---|---|---|"]
    times = {round(3.6 * f["speed"], 6): f["wall_time_s"] for f in fronts}
    for record in records:
        energies = [m["energy_per_metre"] for m in record["members"]]
        margins = [m["stability_margin_mm"] for m in record["members"]]
        lines.append(f"| {record['speed_kmh']:.2f} | {len(record['members'])} | {realisable[record['front_id']]} | "
                     f"{verified[record['front_id']]} | "
                     f"{record['hypervolume']:.0f} | {min(energies):.2f} | {max(margins):.1f} | "
                     f"{times.get(record['speed_kmh'], math.nan):.0f} |")
    failed = [f for f in fronts if not f["success"] or not f["members"]]
    lines += [f"- front at {3.6 * f['speed']:.2f} km/h: {f['message']}" for f in failed]
    if front_request is not None:
        lines += ["", f"Front request of the sample controller ({front_request['asked']}): " + (
            f"{front_request['message']}, {front_request['energy_per_metre']:.2f} J/m, margin "
            f"{front_request['stability_margin_mm']:.1f} mm; passed the physics check."
            if front_request["success"] else f"refused: {front_request['message']}.")]
    figures = []
    if records:
        figures.append(fronts_figure(records, settings.report_dir, optima, reference))
        lines += ["", f"![Pareto fronts]({figures[0].name})"]
    return lines + [""], figures


def write_report(settings: RunSettings, summaries: list[dict], served: dict, fronts: Sequence[dict] = (),
                 front_request: dict | None = None, verdicts: Sequence[dict] = ()) -> list[Path]:
    """Figures from the bag, a speed summary figure, the fronts, and summary.md with the key numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from heeltoe_planner.robot_model import load_robot_model
    from heeltoe_recording.bag_analysis import load_run, write_run_figures

    report = settings.report_dir
    figures = write_run_figures(load_run(settings.bag_dir), load_robot_model(), report / "figures")
    figure, (energy_axis, margin_axis) = plt.subplots(1, 2, figsize=(10, 4))
    for objective, colour in zip(OBJECTIVES, ("tab:blue", "tab:red")):
        rows = sorted((s for s in summaries if s["objective"] == objective), key=lambda s: s["speed"])
        speeds = [3.6 * s["speed"] for s in rows]
        energy_axis.plot(speeds, [s["energy_per_metre"] for s in rows], "o-", color=colour, label=objective)
        margin_axis.plot(speeds, [s["stability_margin_mm"] for s in rows], "o-", color=colour, label=objective)
    energy_axis.set(xlabel="speed (km/h)", ylabel="energy per metre (J/m)", title="Energy (cf. Fig. 10a)")
    margin_axis.set(xlabel="speed (km/h)", ylabel="ZMP stability margin (mm)", title="Stability (cf. Fig. 10b)")
    for axis in (energy_axis, margin_axis):
        axis.grid(True)
        axis.legend()
    figure.tight_layout()
    speed_figure = report / "optima_vs_speed.png"
    figure.savefig(speed_figure, dpi=100)
    plt.close(figure)

    setting = ("the PAPER'S SETTING (pseudoinverse split, not physically consistent; only the three printed "
               "penalties): its optima need not be realisable" if settings.constraints == Constraints.PAPER else
               "the realisable setting (every realisability check a constraint, feasibility-first ranking)")
    lines = ["# heeltoe run summary", "",
             f"Population {settings.population_size}, at most {settings.max_generations} generations, seed "
             f"{settings.seed}, double-support split `{settings.double_support_split}`, {setting}; evaluation "
             "through the planner and dynamics services.", "",
             "Per pattern, checked under the physical (constrained) split: the ZMP margin, whether physical contact "
             "forces exist at every sample, the smallest joint-limit headroom, the energy, and whether every "
             "realisability check passes.", "",
             "| objective | speed (km/h) | energy (J/m, run's split) | energy (J/m, physical) | margin (mm) | contact "
             "forces | joint-limit headroom (deg) | realisable | first realisable generation | D_c (m) | "
             "q_fb (deg) | q_ff (deg) | Z_h min/max (m) | generations |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        p, physical = s["parameters"], s["physical"]
        first = s["first_realisable_generation"]
        lines.append(f"| {s['objective']} | {3.6 * s['speed']:.2f} | {s['energy_per_metre']:.2f} | "
                     f"{physical.get('energy_per_metre', math.nan):.2f} | "
                     f"{physical.get('stability_margin_mm', math.nan):.1f} | {physical.get('contact', '-')} | "
                     f"{physical.get('joint_limit_headroom_deg', math.nan):.1f} | "
                     f"{'yes' if physical['realisable'] else 'NO'} | {first if first >= 0 else '-'} | "
                     f"{p['step_length']:.3f} | {math.degrees(p['q_fb']):.1f} | {math.degrees(p['q_ff']):.1f} | "
                     f"{p['hip_height_min']:.3f}/{p['hip_height_max']:.3f} | {s['generations']} |")
    failures = [(s, reason) for s in summaries for reason in s["physical"].get("failed", [])]
    if failures:
        lines += ["", "Why the unrealisable ones are not realisable:", ""]
        lines += [f"- {s['objective']} {3.6 * s['speed']:.2f} km/h: {reason}" for s, reason in failures]
    lines += ["", f"Served to the sample controller: min_energy at {3.6 * served['speed']:.2f} km/h, "
              f"{served['points']} trajectory points, "
              + ("accepted by the joint_trajectory_controller rules." if served["accepted"]
                 else f"rejected: {served['rejection']}."),
              f"Its complete walk (start, {SERVED_CYCLES} cycles, stop) in MuJoCo: {served['physics']['summary']}"
              + ("." if served["verified"] else " (served only on request: UNVERIFIED)."), "",
              "![optima against speed](optima_vs_speed.png)", ""]
    lines += physics_table(verdicts) if verdicts else []
    front_lines, front_figures = front_report(settings, fronts, front_request) if fronts else ([], [])
    lines += front_lines
    lines += [f"![{path.stem}](figures/{path.name})" for path in figures if path.suffix == ".png"]
    (report / "summary.md").write_text("\n".join(lines) + "\n")
    (report / "summary.json").write_text(json.dumps(
        {"runs": summaries, "served": {k: v for k, v in served.items() if k != "pattern"}, "fronts": list(fronts),
         "front_request": front_request, "physics": list(verdicts)}, indent=2))
    return [report / "summary.md", speed_figure, *front_figures, *figures]


@contextmanager
def ros_client(settings: RunSettings) -> Iterator[tuple[object, object]]:
    """rclpy started with the run's parameters file; a client node spun by a background executor."""
    from heeltoe_ros.node_main import background_node

    parameters_file = settings.output / "parameters.yaml"
    parameters_file.write_text(yaml.safe_dump(node_parameters(settings)))
    with background_node("heeltoe_main_job", ["--ros-args", "--params-file", str(parameters_file)],
                         threads=6) as (client_node, executor):
        yield client_node, executor


def run(settings: RunSettings) -> int:
    settings.output.mkdir(parents=True, exist_ok=True)
    for leftover in (settings.store_path, *(settings.store_path.with_name(settings.store_path.name + suffix)
                                            for suffix in ("-wal", "-shm"))):
        leftover.unlink(missing_ok=True)  # a fresh store per run (with its WAL); checkpoints resume identical runs
    domain = apply_to_this_process()
    say(f"ROS_DOMAIN_ID={domain}, DDS on loopback; outputs in {settings.output}/")
    with ros_client(settings) as (client_node, executor):
        parameters_file = settings.output / "parameters.yaml"
        suite = InProcessSuite(executor) if settings.single_process else ProcessSuite(settings, parameters_file,
                                                                                      client_node)
        try:
            *producers, server = SUITE  # the table lists the server last: it serves the store the optimiser fills
            for node in producers:
                suite.start(node.package, node.executable, list(node.services))
            wait_until_recorder_hears(client_node, (FEEDBACK_TOPIC, *SAMPLE_TOPICS))
            summaries = optimise(client_node, settings)
            fronts = optimise_fronts(client_node, settings) if settings.front_population else []
            verdicts = verify_stored_patterns(settings)
            suite.start(server.package, server.executable, list(server.services))
            served = serve_to_controller(client_node, settings)
            front_request = request_from_front(client_node, settings) if settings.front_population else None
            record_best_gait(client_node, served["pattern"])
        finally:
            suite.stop()
            if suite.leftovers():
                say(f"WARNING: still running: {suite.leftovers()}")
    outputs = write_report(settings, summaries, served, fronts, front_request, verdicts)
    say("outputs:")
    for label, path in (("pattern store", settings.store_path), ("bag (rosbag2, MCAP)", settings.bag_dir),
                        ("optimisation results", settings.results_file), ("node logs", settings.output / "logs")):
        say(f"  {label:22s} {path}")
    for path in outputs:
        say(f"  {'report':22s} {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    settings = parse_arguments(argv)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM stops as cleanly as Ctrl-C
    try:
        return run(settings)
    except KeyboardInterrupt:
        say("interrupted: every node was stopped; the store keeps every committed pattern and the bag is closed")
        return 130
    except (RuntimeError, TimeoutError) as error:
        say(f"failed: {error}")
        return 1


if __name__ == "__main__":
    sys.exit(main())
