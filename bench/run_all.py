"""Every heeltoe performance figure in one run, each against its reference measured beside it.

    source scripts/env.sh && python bench/run_all.py [--with-sweep]

Runs, one after the other on this machine: the planner (ms per 200 Hz and 1 kHz cycle,
against scipy's CubicSpline), the dynamics (generated inverse dynamics against a
Python loop of Pinocchio RNEA), one full evaluation (plan + dynamics + objectives),
the service loop against in-process evaluation, the pattern server over DDS, and the
MuJoCo physics check of a complete walk against planning it.
``--with-sweep`` also times the default velocity sweep; ``--with-study`` the full paper
study under the physical split (sweep, both q_ff x q_fb surfaces, a Pareto front per
speed).  Each run is printed with its target (issue 17); the scripts print their figures
beside a reference measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
RUNS = [
    ("planner", ["bench_planner.py"], "no target of its own (part of the full evaluation)"),
    ("dynamics", ["bench_dynamics.py"], "generated inverse dynamics no slower than the Pinocchio RNEA loop"),
    ("full evaluation", ["bench_optimizer.py"],
     "one full evaluation (constrained split, every check) <= 1.0 ms median on one core and no slower than the "
     "Pinocchio RNEA loop on its samples; pool of 2 and Dask on 2 workers >= 1.8x serial on plannable genomes"),
    ("service loop, random generation", ["bench_service_loop.py"], "<= 1.5x the in-process time"),
    ("service loop, plannable generation", ["bench_service_loop.py", "--plannable"], "<= 1.5x the in-process time"),
    ("pattern server", ["bench_server.py"], "median get_pattern <= 5 ms and >= 200 requests/s sequential"),
    ("physics check of a complete walk", ["bench_physics_check.py"], "no target"),
    ("NSGA-II front search against the GA", ["bench_pareto.py", "--paper-setting"], "no target"),
]
STUDY_TARGET_S = 300.0
"""The full paper study under the physical split on 2 cores (issue 17)."""


def machine() -> str:
    load = os.getloadavg()
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, load average {load[0]:.2f} at start")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--with-sweep", action="store_true", help="also time the default velocity sweep")
    parser.add_argument("--with-study", action="store_true",
                        help="also time the full paper study under the physical split (sweep, surfaces, fronts)")
    args = parser.parse_args()
    runs = list(RUNS)
    if args.with_sweep:
        runs.append(("velocity sweep", ["-m", "heeltoe_optimizer.reproduction.studies", "sweep", "--no-progress", "--output",
                                        tempfile.mkdtemp(prefix="heeltoe-sweep-")], "part of the full study"))
    study_titles = []
    if args.with_study:
        output = tempfile.mkdtemp(prefix="heeltoe-study-")
        for study in ("sweep", "surface", "pareto"):
            study_titles.append(f"paper study: {study}")
            runs.append((study_titles[-1], ["-m", "heeltoe_optimizer.reproduction.studies", study, "--no-progress", "--output",
                                            output], f"the three together <= {STUDY_TARGET_S:.0f} s wall"))
    # The repository root on the path: bench_dynamics imports heeltoe_testing (test support, not installed).
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(BENCH.parent), os.environ.get("PYTHONPATH")]))}
    print(f"heeltoe benchmarks on {machine()}", flush=True)
    failed = []
    walls: dict[str, float] = {}
    for title, arguments, target in runs:
        print(f"\n=== {title} ===\ntarget: {target}", flush=True)
        command = [sys.executable, *([str(BENCH / arguments[0])] if arguments[0].endswith(".py") else []),
                   *(arguments[1:] if arguments[0].endswith(".py") else arguments)]
        started = time.perf_counter()
        status = subprocess.call(command, env=environment)
        walls[title] = time.perf_counter() - started
        print(f"({title}: {walls[title]:.0f} s wall, exit code {status})", flush=True)
        if status:
            failed.append(title)
    if study_titles:
        total = sum(walls[title] for title in study_titles)
        print(f"\nfull paper study under the physical split: {total:.0f} s wall on {os.cpu_count()} cores "
              f"(target <= {STUDY_TARGET_S:.0f} s)")
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
