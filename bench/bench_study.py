"""Benchmark of the paper study's own work: runs at a time on the pool, and genomes evaluated.

Runs a reduced study (``studies sweep surface pareto``, default 2 speeds and 30 generations)
with ``--concurrent-runs 1`` (one run at a time, as before) and with the default (two runs at
a time), alternating, and prints for each: wall time, CPU time of the whole process tree
(user + system, the study's process and its pool workers), the cores it obtained (CPU /
wall), and the evaluations the runs asked for against those computed (the rest repeats or
shared between the runs at one speed).  The two
must write the same results (sweep, surface and pareto JSON, bar wall times): checked.

    source scripts/env.sh && python bench/bench_study.py [--speeds-kmh 0.75 1.5] [--generations 30] [--rounds 1]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

TIMING_KEYS = {"wall_time_s", "evaluations_per_second", "command"}
FILES = ("sweep.json", "surface.json", "pareto.json")


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (5 min {five:.2f}) on {os.cpu_count()} cores"


def _without_timings(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _tree_cpu_s(root: int) -> dict[int, float]:
    """User + system CPU s so far of ``root`` and every process below it (Linux /proc)."""
    parents, cpu = {}, {}
    ticks = os.sysconf("SC_CLK_TCK")
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:  # exited meanwhile
                continue
            parents[int(entry.name)] = int(fields[1])
            cpu[int(entry.name)] = (int(fields[11]) + int(fields[12])) / ticks
    tree, frontier = {root}, [root]
    while frontier:
        children = [pid for pid, parent in parents.items() if parent in frontier and pid not in tree]
        tree.update(children)
        frontier = children
    return {pid: cpu[pid] for pid in tree if pid in cpu}


def _run_study(arguments: list[str], output: Path) -> tuple[float, float, int, int]:
    """(wall s, CPU s of the process tree, evaluations asked for, evaluations computed) of one study.

    The tree's CPU is sampled every 0.2 s (its processes live until the study ends), so it
    misses at most the last 0.2 s of each."""
    command = [sys.executable, "-m", "heeltoe_optimizer.reproduction.studies", "sweep", "surface", "pareto",
               *arguments, "--no-progress", "--output", str(output)]
    start = time.perf_counter()
    seen: dict[int, float] = {}
    with subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) as process:
        stderr: list[str] = []
        reader = threading.Thread(target=lambda: stderr.extend(process.stderr or []))
        reader.start()
        while process.poll() is None:
            seen.update(_tree_cpu_s(process.pid))
            time.sleep(0.2)
        reader.join()
    wall = time.perf_counter() - start
    if process.returncode != 0:
        sys.exit(f"bench_study: the study failed:\n{''.join(stderr)[-2000:]}")
    asked = computed = 0
    for line in stderr:  # the runs' log lines (studies._computed, pareto_study)
        sweep = re.search(r"(\d+) evaluations \((\d+) evaluated", line)
        front = re.search(r"\((\d+) of (\d+) evaluated", line)
        if sweep:
            asked, computed = asked + int(sweep[1]), computed + int(sweep[2])
        elif front:
            asked, computed = asked + int(front[2]), computed + int(front[1])
    return wall, sum(seen.values()), asked, computed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds-kmh", type=float, nargs="+", default=[0.75, 1.5])
    parser.add_argument("--generations", type=int, default=30, help="GA and front generation cap (default 30)")
    parser.add_argument("--rounds", type=int, default=1, help="alternating rounds of the two settings")
    args = parser.parse_args()
    study = ["--speeds-kmh", *map(str, args.speeds_kmh), "--max-generations", str(args.generations)]
    print(f"reduced study: sweep + surface + pareto at {args.speeds_kmh} km/h, population 100, up to "
          f"{args.generations} generations, physical split, a pool of {os.cpu_count()}; {_load()} at start")
    settings = {"one run at a time": ["--concurrent-runs", "1"], "two runs at a time": []}
    walls: dict[str, list[float]] = {name: [] for name in settings}
    with tempfile.TemporaryDirectory(prefix="bench_study_") as folder:
        for round_index in range(args.rounds):
            for name, extra in settings.items():
                output = Path(folder) / f"{round_index}_{len(walls[name])}_{name.split()[0]}"
                wall, cpu, asked, computed = _run_study(study + extra, output)
                walls[name].append(wall)
                print(f"  {name}: {wall:.1f} s wall, {cpu:.1f} s CPU ({cpu / wall:.2f} cores obtained); "
                      f"{asked} evaluations asked for, {computed} computed ({100 * (1 - computed / asked):.1f} % "
                      f"repeats or shared) ({_load()})", flush=True)
            outputs = sorted(Path(folder).glob(f"{round_index}_*"))
            same = all(_without_timings(json.loads((outputs[0] / f).read_text()))
                       == _without_timings(json.loads((other / f).read_text())) for other in outputs[1:] for f in FILES)
            print(f"  results of the two settings {'identical' if same else 'DIFFER'} (bar wall times)")
            if not same:
                sys.exit(1)
    one, two = (min(values) for values in walls.values())
    print(f"two runs at a time / one run at a time: x{one / two:.2f} faster ({one:.1f} s -> {two:.1f} s, best of "
          f"{args.rounds}; {_load()} at the end)")


if __name__ == "__main__":
    main()
