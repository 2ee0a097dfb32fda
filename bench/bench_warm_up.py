"""Benchmark of the test session's cold warm-up (conftest.warm_up_generated_dynamics): serial
against spread over worker processes (heeltoe_testing.warm_up), each run in a fresh process
with empty generated-code and numba caches, the modes interleaved.

    source scripts/env.sh && nice -n 5 python bench/bench_warm_up.py [--rounds 1]

Prints per run the wall and CPU seconds (the run's own process and its worker processes), the
numba compilations left to the calling process (all of them when serial; 0 when what the
workers compiled reached it through numba's cache), the load average beside it, and the ratio serial / parallel.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

RUN = """
import json, resource, sys, time
sys.path.insert(0, {repo!r})
from numba.core import event
compiles = []
class Listener(event.Listener):
    def on_start(self, ev):
        compiles.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass
event.register("numba:compile", Listener())
import conftest
from heeltoe_testing import warm_up
timings = {{}}
original = warm_up.run_tasks
def recorded(workers):
    timings.update(original(workers))
    return timings
warm_up.run_tasks = recorded
wall = conftest.warm_up_generated_dynamics(parallel={parallel})
own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps(dict(wall=wall, cpu_own=own.ru_utime + own.ru_stime,
                      cpu_workers=children.ru_utime + children.ru_stime, compiles=compiles, tasks=timings)))
"""


def run(parallel: bool) -> dict[str, object]:
    """One cold warm-up in a fresh process: its figures (see ``RUN``)."""
    with tempfile.TemporaryDirectory(prefix="heeltoe-warm-up-") as folder:
        environment = dict(os.environ, HEELTOE_CACHE_DIR=str(Path(folder) / "generated"),
                           NUMBA_CACHE_DIR=str(Path(folder) / "numba"))
        Path(folder, "generated").mkdir(mode=0o700)
        done = subprocess.run([sys.executable, "-c", RUN.format(repo=str(REPO), parallel=parallel)],
                              env=environment, cwd=REPO, check=True, capture_output=True, text=True)
    figures: dict[str, object] = json.loads(done.stdout.strip().splitlines()[-1])
    figures["load"] = os.getloadavg()
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=1, help="pairs of runs (serial, parallel), interleaved")
    parser.add_argument("--only", choices=("serial", "parallel"), help="run only this mode")
    arguments = parser.parse_args(argv)
    modes = [arguments.only == "parallel"] if arguments.only else [False, True]
    walls: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(arguments.rounds):
        for parallel in modes:
            figures = run(parallel)
            walls[parallel].append(float(figures["wall"]))  # type: ignore[arg-type]
            load = ", ".join(f"{value:.1f}" for value in figures["load"])  # type: ignore[attr-defined]
            print(f"{'parallel' if parallel else 'serial  '}: {figures['wall']:6.1f} s wall, CPU "
                  f"{figures['cpu_own']:6.1f} s own + {figures['cpu_workers']:6.1f} s workers, "
                  f"{len(figures['compiles'])} compilations in the calling process "  # type: ignore[arg-type]
                  f"(load {load})")
            if parallel and figures["compiles"]:
                print(f"    left to the calling process: {', '.join(figures['compiles'])}")  # type: ignore[arg-type]
            for name, (cpu, wall) in figures["tasks"].items():  # type: ignore[attr-defined]
                print(f"    {cpu:6.1f} s CPU {wall:6.1f} s wall  {name}")
    if walls[False] and walls[True]:
        print(f"serial / parallel wall: {min(walls[False]) / min(walls[True]):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
