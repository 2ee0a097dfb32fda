"""Benchmark: seconds per MuJoCo physics check of a complete walk, against planning it.

For the Table 3 gait at each speed, a complete walk (start, N cycles, stop) is planned and
its dynamics computed (the reference: what making the pattern costs), then replayed in
MuJoCo with the physics check.  Both are timed alternately in the same run (median of
repeats, one thread), and the ratio check / (plan + dynamics) is printed beside the
figures, so it survives a loaded machine.

Run: cd /work/main && source scripts/env.sh && python bench/bench_physics_check.py [--cycles 3] [--repeats 3]
"""

import os

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[variable] = "1"

import argparse
import statistics
import time

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer.walk_check import DEFAULT_SPLIT, check_planned_walk
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.walk import WalkParameters, plan_walk

SPEEDS_KMH = (0.5, 1.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    model = load_robot_model()
    walk_parameters = WalkParameters(cycles=args.cycles)
    print(f"complete walk: start, {args.cycles} cycles, stop; Table 3 gait; median of {args.repeats}")
    print(f"{'speed':>9} {'walk':>7} {'plan+dynamics':>14} {'physics check':>14} {'ratio':>7}  verdict")
    for speed_kmh in SPEEDS_KMH:
        params = GaitParameters.table3(model, speed=speed_kmh / 3.6)
        planning, checking = [], []
        for _ in range(args.repeats):
            started = time.perf_counter()
            walk = plan_walk(params, model, walk_parameters)
            dynamics = compute_dynamics(walk, split=DEFAULT_SPLIT)
            planned = time.perf_counter()
            check = check_planned_walk(walk, dynamics)
            checked = time.perf_counter()
            planning.append(planned - started)
            checking.append(checked - planned)
        plan_s, check_s = statistics.median(planning), statistics.median(checking)
        print(f"{speed_kmh:>5.1f} km/h {walk.time[-1]:>5.2f} s {1e3 * plan_s:>11.1f} ms {check_s:>12.2f} s "
              f"{check_s / plan_s:>7.0f}  {'passed' if check.passed else 'failed'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
