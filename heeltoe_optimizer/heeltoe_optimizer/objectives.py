"""The two objectives of Section 4 (Eq. 17, Eq. 18) and the peak loads, on plain arrays.

Every function takes arrays sampled uniformly over one periodic gait cycle
(``N`` samples ``dt = period / N`` apart, the sample after the last being the
first again), so integrating is a plain sum times ``dt``: on a periodic grid the
rectangle rule is the trapezoid rule.

Energy per metre (Eq. 17): one cycle ``2*T_c`` carries the robot ``2*D_c``
forward, so the work over the cycle is divided by ``2*D_c`` (the paper prints
``2/D_c``).  Three measures of the joint work are offered (``EnergyMeasure``).

Stability margin (Eq. 18): in the plane the support polygon is the interval
``[x_min, x_max]``; the margin at a sample is the signed distance from the ZMP
to the nearest end, positive inside.  The gait's margin is the minimum over the
cycle, reported in millimetres (the GA maximises it, i.e. minimises ``-margin``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from heeltoe_ros.choices import Choice, parse_choice


class EnergyMeasure(Choice):
    """How the joint work of a cycle is counted (the ``energy_measure`` parameter's strings)."""

    POSITIVE = "positive"
    """The default: the sum over joints of the positive part of the joint power ``tau * qd``,
    i.e. what the actuators spend when braking recovers nothing."""
    ABSOLUTE = "absolute"
    """``|tau * qd|``: braking costs as much as driving."""
    SIGNED = "signed"
    """The net work, zero over a periodic gait (a check, not an objective)."""


ENERGY_MEASURES: tuple[EnergyMeasure, ...] = tuple(EnergyMeasure)
"""Every measure, in its order of definition."""


def joint_power(tau: np.ndarray, joint_velocity: np.ndarray) -> np.ndarray:
    """Mechanical power of each joint, ``tau * qd`` (W) for torques (N m) and rates (rad/s)."""
    power: np.ndarray = np.asarray(tau, dtype=float) * np.asarray(joint_velocity, dtype=float)
    return power


def cycle_work(power: np.ndarray, period: float, measure: EnergyMeasure = EnergyMeasure.POSITIVE) -> float:
    """Joint work over one periodic cycle (J) from power samples (N, joints) in W.

    ``period`` is the cycle duration ``2*T_c`` (s); ``measure`` is one of
    ``ENERGY_MEASURES``.
    """
    power = np.asarray(power, dtype=float)
    if period <= 0.0:
        raise ValueError(f"period must be positive, got {period} s")
    return _work(power, period / power.shape[0], parse_choice(EnergyMeasure, measure, "energy measure"))


def _work(power: np.ndarray, dt: float, measure: EnergyMeasure) -> float:
    """The rectangle-rule integral (J) of ``measure``'s integrand of ``power`` (N, joints) W, samples ``dt`` s apart."""
    if measure == EnergyMeasure.POSITIVE:
        integrand = np.maximum(power, 0.0)
    elif measure == EnergyMeasure.ABSOLUTE:
        integrand = np.abs(power)
    else:
        integrand = power
    return float(integrand.sum() * dt)


def energy_per_metre(
    tau: np.ndarray,
    joint_velocity: np.ndarray,
    period: float,
    distance: float,
    measure: EnergyMeasure = EnergyMeasure.POSITIVE,
) -> float:
    """Eq. 17: joint work over one cycle divided by the distance it covers (J/m).

    ``tau`` (N m) and ``joint_velocity`` (rad/s) are (N, joints) over one cycle of
    ``period = 2*T_c`` seconds that advances the robot ``distance = 2*D_c`` metres.
    """
    return energies_per_metre(tau, joint_velocity, period, distance)[parse_choice(EnergyMeasure, measure,
                                                                                 "energy measure")]


def energies_per_metre(tau: np.ndarray, joint_velocity: np.ndarray, period: float,
                       distance: float) -> dict[EnergyMeasure, float]:
    """``energy_per_metre`` under every measure (J/m), from one computation of the power."""
    return energies_per_metre_of_power(joint_power(tau, joint_velocity), period, distance)


def energies_per_metre_of_power(power: np.ndarray, period: float, distance: float) -> dict[EnergyMeasure, float]:
    """``energies_per_metre`` from the joint power (N, joints) W already computed (``joint_power``)."""
    _check_cycle(period, distance)
    dt = period / power.shape[0]
    return {measure: _work(power, dt, measure) / distance for measure in ENERGY_MEASURES}


def energies_per_metre_of_sums(power_sums: Sequence[float], samples: int, period: float, distance: float
                               ) -> dict[EnergyMeasure, float]:
    """``energies_per_metre_of_power`` from the sums over all ``samples`` of each measure's
    integrand of the power (W, in ``ENERGY_MEASURES`` order, each added as ``ndarray.sum``
    adds): the same numbers."""
    _check_cycle(period, distance)
    dt = period / samples
    return {measure: total * dt / distance for measure, total in zip(ENERGY_MEASURES, power_sums)}


def _check_cycle(period: float, distance: float) -> None:
    """Raise ValueError unless the cycle's ``period`` (s) and ``distance`` (m) are positive."""
    if distance <= 0.0:
        raise ValueError(f"distance must be positive, got {distance} m")
    if period <= 0.0:
        raise ValueError(f"period must be positive, got {period} s")


def support_margin(zmp: np.ndarray, support_interval: np.ndarray) -> np.ndarray:
    """Signed distance (m) from the ZMP (N,) to the nearer end of its support interval (N, 2).

    Positive while the ZMP lies inside ``[min, max]``, negative outside.
    """
    zmp = np.asarray(zmp, dtype=float)
    interval = np.asarray(support_interval, dtype=float)
    lower = np.minimum(interval[:, 0], interval[:, 1])
    upper = np.maximum(interval[:, 0], interval[:, 1])
    margin: np.ndarray = np.minimum(zmp - lower, upper - zmp)
    return margin


def stability_margin_mm(zmp: np.ndarray, support_interval: np.ndarray) -> float:
    """Eq. 18: the smallest support margin over the cycle, in millimetres."""
    return float(1000.0 * support_margin(zmp, support_interval).min())


def peak_abs(values: np.ndarray) -> np.ndarray:
    """Largest magnitude of each column (same unit as ``values``), shape (columns,)."""
    # Reduced along contiguous rows: numpy's max over axis 0 of an (N, 6) array costs several times more.
    peaks: np.ndarray = np.ascontiguousarray(np.abs(np.asarray(values, dtype=float)).T).max(axis=1)
    return peaks
