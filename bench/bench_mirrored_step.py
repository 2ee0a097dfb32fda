"""How much mirroring a cycle's second step saves and how much it (and the even sample count) changes.

For random plannable Table 5 genomes at 0.5-2.0 km/h, 200 Hz, under the default settings
(constrained split, every realisability check), prints:

- the time of one evaluation's planning and dynamics with the second step mirrored (what the
  evaluation does) against every sample computed, interleaved in this process (min and
  median, and their ratio);
- the largest differences between the two in energy per metre, ZMP margin and torque, and
  how many gaits change their realisability verdict or their violations' texts;
- what the sample count N = 2 round(T_c rate) (both steps sampled at the same instants)
  changes against round(2 T_c rate), the count before: how many gaits get another N, and
  the largest changes of energy and margin that brings;
- at how many gaits a sample falls on a phase boundary (to rounding) and so gets another phase
  from the mirror (the phase the other foot had at that instant of its step) than from its
  own time's rounding, and what that changes.

    source scripts/env.sh && PYTHONPATH=$PWD:$PYTHONPATH python bench/bench_mirrored_step.py [--gaits 200]
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core: set before numpy loads

import argparse
import dataclasses
import random
import statistics
import time

import numpy as np

from heeltoe_dynamics import compiled_planning
from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer.evaluation import EvaluationSettings, GaitMetrics, cached_model, score_motion
from heeltoe_optimizer.search_space import TABLE5_BOUNDS, decode, repair_hip_order
from heeltoe_planner.errors import GaitPlanningError
from heeltoe_planner.gait import GaitCycle, GaitTrajectory
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import RobotModel


def plannable_gaits(count: int, seed: int, model: RobotModel, base: GaitParameters) -> list[GaitParameters]:
    """``count`` random Table 5 gaits at 0.5-2.0 km/h that the compiled planner accepts."""
    rng = random.Random(seed)
    gaits: list[GaitParameters] = []
    while len(gaits) < count:
        genome = [rng.uniform(lo, up) for lo, up in zip(TABLE5_BOUNDS.lower, TABLE5_BOUNDS.upper)]
        repair_hip_order(genome)
        params = decode(genome, rng.uniform(0.5, 2.0) / 3.6, model, base)
        try:
            compiled_planning.plan_cycle(params, model)
        except GaitPlanningError:
            continue
        gaits.append(params)
    return gaits


def _score(params: GaitParameters, model: RobotModel, cycle: GaitCycle, settings: EvaluationSettings,
           mirror_steps: bool) -> tuple[GaitMetrics, np.ndarray]:
    """The evaluation's metrics of ``cycle`` and its torques, the dynamics mirrored or not."""
    dynamics = compute_dynamics(cycle, split=settings.split, friction_coefficient=settings.friction_coefficient,
                                with_reaction_zmp=False, mirror_steps=mirror_steps)
    metrics = score_motion(params, model, cycle.q, cycle.qd, dynamics.tau, dynamics.zmp_kinematic,
                           dynamics.support_interval, dynamics.feasible, dynamics.reason, settings,
                           dynamics.foot_point_height)
    return metrics, dynamics.tau


def _every_sample(params: GaitParameters, model: RobotModel, count: int) -> GaitCycle:
    """The cycle as the planner before the mirror computed it: the trajectory at ``count`` uniform
    times over the cycle, every sample evaluated."""
    trajectory = GaitTrajectory(params, model, spline_solver=compiled_planning.compiled_system_solver)
    return compiled_planning.evaluate(trajectory, np.arange(count) * (params.cycle_period / count))


def _timings(params: GaitParameters, model: RobotModel, settings: EvaluationSettings, repeats: int
             ) -> dict[str, list[float]]:
    """Seconds of planning + dynamics per call, mirrored and every sample, interleaved."""
    actions = {
        "mirrored": lambda: compute_dynamics(compiled_planning.plan_cycle(params, model), split=settings.split,
                                             with_reaction_zmp=False, mirror_steps=True),
        "every sample": lambda: compute_dynamics(_every_sample(params, model, params.sample_count),
                                                 split=settings.split, with_reaction_zmp=False),
    }
    times: dict[str, list[float]] = {name: [] for name in actions}
    for action in actions.values():
        action()
    for round_index in range(repeats):
        for name, action in (list(actions.items()) if round_index % 2 == 0 else list(actions.items())[::-1]):
            start = time.perf_counter()
            action()
            times[name].append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaits", type=int, default=200, help="random plannable gaits")
    parser.add_argument("--repeats", type=int, default=300, help="timed calls of the Table 3 gait")
    args = parser.parse_args()
    model = cached_model(None)
    settings = EvaluationSettings()
    base = dataclasses.replace(GaitParameters(), sample_rate=200.0)

    table3 = decode((0.4, 0.15, 0.1, 0.87, 0.9, np.radians(10), np.radians(10), 0.0), 1.0 / 3.6, model, base)
    times = _timings(table3, model, settings, args.repeats)
    low = {name: 1e3 * min(values) for name, values in times.items()}
    middle = {name: 1e3 * statistics.median(values) for name, values in times.items()}
    print(f"Table 3 gait at 1 km/h, {table3.sample_count} samples, planning + dynamics ({settings.split} split), "
          f"{args.repeats} interleaved calls: min / median ms")
    for name in times:
        print(f"  {name:<14}{low[name]:7.3f} / {middle[name]:7.3f}")
    print(f"  mirrored / every sample: {low['mirrored'] / low['every sample']:.2f} by minimums, "
          f"{middle['mirrored'] / middle['every sample']:.2f} by medians")

    gaits = plannable_gaits(args.gaits, seed=5, model=model, base=base)
    energy, margin, torque, verdicts, texts = 0.0, 0.0, 0.0, 0, 0
    boundary_gaits, boundary_samples, boundary_energy, boundary_margin, boundary_verdicts = 0, 0, [], [], 0
    recounted, count_energy, count_margin, count_verdicts = 0, [], [], 0
    for params in gaits:
        cycle = compiled_planning.plan_cycle(params, model)
        mirrored, mirrored_tau = _score(params, model, cycle, settings, mirror_steps=True)
        solved, solved_tau = _score(params, model, cycle, settings, mirror_steps=False)
        energy = max(energy, abs(mirrored.energy_per_metre / solved.energy_per_metre - 1.0))
        margin = max(margin, abs(mirrored.stability_margin_mm - solved.stability_margin_mm))
        torque = max(torque, float(np.abs(mirrored_tau - solved_tau).max()))
        verdicts += mirrored.realisable != solved.realisable
        texts += mirrored.reasons != solved.reasons
        every = _every_sample(params, model, params.sample_count)
        differing = int((every.phase != cycle.phase).any(axis=1).sum())
        if differing:
            unmirrored, _ = _score(params, model, every, settings, mirror_steps=False)
            boundary_gaits, boundary_samples = boundary_gaits + 1, boundary_samples + differing
            boundary_energy.append(abs(unmirrored.energy_per_metre / mirrored.energy_per_metre - 1.0))
            boundary_margin.append(abs(unmirrored.stability_margin_mm - mirrored.stability_margin_mm))
            boundary_verdicts += unmirrored.realisable != mirrored.realisable
        before = round(params.cycle_period * params.sample_rate)
        if before != params.sample_count:
            recounted += 1
            old, _ = _score(params, model, _every_sample(params, model, before), settings, mirror_steps=False)
            count_energy.append(abs(old.energy_per_metre / mirrored.energy_per_metre - 1.0))
            count_margin.append(abs(old.stability_margin_mm - mirrored.stability_margin_mm))
            count_verdicts += old.realisable != mirrored.realisable
    print(f"\n{len(gaits)} random plannable gaits at 0.5-2.0 km/h, 200 Hz, the constrained split:")
    print(f"dynamics of the planned cycle, the second step mirrored against every sample solved: energy per metre "
          f"differs by {energy:.1e} (relative) at most, ZMP margin by {margin:.1e} mm, torque by {torque:.1e} N m; "
          f"realisability verdicts that differ: {verdicts}; gaits whose violation texts differ: {texts} (the worst "
          f"sample of a tie between the steps, exact once mirrored, is the first step's)")
    print(f"planning, the second step mirrored against every sample computed: {boundary_gaits} gaits have samples "
          f"in another phase ({boundary_samples} samples, each on a phase boundary to rounding, where the time's "
          f"rounding chose the phase); {_spread(boundary_energy, boundary_margin)}; verdicts that differ: "
          f"{boundary_verdicts}")
    print(f"sample count 2 round(T_c rate) against round(2 T_c rate), the count before: {recounted} gaits get another N "
          f"(one sample more or less); {_spread(count_energy, count_margin)}; verdicts that differ: {count_verdicts}")


def _spread(energy: list[float], margin: list[float]) -> str:
    """Median and largest relative energy change and median ZMP margin change of some gaits."""
    if not energy:
        return "no change"
    return (f"energy per metre changes by {100 * statistics.median(energy):.3f}% (median), {100 * max(energy):.3f}% "
            f"(largest), ZMP margin by {statistics.median(margin):.3f} mm (median)")

if __name__ == "__main__":
    main()
