"""How much the sample rate changes a cycle's scores, and what checking a walk between its samples costs.

For random plannable Table 5 gaits at 0.5-2.0 km/h under the default settings (constrained
split, every realisability check), scores each cycle at several sample rates and prints, against
the densest rate (the reference; the planned motion is continuous, so a denser sampling of it
is the independent truth):

- the energy per metre's relative difference (median, 90th percentile, largest);
- the ZMP margin's difference in mm (median, 90th percentile, largest) over the gaits whose ZMP
  stays within ``NEAR_SUPPORT_MM`` of the support (further out the ZMP of a nearly unloaded robot
  runs off, and its differences say nothing), and how many gaits the sampling makes look
  realisable that are not at the reference rate (or the other way round);

then times ``walk_check.check_planned_walk`` of the Table 3 walk with and without its check
between samples (``between_samples`` at ``BETWEEN_SAMPLES_RATE``).

    source scripts/env.sh && PYTHONPATH=$PWD:$PYTHONPATH python bench/bench_sample_rate.py [--gaits 100]
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core: set before numpy loads

import argparse
import dataclasses
import time

import numpy as np
from bench_mirrored_step import plannable_gaits

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer import walk_check
from heeltoe_optimizer.evaluation import EvaluationSettings, GaitMetrics, cached_model, evaluate_gait
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.walk import WalkSegment, plan_walk

RATES = (100.0, 200.0, 400.0, 1000.0, 2000.0)
REFERENCE_RATE = 5000.0
NEAR_SUPPORT_MM = 100.0
"""Gaits whose reference margin is above minus this (mm) count in the margin's statistics."""


def _scores(gaits: list[GaitParameters], rate: float) -> list[GaitMetrics]:
    model, settings = cached_model(None), EvaluationSettings()
    return [evaluate_gait(dataclasses.replace(gait, sample_rate=rate), model, settings) for gait in gaits]


def _check_times(speed_kmh: float, repeats: int) -> tuple[float, float]:
    """Seconds (best of ``repeats``) of the Table 3 walk's check with and without the check between samples."""
    model = cached_model(None)
    walk = plan_walk(GaitParameters.table3(model, speed=speed_kmh / 3.6), model)
    dynamics = compute_dynamics(walk, split=walk_check.DEFAULT_SPLIT)
    with_between, without = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        walk_check.check_planned_walk(walk, dynamics)
        with_between.append(time.perf_counter() - start)
        start = time.perf_counter()
        reports = {segment: walk_check.segment_report(walk, dynamics, segment) for segment in WalkSegment}
        walk_check.between_samples(walk, dynamics, reports)
        without.append(with_between[-1] - (time.perf_counter() - start))
    return min(with_between), min(without)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaits", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    model = cached_model(None)
    gaits = plannable_gaits(args.gaits, args.seed, model, GaitParameters())
    reference = _scores(gaits, REFERENCE_RATE)
    print(f"{len(gaits)} random plannable gaits at 0.5-2.0 km/h, constrained split, every check; against "
          f"{REFERENCE_RATE:.0f} Hz ({sum(m.realisable for m in reference)} realisable there):")
    for rate in RATES:
        scores = _scores(gaits, rate)
        energy = np.array([abs(m.energy_per_metre / r.energy_per_metre - 1.0) for m, r in zip(scores, reference)])
        margin = np.array([m.stability_margin_mm - r.stability_margin_mm for m, r in zip(scores, reference)
                           if r.stability_margin_mm > -NEAR_SUPPORT_MM])
        looks_realisable = sum(m.realisable and not r.realisable for m, r in zip(scores, reference))
        looks_not = sum(r.realisable and not m.realisable for m, r in zip(scores, reference))
        print(f"  {rate:6.0f} Hz: energy per metre {100 * np.median(energy):.3f} % (median), "
              f"{100 * np.percentile(energy, 90):.3f} % (90th percentile), {100 * energy.max():.3f} % (largest); "
              f"ZMP margin larger by {np.median(margin):.3f} mm (median), {np.percentile(margin, 90):.3f} mm "
              f"(90th percentile), {margin.max():.3f} mm (largest) over {margin.size} gaits; realisable only at "
              f"this rate {looks_realisable}, only at the reference {looks_not}")
    print(f"Table 3 walk (start, 3 cycles, stop), check_planned_walk with the check between samples at "
          f"{walk_check.BETWEEN_SAMPLES_RATE:.0f} Hz against without it (best of 5):")
    for speed_kmh in (0.5, 1.0):
        with_between, without = _check_times(speed_kmh, 5)
        print(f"  {speed_kmh} km/h: {with_between:.3f} s against {without:.3f} s (x{with_between / without:.2f})")


if __name__ == "__main__":
    main()
