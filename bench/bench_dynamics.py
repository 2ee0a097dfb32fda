"""Benchmark of heeltoe_dynamics: generated inverse dynamics vs Pinocchio RNEA, and one cycle.

    PYTHONPATH=heeltoe_planner:heeltoe_dynamics:. .venv/bin/python bench/bench_dynamics.py
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from heeltoe_dynamics.contacts import SPLITS
from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_dynamics.parameters import METHODS
from heeltoe_dynamics.rigid_body import inverse_dynamics
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_testing.pinocchio_reference import PinocchioReference


def best_of(function: Callable[[], object], repeats: int) -> float:
    """Fastest wall time (s) of ``repeats`` calls, after one warm-up call."""
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000, help="batch size for inverse dynamics")
    parser.add_argument("--repeats", type=int, default=20)
    arguments = parser.parse_args(argv)
    model = load_robot_model()
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.normal(0.0, 1.0, (arguments.samples, 9)) for _ in range(3))

    reference = PinocchioReference(model)
    pinocchio_time = best_of(lambda: reference.rnea(q, qd, qdd), arguments.repeats)
    print(f"pinocchio.rnea Python loop, {arguments.samples} samples: {pinocchio_time * 1e3:.3f} ms")
    for method in METHODS:
        ours = best_of(lambda method=method: inverse_dynamics(model, q, qd, qdd, method), arguments.repeats)
        print(
            f"generated inverse dynamics ({method}), {arguments.samples} samples: {ours * 1e3:.3f} ms; "
            f"pinocchio / ours = {pinocchio_time / ours:.2f} (>= 1: ours no slower)"
        )

    params = GaitParameters.table3(model)
    cycle = plan_cycle(params, model)
    print(f"one cycle: {cycle.time.size} samples at {params.sample_rate:g} Hz")
    for split in SPLITS:
        dynamics = best_of(lambda split=split: compute_dynamics(cycle, split=split), arguments.repeats)
        total = best_of(lambda split=split: compute_dynamics(plan_cycle(params, model), split=split), arguments.repeats)
        print(f"  {split:>13}: dynamics {dynamics * 1e3:.2f} ms, plan + dynamics {total * 1e3:.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
