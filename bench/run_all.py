"""Every heeltoe performance figure in one run, each against its reference measured beside it.

    source scripts/env.sh && python bench/run_all.py [--with-sweep]

Runs, one after the other on this machine: the planner (ms per 200 Hz and 1 kHz cycle,
against scipy's CubicSpline), the dynamics (generated inverse dynamics against a
Python loop of Pinocchio RNEA), one full evaluation (plan + dynamics + objectives),
the service loop against in-process evaluation, the pattern server over DDS, and the
MuJoCo physics check of a complete walk against planning it.
``--with-sweep`` also times the default velocity sweep; ``--with-study`` the full paper
study under the physical split (sweep, both q_ff x q_fb surfaces, a Pareto front per
speed) as one process on one worker pool, as a user runs it.  Each run is printed with its
target (issue 17); the scripts print their figures beside a reference measured in the same
run.  At the end every figure of issue 17 is printed again beside its target, and a figure
that no run printed is named as missing (exit code 1).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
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
    ("parallel evaluation and what limits it", ["bench_parallel.py"],
     "pool of 2 and Dask on 2 workers >= 1.8x serial on plannable genomes (and why not: cores obtained, overheads)"),
    ("physics check of a complete walk", ["bench_physics_check.py"], "no target"),
    ("NSGA-II front search against the GA", ["bench_pareto.py", "--paper-setting"], "no target"),
]
STUDY_TARGET_S = 300.0
"""The full paper study under the physical split on 2 cores (issue 17)."""
STUDY_TITLE = "full paper study: sweep, surface, pareto"
ISSUE_FIGURES = [
    ("one full evaluation against the Pinocchio RNEA loop", "full evaluation", r"full evaluation / Pinocchio RNEA loop"),
    ("pool of 2, plannable genomes", "parallel evaluation and what limits it", r"pool of \d+ .*target >= x1\.80"),
    ("Dask on 2 workers, plannable genomes", "parallel evaluation and what limits it", r"Dask, \d+ workers .*target >= x1\.80"),
    ("what limits the pool: cores obtained", "parallel evaluation and what limits it", r"cores obtained"),
    ("get_pattern sequential, packed", "pattern server", r"packed .*requests/s \(target >= 200\)"),
]
"""Issue 17's figures: (name, run title, pattern of the line the run prints with its target)."""


def run_printing(command: list[str], environment: dict[str, str]) -> tuple[int, list[str]]:
    """Run ``command``, echoing its standard output as it comes; (exit code, its output lines)."""
    lines = []
    with subprocess.Popen(command, env=environment, stdout=subprocess.PIPE, text=True, bufsize=1) as process:
        assert process.stdout is not None
        for line in process.stdout:
            print(line, end="", flush=True)
            lines.append(line.rstrip("\n"))
    return process.returncode, lines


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
    if args.with_study:
        # The sweep's seven speeds passed on, so the pareto study computes one front per speed (its
        # own default is the surface speed alone) and takes its two end-point GA runs from the sweep.
        from heeltoe_optimizer.reproduction.studies import DEFAULT_SPEEDS_KMH
        runs.append((STUDY_TITLE, ["-m", "heeltoe_optimizer.reproduction.studies", "sweep", "surface", "pareto",
                                   "--speeds-kmh", *map(str, DEFAULT_SPEEDS_KMH),
                                   "--no-progress", "--output", tempfile.mkdtemp(prefix="heeltoe-study-")],
                     f"<= {STUDY_TARGET_S:.0f} s wall on 2 cores"))
    # The repository root on the path: bench_dynamics imports heeltoe_testing (test support, not installed).
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(BENCH.parent), os.environ.get("PYTHONPATH")]))}
    print(f"heeltoe benchmarks on {machine()}", flush=True)
    failed = []
    walls: dict[str, float] = {}
    printed: dict[str, list[str]] = {}
    for title, arguments, target in runs:
        print(f"\n=== {title} ===\ntarget: {target}", flush=True)
        command = [sys.executable, *([str(BENCH / arguments[0])] if arguments[0].endswith(".py") else []),
                   *(arguments[1:] if arguments[0].endswith(".py") else arguments)]
        started = time.perf_counter()
        status, printed[title] = run_printing(command, environment)
        walls[title] = time.perf_counter() - started
        print(f"({title}: {walls[title]:.0f} s wall, exit code {status})", flush=True)
        if status:
            failed.append(title)
    print(f"\n=== issue 17: every figure against its target (load average {os.getloadavg()[0]:.2f} at the end) ===")
    missing = []
    for name, title, pattern in ISSUE_FIGURES:
        lines = [line.strip() for line in printed.get(title, []) if re.search(pattern, line)]
        print(f"{name}:", *(f"\n  {line}" for line in lines) if lines else ["MISSING (did its run fail?)"])
        if not lines:
            missing.append(name)
    if STUDY_TITLE in walls:
        print(f"full paper study under the physical split: {walls[STUDY_TITLE]:.0f} s wall on {os.cpu_count()} cores "
              f"(target <= {STUDY_TARGET_S:.0f} s)")
    else:
        print("full paper study under the physical split: not run (--with-study)")
    if missing:
        print(f"\nmissing figures: {', '.join(missing)}")
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed or missing else 0


if __name__ == "__main__":
    raise SystemExit(main())
