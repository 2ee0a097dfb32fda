"""Contact split, ZMPs, statics and conservation checks of compute_dynamics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from heeltoe_dynamics import rigid_body
from heeltoe_dynamics.contacts import SPLITS
from heeltoe_dynamics.dynamics import compute_dynamics, compute_dynamics_from_arrays, support_interval
from heeltoe_dynamics.parameters import GRAVITY
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import load_robot_model

MODEL = load_robot_model()
SWING, FLAT, HEEL, TOE = FootPhase.SWING, FootPhase.FLAT, FootPhase.HEEL, FootPhase.TOE
SOLVABLE_PAIRS = [
    (FLAT, SWING), (SWING, FLAT), (FLAT, FLAT), (FLAT, HEEL), (HEEL, FLAT),
    (TOE, FLAT), (FLAT, TOE), (TOE, HEEL), (HEEL, TOE), (HEEL, HEEL), (TOE, TOE),
]


@pytest.fixture(scope="module")
def cycle():
    return plan_cycle(GaitParameters.table3(MODEL), MODEL)


def random_motion(count: int, seed: int) -> tuple[np.ndarray, ...]:
    """Random states near a standing pose, with every solvable phase pair in turn."""
    rng = np.random.default_rng(seed)
    q = np.zeros((count, 9))
    q[:, [0, 3]] = rng.uniform(-0.5, 0.2, (count, 2))
    q[:, [1, 4]] = rng.uniform(0.1, 0.8, (count, 2))
    q[:, [2, 5]] = rng.uniform(-0.3, 0.3, (count, 2))
    q[:, 6:] = np.c_[rng.uniform(-0.1, 0.1, count), rng.uniform(0.7, 0.8, count), rng.uniform(-0.1, 0.1, count)]
    qd = rng.normal(0.0, 1.0, (count, 9))
    qdd = rng.normal(0.0, 2.0, (count, 9))
    phase = np.array([SOLVABLE_PAIRS[k % len(SOLVABLE_PAIRS)] for k in range(count)], dtype=np.int8)
    return np.arange(count) * 0.005, q, qd, qdd, phase


def total_mass() -> float:
    return MODEL.total_mass


@pytest.mark.parametrize("split", SPLITS)
def test_zmps_agree_on_the_planned_cycle(cycle, split) -> None:
    result = compute_dynamics(cycle, split=split)
    pairs = {tuple(pair) for pair in cycle.phase.tolist()}
    assert {(FLAT, HEEL), (FLAT, FLAT), (TOE, FLAT), (SWING, FLAT), (HEEL, FLAT), (FLAT, TOE), (FLAT, SWING)} <= pairs
    np.testing.assert_allclose(result.zmp_reaction, result.zmp_kinematic, rtol=0, atol=1e-6)
    assert np.all(result.zmp_kinematic >= result.support_interval[:, 0] - 1e-9)
    assert np.all(result.zmp_kinematic <= result.support_interval[:, 1] + 1e-9)
    assert np.all(result.wrench[cycle.phase == SWING] == 0.0)


@pytest.mark.parametrize("split", SPLITS)
def test_zmps_and_net_force_agree_at_random_states(split) -> None:
    time, q, qd, qdd, phase = random_motion(220, seed=7)
    result = compute_dynamics_from_arrays(time, q, qd, qdd, phase, MODEL, split=split)
    assert not np.any(np.char.find(result.reason, "underactuated") >= 0)
    np.testing.assert_allclose(result.zmp_reaction, result.zmp_kinematic, rtol=0, atol=1e-6)
    links = rigid_body.link_kinematics(MODEL, q, qd, qdd)
    masses = np.array([MODEL.trunk.mass] + [link.mass for leg in MODEL.legs for link in (leg.thigh, leg.shank, leg.foot)])
    expected = np.einsum("l,nlc->nc", masses, links.com_acceleration) + [0.0, total_mass() * GRAVITY]
    np.testing.assert_allclose(result.wrench[:, :, :2].sum(axis=1), expected, rtol=0, atol=1e-8)


def test_net_ground_force_equals_finite_difference_com_acceleration() -> None:
    """CoM acceleration from 4th-order finite differences of CoM positions (independent of qdd)."""
    rng = np.random.default_rng(8)
    amplitude, frequency, offset = rng.uniform(0.05, 0.2, 9), rng.uniform(1.0, 3.0, 9), rng.uniform(0, 6, 9)
    base = np.array([-0.3, 0.5, -0.1, 0.1, 0.3, 0.05, 0.0, 0.75, 0.0])

    def q_at(t):
        return base + amplitude * np.sin(frequency * t[:, None] + offset)

    t = np.linspace(0.0, 1.0, 21)
    q = q_at(t)
    qd = amplitude * frequency * np.cos(frequency * t[:, None] + offset)
    qdd = -amplitude * frequency**2 * np.sin(frequency * t[:, None] + offset)
    phase = np.tile(np.array([FLAT, TOE], dtype=np.int8), (t.size, 1))
    result = compute_dynamics_from_arrays(t, q, qd, qdd, phase, MODEL)
    masses = np.array([MODEL.trunk.mass] + [link.mass for leg in MODEL.legs for link in (leg.thigh, leg.shank, leg.foot)])

    def com(times):
        links = rigid_body.link_kinematics(MODEL, q_at(times), qd, qdd)
        return np.einsum("l,nlc->nc", masses, links.com) / masses.sum()

    h = 1e-3
    stencil = [(-2, -1 / 12), (-1, 16 / 12), (0, -30 / 12), (1, 16 / 12), (2, -1 / 12)]
    acceleration = sum(weight * com(t + k * h) for k, weight in stencil) / h**2
    expected = masses.sum() * (acceleration + [0.0, GRAVITY])
    weight = masses.sum() * GRAVITY
    np.testing.assert_allclose(result.wrench[:, :, :2].sum(axis=1), expected, rtol=0, atol=1e-8 * weight)


def test_static_single_support_matches_hand_computation() -> None:
    """Standing on the right foot, trunk pitched by a, both thighs hanging vertical."""
    a = 0.1
    q = np.zeros((1, 9))
    q[0, [0, 3, 8]] = [-a, -a, a]
    leg_height = MODEL.right.length
    q[0, 7] = leg_height
    zeros = np.zeros_like(q)
    for split in SPLITS:
        result = compute_dynamics_from_arrays([0.0], q, zeros, zeros, [[FLAT, SWING]], MODEL, split=split)
        g = GRAVITY
        trunk_x = MODEL.trunk.com[0] * np.cos(a) + MODEL.trunk.com[1] * np.sin(a)
        left, right = MODEL.left, MODEL.right
        left_leg_moment = g * (left.thigh.mass * left.thigh.com[0] + left.shank.mass * left.shank.com[0]
                               + left.foot.mass * left.foot.com[0])
        above_right_hip = g * MODEL.trunk.mass * trunk_x + left_leg_moment
        # Joint torque acts on the child link: tau = sum over the parent side of m g (x_i - x_joint).
        expected = np.array([
            above_right_hip,
            above_right_hip + g * right.thigh.mass * right.thigh.com[0],
            above_right_hip + g * (right.thigh.mass * right.thigh.com[0] + right.shank.mass * right.shank.com[0]),
            -left_leg_moment,
            -g * (left.shank.mass * left.shank.com[0] + left.foot.mass * left.foot.com[0]),
            -g * left.foot.mass * left.foot.com[0],
        ])
        np.testing.assert_allclose(result.tau[0], expected, rtol=0, atol=1e-9)
        weight = MODEL.total_mass * g
        centre_of_mass_x = (above_right_hip + g * sum(link.mass * link.com[0] for link in (right.thigh, right.shank, right.foot))) / weight
        fx, fz, my = result.wrench[0, 0]
        assert fx == pytest.approx(0.0, abs=1e-9) and fz == pytest.approx(weight, rel=1e-12)
        assert -my / fz == pytest.approx(centre_of_mass_x, abs=1e-12)  # CoP = x_sole - My / Fz
        assert result.zmp_reaction[0] == pytest.approx(centre_of_mass_x, abs=1e-12)
        assert result.feasible[0]


def test_single_support_flags_pulling_sliding_and_tipping() -> None:
    q = np.tile([-0.3, 0.5, -0.2, -0.1, 0.4, -0.3, 0.0, 0.75, 0.0], (4, 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    qdd[0, 7] = -2.0 * GRAVITY  # hip falling faster than gravity: the ground would have to pull
    qdd[1, 6] = 8.0  # hard forward push: needs mu > 0.8
    qdd[2, 6:] = [0.0, 0.0, 0.0]
    q[2, 6] = 0.0
    qdd[2, 8] = 60.0  # violent trunk pitch: the CoP leaves the foot
    result = compute_dynamics_from_arrays(np.arange(4.0), q, qd, qdd, [[FLAT, SWING]] * 4, MODEL)
    assert "right Fz < 0" in result.reason[0]
    assert "right friction" in result.reason[1]
    assert "CoP" in result.reason[2]
    assert result.feasible[3] and result.reason[3] == ""
    assert list(result.feasible[:3]) == [False, False, False]


def test_constrained_split_meets_its_constraints_and_is_optimal() -> None:
    time, q, qd, qdd, phase = random_motion(110, seed=9)
    ds = np.all(phase != SWING, axis=1)
    mu = 0.6
    result = compute_dynamics_from_arrays(time, q, qd, qdd, phase, MODEL, split="constrained", friction_coefficient=mu)
    plain = compute_dynamics_from_arrays(time, q, qd, qdd, phase, MODEL, split="pseudoinverse")
    good = result.feasible & ds
    assert good.sum() > 20
    for side in range(2):
        fx, fz, my = result.wrench[good, side].T
        contact = phase[good, side] != SWING
        assert np.all(fz[contact] >= -1e-7)
        assert np.all(np.abs(fx[contact]) <= mu * fz[contact] + 1e-7)
        flat = phase[good, side] == FLAT
        leg = MODEL.legs[side]
        cop = -my[flat] / fz[flat]
        assert np.all(cop <= leg.toe_length + 1e-9) and np.all(cop >= -leg.heel_length - 1e-9)
    # Never more torque than an independent solver finds, and never more than the pseudoinverse when it is physical.
    both = good & plain.feasible
    assert np.all(np.sum(result.tau[both] ** 2, axis=1) <= np.sum(plain.tau[both] ** 2, axis=1) * (1 + 1e-9) + 1e-9)
    for k in np.flatnonzero(good)[:8]:
        assert np.sum(result.tau[k] ** 2) <= _scipy_least_torque(q[k], qd[k], qdd[k], phase[k], mu) * (1 + 1e-6) + 1e-6


def _scipy_least_torque(q, qd, qdd, pair, mu) -> float:
    """Reference: SLSQP over the full wrench pair with the same constraints."""
    generalized = rigid_body.inverse_dynamics(MODEL, q, qd, qdd)[0]
    kinematics = rigid_body.contact_kinematics(MODEL, q, qd)
    columns, constraints = [], []
    for side, phase in enumerate(pair):
        if phase == SWING:
            continue
        point = {FLAT: 0, HEEL: 1, TOE: 2}[phase]
        rows = [kinematics.jacobian[0, side, point, 0], kinematics.jacobian[0, side, point, 1]]
        if phase == FLAT:
            rows.append(kinematics.pitch_jacobian[0, side])
        start = sum(len(c) for c in columns)
        columns.append(rows)
        leg = MODEL.legs[side]
        constraints += [
            lambda f, s=start: f[s + 1],
            lambda f, s=start: mu * f[s + 1] - f[s],
            lambda f, s=start: mu * f[s + 1] + f[s],
        ]
        if phase == FLAT:
            constraints += [lambda f, s=start, side=leg: side.toe_length * f[s + 1] + f[s + 2],
                            lambda f, s=start, side=leg: side.heel_length * f[s + 1] - f[s + 2]]
    jacobian = np.array([row for rows in columns for row in rows])
    weight = MODEL.total_mass * GRAVITY  # unknowns scaled to body weights for SLSQP
    equality = {"type": "eq", "fun": lambda u: jacobian[:, 6:].T @ u - generalized[6:] / weight}
    inequality = [{"type": "ineq", "fun": c} for c in constraints]
    cost = lambda u: np.sum((generalized[:6] / weight - jacobian[:, :6].T @ u) ** 2)  # noqa: E731
    start = np.linalg.lstsq(jacobian[:, 6:].T, generalized[6:] / weight, rcond=None)[0]
    best = minimize(cost, start, constraints=[equality, *inequality], method="SLSQP", options={"ftol": 1e-15, "maxiter": 1000})
    assert best.success, best.message
    best.fun *= weight**2
    return best.fun


def test_constrained_split_reports_a_case_with_no_physical_split() -> None:
    q = np.array([[-0.35, 0.5, -0.15, -0.05, 0.5, -0.45, 0.0, 0.74, 0.0]])
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    qdd[0, 6] = 2.0 * GRAVITY  # forward acceleration of 2 g needs mu >= 2
    result = compute_dynamics_from_arrays([0.0], q, qd, qdd, [[FLAT, FLAT]], MODEL, split="constrained")
    assert not result.feasible[0]
    assert "no split" in result.reason[0]
    np.testing.assert_allclose(result.zmp_reaction, result.zmp_kinematic, atol=1e-6)


def _unpadded_contact_matrix(kinematics, k: int, pair: tuple[FootPhase, FootPhase]) -> np.ndarray:
    """Eq. 14's A = [S^T J_c^T] of sample k, written out per contact (9 x (6 + unknowns))."""
    point = {FLAT: 0, HEEL: 1, TOE: 2}
    rows = []
    for side, phase in enumerate(pair):
        if phase == SWING:
            continue
        rows += [kinematics.jacobian[k, side, point[phase], 0], kinematics.jacobian[k, side, point[phase], 1]]
        if phase == FLAT:
            rows.append(kinematics.pitch_jacobian[k, side])
    columns = np.array(rows).reshape(-1, 9).T
    return np.hstack([np.vstack([np.eye(6), np.zeros((3, 6))]), columns])


def test_pseudoinverse_split_is_the_minimum_norm_solution_for_every_phase_pair() -> None:
    """Against numpy's least-squares minimum-norm solution of the unpadded Eq. 14 system,
    including the pairs that cannot realise every motion (flight, a single edge)."""
    pairs = SOLVABLE_PAIRS + [(SWING, SWING), (HEEL, SWING), (SWING, TOE)]
    time, q, qd, qdd, _ = random_motion(2 * len(pairs), seed=10)
    phase = np.array(pairs * 2, dtype=np.int8)
    result = compute_dynamics_from_arrays(time, q, qd, qdd, phase, MODEL)
    kinematics = rigid_body.contact_kinematics(MODEL, q, qd)
    forces = rigid_body.inverse_dynamics(MODEL, q, qd, qdd)
    sole = kinematics.position[:, :, 0]
    for k, pair in enumerate(phase):
        pair = tuple(FootPhase(int(value)) for value in pair)
        reference = np.linalg.lstsq(_unpadded_contact_matrix(kinematics, k, pair), forces[k], rcond=None)[0]
        components = [result.tau[k]]
        for side, foot in enumerate(pair):
            if foot == FLAT:
                components.append(result.wrench[k, side])
            elif foot != SWING:  # an edge force: (Fx, Fz) at its point, My its moment about the sole
                fx, fz, my = result.wrench[k, side]
                lever = kinematics.position[k, side, 1 if foot == HEEL else 2] - sole[k, side]
                assert my == pytest.approx(lever[1] * fx - lever[0] * fz, abs=1e-9)
                components.append([fx, fz])
            else:
                assert np.all(result.wrench[k, side] == 0.0)
        np.testing.assert_allclose(np.concatenate(components), reference, rtol=1e-9, atol=1e-9, err_msg=str(pair))
        solvable = pair in SOLVABLE_PAIRS
        assert ("underactuated" in result.reason[k]) == (not solvable), pair


def test_coincident_edges_fall_back_to_the_pseudoinverse() -> None:
    """Both legs alike on their heels: four force unknowns, but the two heel points coincide,
    A A^T is singular and the Cholesky path must hand the sample to the pseudoinverse."""
    q = np.array([[-0.3, 0.5, -0.2, -0.3, 0.5, -0.2, 0.0, 0.75, 0.05]])
    qd, qdd = np.zeros_like(q), np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, -0.2, 1.0]])
    result = compute_dynamics_from_arrays([0.0], q, qd, qdd, [[HEEL, HEEL]], MODEL)
    kinematics = rigid_body.contact_kinematics(MODEL, q, qd)
    matrix = _unpadded_contact_matrix(kinematics, 0, (HEEL, HEEL))
    assert np.linalg.matrix_rank(matrix) < 9
    reference = np.linalg.lstsq(matrix, rigid_body.inverse_dynamics(MODEL, q, qd, qdd)[0], rcond=None)[0]
    solution = np.concatenate([result.tau[0], result.wrench[0, 0, :2], result.wrench[0, 1, :2]])
    np.testing.assert_allclose(solution, reference, rtol=1e-9, atol=1e-9)
    assert "underactuated" in result.reason[0]
    # The constrained split meets the same dependent base rows (its particular solution).
    constrained = compute_dynamics_from_arrays([0.0], q, qd, qdd, [[HEEL, HEEL]], MODEL, split="constrained")
    assert np.all(np.isfinite(constrained.tau)) and "underactuated" in constrained.reason[0]


def test_support_interval_spans_the_contacts() -> None:
    """Hand-placed foot points: a sole spans heel to toe, an edge is its point, swing is out."""
    position = np.zeros((5, 2, 3, 2))
    position[:, 0, :, 0] = [0.0, -0.1, 0.2]  # right sole, heel, toe x (m)
    position[:, 1, :, 0] = [0.5, 0.4, 0.7]  # left
    kinematics = rigid_body.ContactKinematics(position, None, None, None, None)
    phase = np.array([[FLAT, SWING], [FLAT, FLAT], [TOE, HEEL], [SWING, TOE], [SWING, SWING]])
    expected = [[-0.1, 0.2], [-0.1, 0.7], [0.2, 0.4], [0.7, 0.7], [np.nan, np.nan]]
    np.testing.assert_array_equal(support_interval(phase, kinematics), expected)


def test_mirrored_phases_mirror_the_result() -> None:
    time, q, qd, qdd, phase = random_motion(22, seed=11)
    swap = [3, 4, 5, 0, 1, 2, 6, 7, 8]
    for split in SPLITS:
        direct = compute_dynamics_from_arrays(time, q, qd, qdd, phase, MODEL, split=split)
        mirrored = compute_dynamics_from_arrays(time, q[:, swap], qd[:, swap], qdd[:, swap], phase[:, ::-1], MODEL, split=split)
        np.testing.assert_allclose(mirrored.tau, direct.tau[:, swap[:6]], rtol=0, atol=1e-8)
        np.testing.assert_allclose(mirrored.wrench, direct.wrench[:, ::-1], rtol=0, atol=1e-8)
        np.testing.assert_allclose(mirrored.zmp_reaction, direct.zmp_reaction, rtol=0, atol=1e-10)
        assert list(mirrored.feasible) == list(direct.feasible)


@pytest.mark.parametrize("split", SPLITS)
def test_signed_joint_work_over_the_periodic_cycle_vanishes(cycle, split) -> None:
    result = compute_dynamics(cycle, split=split)
    power = np.sum(result.tau * cycle.qd[:, :6], axis=1)
    step = cycle.time[1] - cycle.time[0]
    assert abs(power.sum() * step) <= 1e-4 * np.abs(power).sum() * step


def test_signed_joint_work_vanishes_for_a_periodic_motion_on_a_fixed_foot() -> None:
    """Right sole fixed at the origin, joints periodic: the base follows from the contact."""
    period, count = 1.0, 400
    t = np.arange(count) * period / count
    omega = 2 * np.pi / period
    mean = np.array([-0.3, 0.5, -0.2, -0.2, 0.6, -0.1])
    amplitude = np.array([0.1, 0.15, 0.05, 0.3, 0.3, 0.2])
    joints = mean + amplitude * np.sin(omega * t[:, None] + np.arange(6))
    joints_d = amplitude * omega * np.cos(omega * t[:, None] + np.arange(6))
    joints_dd = -amplitude * omega**2 * np.sin(omega * t[:, None] + np.arange(6))
    q = np.zeros((count, 9))
    q[:, :6] = joints
    q[:, 8] = -joints[:, :3].sum(axis=1)  # right foot flat
    sole = rigid_body.contact_kinematics(MODEL, q, np.zeros_like(q)).position[:, 0, 0]
    q[:, 6:8] -= sole
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    qd[:, :6], qdd[:, :6] = joints_d, joints_dd
    # Contact rows (sole x, z, pitch) = 0 determine base rates and accelerations.
    for _ in range(2):
        kinematics = rigid_body.contact_kinematics(MODEL, q, qd)
        jacobian = np.concatenate([kinematics.jacobian[:, 0, 0], kinematics.pitch_jacobian[:, 0][:, None]], axis=1)
        base, joint = jacobian[:, :, 6:], jacobian[:, :, :6]
        qd[:, 6:] = -np.linalg.solve(base, np.einsum("nij,nj->ni", joint, qd[:, :6])[..., None])[..., 0]
    drift = np.concatenate([kinematics.jdot_qd[:, 0, 0], np.zeros((count, 1))], axis=1)
    qdd[:, 6:] = -np.linalg.solve(base, (np.einsum("nij,nj->ni", joint, qdd[:, :6]) + drift)[..., None])[..., 0]
    phase = np.tile(np.array([FLAT, SWING], dtype=np.int8), (count, 1))
    result = compute_dynamics_from_arrays(t, q, qd, qdd, phase, MODEL)
    power = np.sum(result.tau * qd[:, :6], axis=1)
    assert abs(power.mean()) <= 1e-9 * np.abs(power).mean()


def test_kane_gives_the_same_result_and_inputs_are_checked(cycle) -> None:
    lagrange = compute_dynamics(cycle)
    kane = compute_dynamics(cycle, method="kane")
    np.testing.assert_allclose(kane.tau, lagrange.tau, rtol=0, atol=1e-9 * np.abs(lagrange.tau).max())
    with pytest.raises(ValueError):
        compute_dynamics(cycle, split="gaussian")
    with pytest.raises(ValueError):
        compute_dynamics_from_arrays(cycle.time, cycle.q, cycle.qd, cycle.qdd, cycle.phase[:-1], MODEL)
    for bad in (-1, len(FootPhase)):  # -1 would index the tables from their end
        phase = cycle.phase.copy()
        phase[3, 1] = bad
        with pytest.raises(ValueError, match="FootPhase values"):
            compute_dynamics_from_arrays(cycle.time, cycle.q, cycle.qd, cycle.qdd, phase, MODEL)


def test_small_solve_matches_lapack_and_pivots():
    """The constrained split's k x k (k <= 3) solve against numpy's LAPACK solve and det."""
    from heeltoe_dynamics.small_linear_algebra import solve_small as _solve_small

    rng = np.random.default_rng(5)
    cases = [rng.normal(size=(k, k)) for k in (1, 2, 3) for _ in range(20)]
    cases.append(np.array([[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]]))  # zero first pivot
    for matrix in cases:
        size = matrix.shape[0]
        padded, rhs = np.zeros((3, 3)), np.zeros(3)
        padded[:size, :size] = matrix
        rhs[:size] = rng.normal(size=size)
        solution = np.zeros(3)
        kept = padded.copy(), rhs.copy()
        determinant = _solve_small(padded, rhs, size, solution, np.empty((3, 3)), np.empty(3))
        np.testing.assert_array_equal(padded, kept[0])  # the scratch is separate: inputs kept
        np.testing.assert_array_equal(rhs, kept[1])
        assert determinant == pytest.approx(np.linalg.det(matrix), rel=1e-12)
        np.testing.assert_allclose(solution[:size], np.linalg.solve(matrix, rhs[:size]), rtol=1e-10, atol=1e-12)
    assert _solve_small(np.zeros((3, 3)), np.ones(3), 2, np.zeros(3), np.empty((3, 3)), np.empty(3)) == 0.0
