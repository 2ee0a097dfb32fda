"""Where one evaluation's time goes: its compiled kernels against everything around them.

Times ``evaluate_gait`` of Table 3's gait (1 km/h, 200 Hz, the default settings) with each
numba kernel it calls wrapped in a timer, and prints the mean evaluation time, the time
inside the kernels (each call's dispatch included) and the rest: Python, numpy set-up and
allocation, dataclasses.  The best of ``--rounds`` rounds of ``--calls`` evaluations, so
that load on the machine counts as little as it can; the wrappers add well under a
microsecond per kernel call.

    source scripts/env.sh && PYTHONPATH=$PWD:$PYTHONPATH python bench/bench_evaluation_kernels.py
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core: set before numpy loads

import argparse
import collections
import time
from collections.abc import Callable
from types import ModuleType

from heeltoe_dynamics import codegen, compiled_planning, contacts, dynamics
from heeltoe_optimizer import compiled_checks
from heeltoe_optimizer.evaluation import EvaluationSettings, cached_model, evaluate_gait
from heeltoe_optimizer.search_space import TABLE3_GENOME, decode
from heeltoe_planner.gait_parameters import GaitParameters


def _kernels() -> list[tuple[ModuleType, str]]:
    """(module, name) of every compiled kernel one default evaluation calls."""
    generated = codegen.load_generated("evaluation_lagrange")
    return [(compiled_planning, "_plan_kernel"), (generated, "_motion_terms_kernel"),
            (contacts, "_phases_valid"), (contacts, "_least_torque_kernel"), (contacts, "_mirrored_solution"),
            (dynamics, "_is_mirrored_step"), (dynamics, "_kinematic_zmp_kernel"),
            (dynamics, "_support_interval_kernel"), (dynamics, "_with_mirrored_places"),
            (compiled_checks, "objective_pass"), (compiled_checks, "check_pass")]


def _timed(kernel: Callable[..., object], name: str, spent: collections.Counter[str]) -> Callable[..., object]:
    """``kernel`` adding each call's seconds to ``spent[name]``."""
    def timed(*arguments: object) -> object:
        start = time.perf_counter()
        result = kernel(*arguments)
        spent[name] += time.perf_counter() - start
        return result
    return timed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=300, help="evaluations per round")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    model = cached_model(None)
    settings = EvaluationSettings()
    params = decode(TABLE3_GENOME, 1.0 / 3.6, model, GaitParameters(sample_rate=200.0))
    evaluate_gait(params, model, settings)  # compiled code loaded, caches filled
    spent: collections.Counter[str] = collections.Counter()
    for module, name in _kernels():
        setattr(module, name, _timed(getattr(module, name), name, spent))
    best: tuple[float, dict[str, float]] | None = None
    for _ in range(args.rounds):
        spent.clear()
        start = time.perf_counter()
        for _ in range(args.calls):
            evaluate_gait(params, model, settings)
        mean = (time.perf_counter() - start) / args.calls
        if best is None or mean < best[0]:
            best = (mean, {name: seconds / args.calls for name, seconds in spent.items()})
    assert best is not None
    mean, kernels = best
    inside = sum(kernels.values())
    print(f"Table 3 gait at 1 km/h, {params.sample_count} samples, {settings.split} split, every check: best of "
          f"{args.rounds} rounds of {args.calls} evaluations (load average {os.getloadavg()[0]:.2f})")
    print(f"  one evaluation {1e6 * mean:.0f} us: in compiled kernels {1e6 * inside:.0f} us "
          f"({100 * inside / mean:.0f} %), around them {1e6 * (mean - inside):.0f} us (Python, numpy set-up, "
          f"dataclasses)")
    for name, seconds in sorted(kernels.items(), key=lambda item: -item[1]):
        print(f"    {name:<26}{1e6 * seconds:7.1f} us")
    missing = {name for _, name in _kernels()} - set(kernels)
    if missing:
        print(f"  kernels not called: {', '.join(sorted(missing))}")


if __name__ == "__main__":
    main()
