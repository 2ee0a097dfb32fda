"""Benchmark: seconds per MuJoCo physics check of a complete walk, against planning it and
against the replay's step-by-step Python loop.

For the Table 3 gait at each speed, a complete walk (start, N cycles, stop) is planned and
its dynamics computed (the reference: what making the pattern costs), then checked with
the physics check (its replay is one ``mujoco.rollout`` call), and replayed by the
step-by-step Python loop the replay was first written as (heeltoe_testing.physics_reference:
mj_step from Python, PD law in Python).  All three are timed alternately in the same run
(median of repeats, one thread), so the ratios survive a loaded machine; the figures of the
two replays are compared beside them (largest |q| difference at the samples, CoP-ZMP RMS).

Run: cd /work/main && source scripts/env.sh && PYTHONPATH=. python bench/bench_physics_check.py [--cycles 3] [--repeats 3]
"""

import os

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[variable] = "1"

import argparse
import statistics
import time

import numpy as np

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer.walk_check import DEFAULT_SPLIT, check_planned_walk
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.walk import WalkParameters, plan_walk
from heeltoe_testing.physics_reference import stepped_replay

SPEEDS_KMH = (0.5, 1.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    model = load_robot_model()
    walk_parameters = WalkParameters(cycles=args.cycles)
    print(f"complete walk: start, {args.cycles} cycles, stop; Table 3 gait; median of {args.repeats}")
    print(f"{'speed':>9} {'walk':>7} {'plan+dynamics':>14} {'physics check':>14} {'/plan':>6} "
          f"{'Python loop':>12} {'loop/check':>11}  physics verdict; replay vs loop")
    for speed_kmh in SPEEDS_KMH:
        params = GaitParameters.table3(model, speed=speed_kmh / 3.6)
        planning, checking, looping = [], [], []
        for _ in range(args.repeats):
            started = time.perf_counter()
            walk = plan_walk(params, model, walk_parameters)
            dynamics = compute_dynamics(walk, split=DEFAULT_SPLIT)
            planned = time.perf_counter()
            check = check_planned_walk(walk, dynamics)
            checked = time.perf_counter()
            reference = stepped_replay(walk, dynamics.tau)
            looped = time.perf_counter()
            planning.append(planned - started)
            checking.append(checked - planned)
            looping.append(looped - checked)
        plan_s, check_s, loop_s = (statistics.median(times) for times in (planning, checking, looping))
        difference = float(np.max(np.abs(check.replay.q - reference.q)))
        print(f"{speed_kmh:>5.1f} km/h {walk.time[-1]:>5.2f} s {1e3 * plan_s:>11.1f} ms {check_s:>12.2f} s "
              f"{check_s / plan_s:>6.1f} {loop_s:>10.2f} s {loop_s / check_s:>10.1f}x  "
              f"{'passed' if check.verdict.passed else 'failed'}{'' if check.realisable else ' (walk not realisable)'}; "
              f"max |q - q_loop| {difference:.1e}, "
              f"CoP-ZMP RMS {1e3 * check.verdict.cop_zmp_rms:.2f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
