"""Every heeltoe performance figure in one run, each against its reference measured beside it.

    source scripts/env.sh && python bench/run_all.py [--with-sweep]

Runs, one after the other on this machine: the planner (ms per 200 Hz and 1 kHz cycle,
against scipy's CubicSpline), the dynamics (generated inverse dynamics against a
Python loop of Pinocchio RNEA), one full evaluation (plan + dynamics + objectives),
the service loop against in-process evaluation, the pattern server over DDS, and the
MuJoCo physics check of a complete walk against planning it.
``--with-sweep`` also times the default velocity sweep (about 12 minutes on 2 cores).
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
    ("planner", ["bench_planner.py"]),
    ("dynamics", ["bench_dynamics.py"]),
    ("full evaluation", ["bench_optimizer.py"]),
    ("service loop, random generation", ["bench_service_loop.py"]),
    ("service loop, plannable generation", ["bench_service_loop.py", "--plannable"]),
    ("pattern server", ["bench_server.py"]),
    ("physics check of a complete walk", ["bench_physics_check.py"]),
    ("NSGA-II front search against the GA", ["bench_pareto.py", "--paper-setting"]),
]


def machine() -> str:
    load = os.getloadavg()
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, load average {load[0]:.2f} at start")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--with-sweep", action="store_true", help="also time the default velocity sweep")
    args = parser.parse_args()
    runs = list(RUNS)
    if args.with_sweep:
        runs.append(("velocity sweep", ["-m", "heeltoe_optimizer.reproduction.studies", "sweep", "--no-progress", "--output",
                                        tempfile.mkdtemp(prefix="heeltoe-sweep-")]))
    # The repository root on the path: bench_dynamics imports heeltoe_testing (test support, not installed).
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(BENCH.parent), os.environ.get("PYTHONPATH")]))}
    print(f"heeltoe benchmarks on {machine()}", flush=True)
    failed = []
    for title, arguments in runs:
        print(f"\n=== {title} ===", flush=True)
        command = [sys.executable, *([str(BENCH / arguments[0])] if arguments[0].endswith(".py") else []),
                   *(arguments[1:] if arguments[0].endswith(".py") else arguments)]
        started = time.perf_counter()
        status = subprocess.call(command, env=environment)
        print(f"({title}: {time.perf_counter() - started:.0f} s wall, exit code {status})", flush=True)
        if status:
            failed.append(title)
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
