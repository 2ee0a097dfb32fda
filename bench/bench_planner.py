"""Benchmark: milliseconds per planned gait cycle (median of repeats, one thread).

Two planners: ``plan_cycle`` (numpy, the pattern server's) and the optimiser evaluation's
``heeltoe_dynamics.compiled_planning.plan_cycle`` (the same per-sample maths compiled by
numba; compiled or loaded from numba's cache by ``warm_up`` before any timing).  Besides
the ms figures it prints the ratio to a reference measured in the same run and
interleaved with them, so that the ratio survives a loaded machine: scipy's periodic
CubicSpline built through the same hip knots (x drift and z) and evaluated with its first
two derivatives at the same samples, the hip part of one plan done by scipy alone.

Run: cd /work/main && source scripts/env.sh && python bench/bench_planner.py
"""

import os

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[variable] = "1"

import argparse
import dataclasses
import statistics
import time
from collections.abc import Callable

import numpy as np
from scipy.interpolate import CubicSpline

from heeltoe_dynamics import compiled_planning
from heeltoe_planner.gait import GaitTrajectory, plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import RobotModel, load_robot_model

SPEEDS_KMH = (0.5, 1.0, 1.5, 2.0)
SAMPLE_RATES_HZ = (200.0, 1000.0)


def hip_knots(params: GaitParameters, model: RobotModel) -> list[tuple[np.ndarray, np.ndarray]]:
    """(knot times s, values m) of the hip x drift and z curves of the planner."""
    hip = GaitTrajectory(params, model).hip
    return [(curve.breaks, np.append(curve.coefficients[:, 0, 0], curve.coefficients[0, 0, 0])) for curve in (hip.x_drift, hip.z)]


def scipy_hip(knots: list[tuple[np.ndarray, np.ndarray]], period: float, times: np.ndarray) -> np.ndarray:
    """Hip x drift and z, [position, velocity, acceleration] x 2 x N, from scipy periodic cubic
    splines through ``knots`` (the same curves: C2 periodic cubics through the same points)."""
    curves = []
    for breaks, values in knots:
        cubic = CubicSpline(breaks, values, bc_type="periodic")
        local = breaks[0] + np.mod(times - breaks[0], period)
        curves.append([cubic(local, order) for order in range(3)])
    return np.array(curves).transpose(1, 0, 2)


def interleaved_medians(functions: list[Callable[[], object]], repeats: int) -> list[float]:
    """Median wall times (ms) of callables timed in turn, after one warm-up each."""
    for function in functions:
        function()
    durations: list[list[float]] = [[] for _ in functions]
    for _ in range(repeats):
        for function, store in zip(functions, durations):
            start = time.perf_counter()
            function()
            store.append(time.perf_counter() - start)
    return [1e3 * statistics.median(store) for store in durations]


def bench_case(params: GaitParameters, model: RobotModel, repeats: int) -> list[float]:
    """[plan_cycle ms, compiled plan_cycle ms, scipy hip reference ms] for one parameter set."""
    times = GaitTrajectory(params, model).sample_times()
    knots = hip_knots(params, model)
    reference = scipy_hip(knots, params.cycle_period, times)
    planned = plan_cycle(params, model)
    drift = planned.q[:, 6] - params.speed * times
    if not np.allclose(reference[0], np.vstack((drift, planned.q[:, 7])), atol=1e-9, rtol=0):
        raise AssertionError("the scipy reference is not the planner's hip curve")

    def reference_run() -> np.ndarray:
        return scipy_hip(knots, params.cycle_period, times)

    if not np.allclose(compiled_planning.plan_cycle(params, model).qdd, planned.qdd, rtol=1e-13, atol=1e-12):
        raise AssertionError("the compiled planner does not plan the numpy planner's cycle")
    return interleaved_medians([lambda: plan_cycle(params, model), lambda: compiled_planning.plan_cycle(params, model),
                                reference_run], repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200, help="timed runs per case (default 200)")
    repeats = parser.parse_args().repeats
    model = load_robot_model()
    start = time.perf_counter()
    compiled_planning.warm_up(model)
    print(f"compiled planner warm-up (compile or load from numba's cache): {time.perf_counter() - start:.2f} s")
    print(f"{'speed km/h':>10} {'rate Hz':>8} {'samples':>8} {'numpy ms':>9} {'compiled ms':>12} "
          f"{'scipy hip ms':>13} {'numpy/scipy':>12} {'compiled/scipy':>15}")
    for speed in SPEEDS_KMH:
        for rate in SAMPLE_RATES_HZ:
            params = dataclasses.replace(GaitParameters.table3(model, speed=speed / 3.6), sample_rate=rate)
            plan_ms, compiled_ms, reference_ms = bench_case(params, model, repeats)
            print(f"{speed:>10.1f} {rate:>8.0f} {params.sample_count:>8d} {plan_ms:>9.3f} {compiled_ms:>12.3f} "
                  f"{reference_ms:>13.3f} {plan_ms / reference_ms:>12.2f} {compiled_ms / reference_ms:>15.2f}")
    print(f"(load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores at the end)")


if __name__ == "__main__":
    main()
