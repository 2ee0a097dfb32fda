"""The compiled contact kernels against independent numpy computations on the same inputs.

The constrained split is checked against a brute-force solution of its QP: every active set
of inequality rows, each solved as a KKT system by numpy's least squares, the cheapest
feasible candidate kept (no early stop, no null-space parametrisation).  The tiny dense
helpers are checked against LAPACK through numpy.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from heeltoe_dynamics import rigid_body
from heeltoe_dynamics.dynamics import compute_dynamics_from_arrays
from heeltoe_dynamics.small_linear_algebra import minimum_norm_solution, orthogonal_complement
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import load_robot_model

MODEL = load_robot_model()
SWING, FLAT, HEEL, TOE = FootPhase.SWING, FootPhase.FLAT, FootPhase.HEEL, FootPhase.TOE
DOUBLE_SUPPORT_PAIRS = [(a, b) for a in (FLAT, HEEL, TOE) for b in (FLAT, HEEL, TOE)]


def _random_double_support(count: int, seed: int) -> tuple[np.ndarray, ...]:
    """Random states near standing, every double-support phase pair in turn."""
    rng = np.random.default_rng(seed)
    q = np.zeros((count, 9))
    q[:, [0, 3]] = rng.uniform(-0.5, 0.2, (count, 2))
    q[:, [1, 4]] = rng.uniform(0.1, 0.8, (count, 2))
    q[:, [2, 5]] = rng.uniform(-0.3, 0.3, (count, 2))
    q[:, 6:] = np.c_[rng.uniform(-0.1, 0.1, count), rng.uniform(0.7, 0.8, count), rng.uniform(-0.1, 0.1, count)]
    phase = np.array([DOUBLE_SUPPORT_PAIRS[k % len(DOUBLE_SUPPORT_PAIRS)] for k in range(count)], dtype=np.int8)
    return np.arange(count) * 0.005, q, rng.normal(0.0, 1.0, (count, 9)), rng.normal(0.0, 2.0, (count, 9)), phase
POINT = {FLAT: 0, HEEL: 1, TOE: 2}


def _contact_rows(kinematics, k: int, pair, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample k's used Jacobian rows J (nc, 9) and unit inequality rows G (m, nc), G F <= 0."""
    rows, inequalities, start = [], [], 0
    for side, phase in enumerate(pair):
        if phase == SWING:
            continue
        rows += [kinematics.jacobian[k, side, POINT[phase], 0], kinematics.jacobian[k, side, POINT[phase], 1]]
        leg = MODEL.legs[side]
        local = [[0.0, -1.0, 0.0], [1.0, -mu, 0.0], [-1.0, -mu, 0.0]]
        if phase == FLAT:
            rows.append(kinematics.pitch_jacobian[k, side])
            local += [[0.0, -leg.toe_length, -1.0], [0.0, -leg.heel_length, 1.0]]
        width = 3 if phase == FLAT else 2
        for row in local:
            padded = np.zeros(6)
            padded[start : start + width] = row[:width]
            inequalities.append(padded)
        start += width
    g = np.array(inequalities)[:, :start] if inequalities else np.zeros((0, 0))
    return np.array(rows).reshape(-1, 9), g / np.linalg.norm(g, axis=1, keepdims=True) if g.size else g


def _brute_force_least_torque(generalized: np.ndarray, jacobian: np.ndarray, g: np.ndarray) -> tuple[float, np.ndarray]:
    """(least sum(tau^2), its tau) over F with J_base^T F = Q_base and G F <= tolerance, by
    trying every active set of at most nc - 3 rows (inf, None if none is feasible)."""
    count = jacobian.shape[0]
    joints, base = jacobian[:, :6].T, jacobian[:, 6:].T
    tolerance = max(np.max(np.abs(generalized[6:])), 1.0) * 1e-9
    best_cost, best_tau = np.inf, None
    for size in range(max(count - 3, 0) + 1):
        for active in itertools.combinations(range(g.shape[0]), size):
            constraint = np.vstack([base, g[list(active)]])
            rhs = np.concatenate([generalized[6:], np.zeros(size)])
            hessian = joints.T @ joints + 1e-12 * np.eye(count)
            kkt = np.block([[hessian, constraint.T], [constraint, np.zeros((constraint.shape[0],) * 2)]])
            solution = np.linalg.lstsq(kkt, np.concatenate([joints.T @ generalized[:6], rhs]), rcond=None)[0]
            force = solution[:count]
            if np.max(np.abs(base @ force - generalized[6:])) > 1e3 * tolerance:
                continue  # dependent active rows: lstsq's answer does not meet them
            if g.size and np.max(g @ force) > tolerance:
                continue
            tau = generalized[:6] - joints @ force
            if tau @ tau < best_cost:
                best_cost, best_tau = float(tau @ tau), tau
    return best_cost, best_tau


def _motions():
    cycles = [plan_cycle(GaitParameters.table3(MODEL, speed=speed / 3.6), MODEL) for speed in (1.0, 2.0)]
    yield from ((c.time, c.q, c.qd, c.qdd, c.phase) for c in cycles)
    yield _random_double_support(72, seed=21)


@pytest.mark.parametrize("mu", [0.6, 0.25])
def test_constrained_kernel_finds_the_brute_force_optimum(mu: float) -> None:
    """Same least torque (to 1e-9 relative: both solve the same QP whose constraints hold to
    1e-9 of the base force, and sum(tau^2) is strictly convex in tau, so tau itself is unique;
    tau to 1e-6 of the largest generalised force covers the KKT systems' conditioning) and the
    same verdict on whether a physical split exists, on planned cycles and random states."""
    checked = 0
    for time, q, qd, qdd, phase in _motions():
        result = compute_dynamics_from_arrays(time, q, qd, qdd, phase, MODEL, split="constrained",
                                              friction_coefficient=mu)
        kinematics = rigid_body.contact_kinematics(MODEL, q, qd)
        generalized = rigid_body.inverse_dynamics(MODEL, q, qd, qdd)
        actuated = np.char.find(result.reason.astype(str), "underactuated") < 0
        double = np.flatnonzero(np.all(phase != SWING, axis=1) & actuated)
        for k in double[:: max(1, double.size // 20)]:
            jacobian, g = _contact_rows(kinematics, k, tuple(FootPhase(int(v)) for v in phase[k]), mu)
            cost, tau = _brute_force_least_torque(generalized[k], jacobian, g)
            scale = max(np.max(np.abs(generalized[k])), 1.0)
            if tau is None:
                assert "no split" in result.reason[k], k
                continue
            assert "no split" not in result.reason[k], k
            assert np.sum(result.tau[k] ** 2) == pytest.approx(cost, rel=1e-9, abs=1e-9 * scale**2)
            np.testing.assert_allclose(result.tau[k], tau, rtol=0, atol=1e-6 * scale)
            checked += 1
    assert checked > 40


def test_orthogonal_complement_matches_lapack_qr() -> None:
    """An orthonormal basis of the same subspace as the trailing columns of LAPACK's complete QR,
    also when a column is zero from the diagonal down (no reflection: the scratch row of
    that reflector must not be read)."""
    rng = np.random.default_rng(3)
    unreflected = rng.normal(size=(5, 3))
    unreflected[1:, 1] = 0.0
    for columns in [rng.normal(size=(rows, 3)) for rows in (4, 5, 6)] + [unreflected]:
        rows = columns.shape[0]
        basis = np.full((rows, rows - 3), np.nan)  # scratch and output filled with garbage first
        orthogonal_complement(columns.copy(), np.full((3, rows), np.nan), basis)
        reference = np.linalg.qr(columns, mode="complete")[0][:, 3:]
        np.testing.assert_allclose(basis.T @ basis, np.eye(rows - 3), atol=1e-13)
        np.testing.assert_allclose(columns.T @ basis, 0.0, atol=1e-13)
        np.testing.assert_allclose(basis @ basis.T, reference @ reference.T, atol=1e-13)


def test_minimum_norm_solution_matches_lstsq() -> None:
    """Independent rows (Cholesky path), dependent rows and too few columns (pseudoinverse path)."""
    rng = np.random.default_rng(4)
    dependent = rng.normal(size=(3, 5))
    dependent[2] = dependent[0] + dependent[1]
    for matrix in (rng.normal(size=(3, 5)), rng.normal(size=(3, 3)), dependent, rng.normal(size=(3, 2))):
        rhs = rng.normal(size=3)
        np.testing.assert_allclose(minimum_norm_solution(matrix, rhs), np.linalg.lstsq(matrix, rhs, rcond=None)[0],
                                   rtol=1e-10, atol=1e-12)



def _all_phase_pairs(count: int, seed: int) -> tuple[np.ndarray, ...]:
    """Random states near standing with random phase pairs, all 16 (flight and single edges too)."""
    time, q, qd, qdd, _ = _random_double_support(count, seed)
    pairs = [(a, b) for a in FootPhase for b in FootPhase]
    phase = np.array([pairs[k] for k in np.random.default_rng(seed + 1).integers(0, len(pairs), count)], dtype=np.int8)
    return time, q, qd, qdd, phase


@pytest.mark.parametrize("split", ["constrained", "pseudoinverse"])
def test_samples_solved_together_get_the_numbers_they_get_alone(split: str) -> None:
    """The split kernels solve the samples of one phase pair together, each step over all of
    them: every sample must come out byte for byte as when it is solved on its own (a lane
    mixing into another, or a group cut wrong, would show), in any order of the samples, on
    random states of every phase pair and on a planned cycle (whose consecutive samples of the
    same phases start the active-set search from the previous optimum)."""
    fields = ("tau", "wrench", "feasible", "reason")
    planned = plan_cycle(GaitParameters.table3(MODEL), MODEL)
    for time, q, qd, qdd, phase in [_all_phase_pairs(160, seed=31),
                                    (planned.time, planned.q, planned.qd, planned.qdd, planned.phase)]:
        together = compute_dynamics_from_arrays(time, q, qd, qdd, phase, MODEL, split=split)
        for k in range(0, len(time), 3):
            alone = compute_dynamics_from_arrays(time[k:k + 1], q[k:k + 1], qd[k:k + 1], qdd[k:k + 1],
                                                 phase[k:k + 1], MODEL, split=split)
            for field in fields:
                assert getattr(alone, field)[0].tobytes() == getattr(together, field)[k].tobytes(), (k, field)
    time, q, qd, qdd, phase = _all_phase_pairs(160, seed=33)
    order = np.random.default_rng(34).permutation(len(time))
    straight = compute_dynamics_from_arrays(time, q, qd, qdd, phase, MODEL, split=split)
    shuffled = compute_dynamics_from_arrays(time[order], q[order], qd[order], qdd[order], phase[order], MODEL,
                                            split=split)
    for field in fields:
        assert getattr(shuffled, field).tobytes() == getattr(straight, field)[order].tobytes(), field
