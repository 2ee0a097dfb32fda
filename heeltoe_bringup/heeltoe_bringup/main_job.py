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

This module is the command line and the run's order; each part has its module in
heeltoe_bringup: ``run_settings`` (what a run does), ``node_suite`` (the launcher: node
parameters, processes or one executor), ``optimisation_goals``, ``controller_client`` and
``recorder_client`` (the job's three clients), ``pattern_checks`` (its own realisability and
MuJoCo checks) and ``run_report`` (the report folder).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from heeltoe_bringup.controller_client import request_from_front, serve_to_controller
from heeltoe_bringup.node_suite import InProcessSuite, ProcessSuite, ros_client
from heeltoe_bringup.node_table import SUITE
from heeltoe_bringup.optimisation_goals import optimise, optimise_fronts
from heeltoe_bringup.pattern_checks import verify_stored_patterns
from heeltoe_bringup.recorder_client import FEEDBACK_TOPIC, SAMPLE_TOPICS, record_best_gait, wait_until_recorder_hears
from heeltoe_bringup.run_report import write_report
from heeltoe_bringup.run_settings import RunSettings, say
from heeltoe_dynamics.contacts import SPLITS, Split
from heeltoe_optimizer.evaluation import Constraints
from heeltoe_optimizer.genetic import DEFAULT_MAX_GENERATIONS, PAPER_POPULATION_SIZE
from heeltoe_ros.ros_environment import apply_to_this_process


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
