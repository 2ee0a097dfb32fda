"""Hip trajectory of Section 2.2: x pinned at the 5 instants of Eq. 4, z at the 4 of Eq. 5.

``hip_x - V*t`` and ``hip_z`` are periodic C2 cubic splines over 2*T_c, so the hip is C2
everywhere, across the cycle's wrap too; the trunk stays upright (pitch 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.sample_kernels import periodic_time
from heeltoe_planner.splines import SystemSolver, evaluate_curves, periodic_cubic_spline, solve_system


class HipTrajectory:
    """World x, z of the hip (the trunk frame origin) as continuous functions of time;
    ``solver`` solves the splines' linear systems (``splines.SystemSolver``)."""

    def __init__(self, params: GaitParameters, solver: SystemSolver = solve_system) -> None:
        self.speed = params.speed
        self.period = params.cycle_period
        x_times, x_values, z_times, z_values = hip_knots(params)
        self.x_drift = periodic_cubic_spline(x_times, x_values, solver)
        """x_h - V*t over [0, 2*T_c] (m)."""
        self.z = periodic_cubic_spline(z_times, z_values, solver)
        """z_h over [T_d/2, T_d/2 + 2*T_c] (m)."""

    def evaluate(self, times: np.ndarray) -> np.ndarray:
        """Hip [position, velocity, acceleration] x [x, z] at ``times`` (N,): array (3, 2, N) (m, s)."""
        return evaluate_hips([self], [np.asarray(times, dtype=float)])


def hip_knots(params: GaitParameters) -> tuple[list[float], list[float], list[float], list[float]]:
    """The knots of the hip's two periodic splines: times (s) and values (m) of x_h - V*t over
    [0, 2*T_c] (Eq. 4 less V*t), then of z_h over [T_d/2, T_d/2 + 2*T_c] (Eq. 5), each ending
    one period after its start at its start value."""
    step = params.step_period
    double = params.double_support_time
    half_single = 0.5 * params.single_support_time
    # V*T_c = D_c, so the drift repeats every T_c.
    at_end = params.x_ed
    at_start = params.step_length - params.x_sd - params.speed * double
    low, high = params.hip_height_min, params.hip_height_max
    z_start = 0.5 * double
    return ([0.0, double, step, step + double, 2.0 * step], [at_end, at_start, at_end, at_start, at_end],
            [z_start, double + half_single, step + 0.5 * double, step + double + half_single,
             z_start + params.cycle_period], [low, high, low, high, low])


def evaluate_hips(hips: Sequence[HipTrajectory], times: Sequence[np.ndarray]) -> np.ndarray:
    """Each hip trajectory at its own float ``times``, in one numpy pass: array (3, 2, total) as
    ``HipTrajectory.evaluate`` gives each, the trajectories' samples one after another."""
    counts = [at.shape[0] for at in times]
    result = np.empty((3, 2, sum(counts)))
    result[:, :1] = evaluate_curves([hip.x_drift for hip in hips], [
        periodic_time(at, float(hip.x_drift.breaks[0]), hip.period) for hip, at in zip(hips, times)])
    drift = [hip.speed * at for hip, at in zip(hips, times)]
    result[0, 0] += drift[0] if len(hips) == 1 else np.concatenate(drift)
    result[1, 0] += hips[0].speed if len(hips) == 1 else np.repeat([hip.speed for hip in hips], counts)
    result[:, 1:] = evaluate_curves([hip.z for hip in hips], [
        periodic_time(at, float(hip.z.breaks[0]), hip.period) for hip, at in zip(hips, times)])
    return result
