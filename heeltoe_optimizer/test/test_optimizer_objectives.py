"""Objectives on hand-checkable arrays: energy measures, Eq. 17 scaling, Eq. 18 margin."""

import math

import numpy as np
import pytest

from heeltoe_optimizer import compiled_checks
from heeltoe_optimizer.objectives import (
    cycle_work,
    energies_per_metre_of_power,
    energies_per_metre_of_sums,
    energy_per_metre,
    joint_power,
    peak_abs,
    stability_margin_mm,
    support_margin,
)

PERIOD = 1.6  # s
SAMPLES = 1000


def _time() -> np.ndarray:
    return np.arange(SAMPLES) * PERIOD / SAMPLES


def _sine_velocity(amplitude: float) -> np.ndarray:
    """Joint 0 moves with qd = amplitude sin(2 pi t / period); the others are still."""
    qd = np.zeros((SAMPLES, 6))
    qd[:, 0] = amplitude * np.sin(2.0 * math.pi * _time() / PERIOD)
    return qd


def test_constant_torque_on_a_sine_velocity():
    """tau = 2 N m, qd = 3 sin: net work 0; positive work 2*3*T/pi; absolute twice that."""
    tau = np.zeros((SAMPLES, 6))
    tau[:, 0] = 2.0
    qd = _sine_velocity(3.0)
    expected_positive = 2.0 * 3.0 * PERIOD / math.pi
    distance = 0.8
    assert energy_per_metre(tau, qd, PERIOD, distance, "signed") == pytest.approx(0.0, abs=1e-12)
    assert energy_per_metre(tau, qd, PERIOD, distance) == pytest.approx(
        expected_positive / distance, rel=1e-5
    )
    assert energy_per_metre(tau, qd, PERIOD, distance, "absolute") == pytest.approx(
        2.0 * expected_positive / distance, rel=1e-5
    )


def test_damper_work_is_the_same_for_every_measure():
    """tau = c qd always absorbs: power c qd^2 >= 0, work c A^2 T / 2 (exact on a periodic grid)."""
    qd = _sine_velocity(1.5)
    tau = 4.0 * qd
    expected = 4.0 * 1.5**2 * PERIOD / 2.0
    for measure in ("positive", "absolute", "signed"):
        assert cycle_work(joint_power(tau, qd), PERIOD, measure) == pytest.approx(expected, rel=1e-12)


def test_static_gait_costs_nothing_whatever_the_torque():
    tau = np.full((SAMPLES, 6), 50.0)
    qd = np.zeros((SAMPLES, 6))
    for measure in ("positive", "absolute", "signed"):
        assert energy_per_metre(tau, qd, PERIOD, 0.8, measure) == 0.0


def test_eq17_divides_the_cycle_work_by_the_cycle_distance():
    """A constant 10 W on one joint over a 2 s cycle covering 2*D_c = 0.8 m: 25 J/m."""
    tau = np.zeros((200, 6))
    qd = np.zeros((200, 6))
    tau[:, 2], qd[:, 2] = 5.0, 2.0
    assert energy_per_metre(tau, qd, 2.0, 0.8) == pytest.approx(25.0, rel=1e-14)


def test_joints_add_up():
    qd = np.tile(_sine_velocity(1.0)[:, :1], (1, 6))
    tau = np.ones((SAMPLES, 6))
    one = cycle_work(joint_power(tau[:, :1], qd[:, :1]), PERIOD)
    assert cycle_work(joint_power(tau, qd), PERIOD) == pytest.approx(6.0 * one, rel=1e-12)


def test_invalid_arguments_are_refused():
    tau = qd = np.ones((10, 6))
    with pytest.raises(ValueError, match="measure"):
        energy_per_metre(tau, qd, 1.0, 1.0, "net")
    with pytest.raises(ValueError, match="period"):
        energy_per_metre(tau, qd, 0.0, 1.0)
    with pytest.raises(ValueError, match="distance"):
        energy_per_metre(tau, qd, 1.0, 0.0)


def test_margin_of_a_zmp_sweeping_inside_a_fixed_interval():
    """ZMP from 0.05 to 0.15 m over the interval [0, 0.2] m: nearest border 50 mm away."""
    zmp = np.linspace(0.05, 0.15, 101)
    interval = np.tile([0.0, 0.2], (101, 1))
    margins = support_margin(zmp, interval)
    assert margins[50] == pytest.approx(0.1)
    assert stability_margin_mm(zmp, interval) == pytest.approx(50.0)


def test_margin_is_negative_outside_and_ignores_the_interval_order():
    zmp = np.array([0.1, 0.25, 0.1])
    interval = np.array([[0.0, 0.2], [0.2, 0.0], [0.3, -0.1]])
    assert support_margin(zmp, interval) == pytest.approx([0.1, -0.05, 0.2])
    assert stability_margin_mm(zmp, interval) == pytest.approx(-50.0)


def test_margin_follows_a_moving_interval():
    """Single support on a 0.25 m foot that moves, with the ZMP 30 mm behind its toe."""
    heel = np.linspace(0.0, 0.4, 50)
    interval = np.column_stack([heel, heel + 0.25])
    zmp = heel + 0.22
    assert stability_margin_mm(zmp, interval) == pytest.approx(30.0)


def test_peaks_per_column():
    values = np.array([[1.0, -7.0], [-3.0, 2.0], [2.5, 6.5]])
    assert peak_abs(values) == pytest.approx([3.0, 7.0])


@pytest.mark.parametrize("samples", [1, 7, 8, 100, 129, 576, 1003])
def test_the_compiled_objective_pass_is_the_numpy_definitions_to_the_bit(samples):
    """compiled_checks.objective_pass (the evaluation's fused pass) against the functions above
    on random (N, 6) torques and (N, 9) rates spread over six decades, with negative and zero
    powers, a swapped interval and no support (NaN) at one sample: every sum, peak and the
    margin equal exactly (numpy's pairwise summation order reproduced)."""
    rng = np.random.default_rng(samples)
    tau = rng.standard_normal((samples, 6)) * 10.0 ** rng.uniform(-3.0, 3.0, (samples, 6))
    qd = rng.standard_normal((samples, 9))
    qd[::5, 2] = 0.0
    zmp = rng.uniform(-0.1, 0.3, samples)
    interval = np.sort(rng.uniform(-0.1, 0.3, (samples, 2)), axis=1)
    interval[::3] = interval[::3, ::-1]
    power, sums, peak_torque, peak_power = np.empty((samples, 6)), np.empty(3), np.empty(6), np.empty(6)
    margin = compiled_checks.objective_pass(tau, qd, zmp, interval, power, sums, peak_torque, peak_power)
    expected_power = joint_power(tau, qd[:, :6])
    np.testing.assert_array_equal(power, expected_power)
    expected_sums = [np.maximum(expected_power, 0.0).sum(), np.abs(expected_power).sum(), expected_power.sum()]
    assert sums.tolist() == [float(total) for total in expected_sums]
    assert energies_per_metre_of_sums(sums.tolist(), samples, PERIOD, 0.8) == energies_per_metre_of_power(
        expected_power, PERIOD, 0.8)
    np.testing.assert_array_equal(peak_torque, peak_abs(tau))
    np.testing.assert_array_equal(peak_power, peak_abs(expected_power))
    assert 1000.0 * margin == stability_margin_mm(zmp, interval)
    interval[samples // 2] = np.nan
    margin = compiled_checks.objective_pass(tau, qd, zmp, interval, power, sums, peak_torque, peak_power)
    assert math.isnan(margin) and math.isnan(stability_margin_mm(zmp, interval))
