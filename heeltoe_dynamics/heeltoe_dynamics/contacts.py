"""Ground reactions and joint torques from Eq. 13, M qdd + C + G = S^T tau + sum J_c^T F_c.

Table 4 in 2D: a flat sole transmits (Fx, Fz, My) through the 3x9 Jacobian of its sole
point and foot pitch; a heel or toe edge transmits (Fx, Fz) through the 2x9 Jacobian of
that point.  Every phase pair (and its mirror) is handled alike: each sample carries three
force slots per foot, and the slots its phases do not use have zero Jacobian rows, so all
samples are solved together (the constrained split sample by sample in one compiled pass).

The last three rows of Eq. 13 (hip x, hip z, trunk pitch) contain only the contact forces;
the first six then give the torques.  Single support on a sole is square and solved
exactly.  Double support has 1-3 free force components, split either by Eq. 14's
minimum-norm solution ("pseudoinverse") or by the least joint torque sum(tau^2) subject
to Fz >= 0, |Fx| <= mu Fz and each sole's centre of pressure under its foot
("constrained"), solved exactly by enumerating the active sets of the tiny QP.

Sign of the CoP: a force (Fx, Fz) at ground point x_p is, about the sole point x_s, the
moment My = -(x_p - x_s) Fz (My about +y, REP 103), so the CoP is x_s - My / Fz and must
satisfy -L_ab <= -My / Fz <= L_af.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import SIDES, RobotModel
from heeltoe_ros.choices import Choice, parse_choice

from .model_cache import per_model
from .parameters import CONTACT_POINTS
from .rigid_body import ContactKinematics
from .small_linear_algebra import (
    active_set_search,
    active_set_table,
    active_set_workspace,
    batched_minimum_norm_rows_solution,
    minimum_norm_rows_solution,
    orthogonal_complement,
    solve_small,
)


class Split(Choice):
    """How the ground reaction is split between the feet in double support (the strings of
    the ``double_support_split`` parameters and message fields)."""

    PSEUDOINVERSE = "pseudoinverse"
    """Eq. 14's minimum-norm solution, the paper's: NOT physically consistent (forces may pull)."""
    CONSTRAINED = "constrained"
    """Least joint torque with Fz >= 0, Coulomb friction and the CoP under each flat foot."""


SPLITS: tuple[Split, ...] = tuple(Split)
"""Every split, in its order of definition."""

DEFAULT_FRICTION_COEFFICIENT = 0.6

_SOLE, _HEEL, _TOE = (CONTACT_POINTS.index(name) for name in ("sole", "heel", "toe"))
_RELATIVE_TOLERANCE = 1e-9
"""Constraint and residual tolerance, relative to the largest base force of the sample."""

# Every sample carries 3 force slots per side, (Fx, Fz, My): a sole fills all three, an edge
# (Fx, Fz) at its point and leaves My zero, a swing foot none.  Tables indexed by FootPhase:
_POINT = np.array([_SOLE, _SOLE, _HEEL, _TOE])
"""Foot point each phase's force acts at (a swing foot's entry is unused)."""
_SLOTS_USED = np.array([[0, 0, 0], [1, 1, 1], [1, 1, 0], [1, 1, 0]], dtype=bool)
"""Which of (Fx, Fz, My) each phase transmits."""
assert [FootPhase(value).name for value in range(4)] == ["SWING", "FLAT", "HEEL", "TOE"]
_INEQUALITIES_PER_SIDE = 5
"""Fz >= 0, two friction rows and, for a sole, the CoP under the toe and heel edges."""


@dataclass(frozen=True)
class ContactSolution:
    """Per sample: tau (N, 6) joint torques (N m); wrench (N, 2, 3) per side (Fx, Fz, My)
    about the sole point, world axes (N, N m), zeros in swing; feasible (N,) and reason (N,)
    ("" when feasible) naming each violated contact condition."""

    tau: np.ndarray
    wrench: np.ndarray
    feasible: np.ndarray
    reason: np.ndarray


@per_model
def _inequality_table(model: RobotModel, friction: float) -> np.ndarray:
    """(2, 4, 5, 3) per side and FootPhase, unit rows G with G (Fx, Fz, My) <= 0 for a
    physical contact force; rows a phase does not have are zero."""
    table: np.ndarray = np.zeros((2, 4, _INEQUALITIES_PER_SIDE, 3))
    for side, leg in enumerate(model.legs):
        for phase in (FootPhase.FLAT, FootPhase.HEEL, FootPhase.TOE):
            table[side, phase, :3] = [[0.0, -1.0, 0.0], [1.0, -friction, 0.0], [-1.0, -friction, 0.0]]
        table[side, FootPhase.FLAT, 3:] = [[0.0, -leg.toe_length, -1.0], [0.0, -leg.heel_length, 1.0]]
    norms = np.linalg.norm(table, axis=3, keepdims=True)
    table = np.divide(table, norms, out=np.zeros_like(table), where=norms > 0.0)
    table.flags.writeable = False  # shared by every call through the cache
    return table


_INEQUALITY_NAMES = tuple(
    f"{side} {condition}"
    for side in SIDES
    for condition in ("Fz < 0", "friction", "friction", "CoP ahead of toe", "CoP behind heel")
)
"""Names of the rows of ``_inequality_table`` for both sides, in (side, row) order."""
_UNREALISABLE_BIT, _UNSPLITTABLE_BIT = len(_INEQUALITY_NAMES), len(_INEQUALITY_NAMES) + 1


def _contact_jacobian(phase: np.ndarray, kinematics: ContactKinematics) -> np.ndarray:
    """(N, 6, 9): per side the x and z rows of the contact point's Jacobian and, for a sole,
    the foot pitch row; rows of slots the phase does not use are zero."""
    count = phase.shape[0]
    samples, sides = np.arange(count)[:, None], np.arange(2)[None, :]
    rows = np.empty((count, 2, 3, 9))
    rows[:, :, :2] = kinematics.jacobian[samples, sides, _POINT[phase]]
    rows[:, :, 2] = kinematics.pitch_jacobian
    rows *= _SLOTS_USED[phase][..., None]
    return rows.reshape(count, 6, 9)


def solve_contacts(
    model: RobotModel,
    phase: np.ndarray,
    generalized_forces: np.ndarray,
    kinematics: ContactKinematics,
    split: Split = Split.PSEUDOINVERSE,
    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
) -> ContactSolution:
    """Joint torques and ground wrenches from Q = M qdd + C + G (N, 9) and the phases (N, 2).

    ``kinematics`` is ``rigid_body.contact_kinematics`` at the same samples.  Samples whose
    contacts cannot produce Q (e.g. flight) or whose forces break a contact condition are
    flagged; with split="constrained", a sample with no physical split keeps the
    least-torque split of the equalities alone and is flagged.
    """
    split = parse_choice(Split, split, "split")
    if friction_coefficient <= 0.0:
        raise ValueError(f"friction coefficient must be positive, got {friction_coefficient}")
    phase = np.asarray(phase, dtype=np.intp)
    if phase.size and (phase.min() < 0 or phase.max() >= len(FootPhase)):
        raise ValueError(f"foot phases must be FootPhase values 0-{len(FootPhase) - 1}, got {np.unique(phase)}")
    count = phase.shape[0]
    table = _inequality_table(model, float(friction_coefficient))
    phase = np.ascontiguousarray(phase, dtype=np.int64)
    position, jacobian, pitch_jacobian = (np.ascontiguousarray(array, dtype=float) for array in (
        kinematics.position, kinematics.jacobian, kinematics.pitch_jacobian))
    forces = np.ascontiguousarray(generalized_forces, dtype=float)
    wrench = np.empty((count, 2, 3))
    problems = np.empty(count, dtype=np.int64)
    if split == Split.PSEUDOINVERSE:
        tau, force = _minimum_norm(_contact_jacobian(phase, kinematics), forces, _SLOTS_USED[phase].reshape(count, 6))
        _check_contacts_kernel(phase, position, jacobian, pitch_jacobian, forces, tau, np.ascontiguousarray(force),
                               table, _POINT, _SOLE, _SLOTS_USED, _RELATIVE_TOLERANCE, _UNREALISABLE_BIT, wrench,
                               problems)
    else:
        tau = np.empty((count, 6))
        _least_torque_kernel(phase, position, jacobian, pitch_jacobian, forces, table, _POINT, _SOLE, _SLOTS_USED,
                             _ACTIVE_SETS, _ACTIVE_SET_SIZES, _RELATIVE_TOLERANCE, _UNREALISABLE_BIT,
                             _UNSPLITTABLE_BIT, tau, wrench, problems)
    if not problems.any():  # the usual case: no reason to build
        reason = np.full(count, "", dtype="<U1")
    else:
        codes, sample_code = np.unique(problems, return_inverse=True)
        reason = np.array([_describe(int(code)) for code in codes], dtype=str)[sample_code.reshape(-1)]
    return ContactSolution(tau=tau, wrench=wrench, feasible=problems == 0, reason=reason)


@numba.njit(cache=True)
def _base_force_scale(forces: np.ndarray) -> float:
    """max(|Q_base|, 1) of one sample's generalised forces (9,): what its tolerances are relative to."""
    largest = 1.0
    for i in range(6, 9):
        largest = max(largest, abs(forces[i]))
    return largest


@numba.njit(cache=True)
def _check_contacts_kernel(
    phase: np.ndarray, position: np.ndarray, jacobian: np.ndarray, pitch_jacobian: np.ndarray, forces: np.ndarray,
    tau: np.ndarray, force: np.ndarray, table: np.ndarray, point: np.ndarray, sole: int, slots_used: np.ndarray,
    relative_tolerance: float, unrealisable_bit: int, wrench: np.ndarray, problems: np.ndarray,
) -> None:
    """``_check_sample`` of every sample n of the split tau (N, 6), padded forces (N, 6)."""
    residual = np.empty(9)
    for n in range(phase.shape[0]):
        problems[n] = _check_sample(phase[n], position[n], jacobian[n], pitch_jacobian[n], forces[n], tau[n],
                                    force[n], table, point, sole, slots_used, relative_tolerance, unrealisable_bit,
                                    wrench[n], residual)


@numba.njit(cache=True)
def _check_sample(
    phase: np.ndarray, position: np.ndarray, jacobian: np.ndarray, pitch_jacobian: np.ndarray, forces: np.ndarray,
    tau: np.ndarray, force: np.ndarray, table: np.ndarray, point: np.ndarray, sole: int, slots_used: np.ndarray,
    relative_tolerance: float, unrealisable_bit: int, wrench: np.ndarray, residual: np.ndarray,
) -> int:
    """One sample's bit set of broken contact conditions (bit 5 side + row of ``table``, G F >
    tolerance) and of a residual Q - S^T tau - J_c^T F above 1e3 tolerances (the contacts
    cannot produce the motion); fills its wrench (2, 3): the padded (6,) forces at their
    contact points as (Fx, Fz, My) about each sole point (My gains the edge force's moment
    about it; zero for a sole).  ``residual`` (9,) is scratch."""
    rows_per_side = table.shape[2]
    scale = _base_force_scale(forces) * relative_tolerance
    for i in range(9):
        residual[i] = forces[i] - (tau[i] if i < 6 else 0.0)
    bits = 0
    for side in range(2):
        foot = phase[side]
        contact = point[foot]
        fx, fz, my = force[3 * side], force[3 * side + 1], force[3 * side + 2]
        for component in range(3):
            if not slots_used[foot, component]:
                continue
            value = force[3 * side + component]
            for i in range(9):
                row = jacobian[side, contact, component, i] if component < 2 else pitch_jacobian[side, i]
                residual[i] -= row * value
        for r in range(rows_per_side):
            g = table[side, foot, r]
            if g[0] * fx + g[1] * fz + g[2] * my > scale:
                bits |= 1 << (side * rows_per_side + r)
        lever_x = position[side, contact, 0] - position[side, sole, 0]
        lever_z = position[side, contact, 1] - position[side, sole, 1]
        wrench[side, 0] = fx
        wrench[side, 1] = fz
        wrench[side, 2] = my + lever_z * fx - lever_x * fz
    largest = 0.0
    for i in range(9):
        largest = max(largest, abs(residual[i]))
    if largest > scale * 1e3:
        bits |= 1 << unrealisable_bit
    return bits


def _describe(problems: int) -> str:
    """The reason text of a bit set of contact problems ("" for none)."""
    texts = []
    if problems >> _UNREALISABLE_BIT & 1:
        texts.append("the contacts cannot produce the motion (underactuated)")
    elif problems >> _UNSPLITTABLE_BIT & 1:
        texts.append("no split with Fz >= 0, |Fx| <= mu Fz and CoP under the feet")
    texts += sorted({name for bit, name in enumerate(_INEQUALITY_NAMES) if problems >> bit & 1})
    return "; ".join(texts)


def _minimum_norm(jacobian: np.ndarray, forces: np.ndarray, used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 14 with k = 0: X = A^+ B, the minimum-norm [tau; F] (mixed N and N m, as printed).

    A = [S^T J_c^T] with the padded (N, 6, 9) Jacobian; its zero columns (the slots not
    ``used``, (N, 6)) get zero force in the minimum-norm solution, so padding does not change
    it.  A has full row rank whenever the contacts can produce any motion; flight and a
    single edge cannot, and take the pseudoinverse (``_minimum_norm_solution``).
    """
    count = jacobian.shape[0]
    matrix = np.concatenate([np.broadcast_to(np.eye(9, 6), (count, 9, 6)), np.swapaxes(jacobian, 1, 2)], axis=2)
    solution = _minimum_norm_solution(matrix, forces)
    return solution[:, :6], np.where(used, solution[:, 6:], 0.0)


def _minimum_norm_solution(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """pinv(matrix) rhs per sample, for (n, r, c) matrices: matrix^T (matrix matrix^T)^-1 rhs
    where the r rows are clearly independent (``batched_minimum_norm_rows_solution``), the
    pseudoinverse elsewhere (c < r, or rows dependent to rounding, e.g. two edges at one point)."""
    count, rows, columns = matrix.shape
    solution = np.zeros((count, columns))
    solved = np.zeros(count, dtype=bool)
    if columns >= rows:
        batched_minimum_norm_rows_solution(np.ascontiguousarray(matrix), np.ascontiguousarray(rhs), solution, solved)
    rest = np.flatnonzero(~solved)
    if rest.size:
        solution[rest] = np.einsum("ncr,nr->nc", np.linalg.pinv(matrix[rest]), rhs[rest])
    return solution


_ACTIVE_SETS, _ACTIVE_SET_SIZES = active_set_table(2 * _INEQUALITIES_PER_SIDE, 3)
"""Candidate active sets of the constrained split: at most 3 (the most free force
components, two soles) of the at most 10 inequality rows of a sample."""


@numba.njit(cache=True)
def _least_torque_kernel(
    phase: np.ndarray, position: np.ndarray, jacobian: np.ndarray, pitch_jacobian: np.ndarray, forces: np.ndarray,
    table: np.ndarray, point: np.ndarray, sole: int, slots_used: np.ndarray, active_sets: np.ndarray,
    sizes: np.ndarray, relative_tolerance: float, unrealisable_bit: int, unsplittable_bit: int,
    tau: np.ndarray, wrench: np.ndarray, problems: np.ndarray,
) -> None:
    """The constrained split of every sample n and its check, in one pass without allocating
    per sample: min sum(tau^2) over the forces meeting the base rows of Eq. 13 and G F <= 0
    into tau[n] (6,), and ``_check_sample``'s wrench[n] (2, 3) and problems[n], with the
    unsplittable bit where no split meets G F <= 0 (tau then the least-torque split of the
    equalities alone).

    On the force slots the phases use (nc of the 6, side-major): the base rows B F = Q_base
    (B the base columns of J_c^T, 3 x nc) have the minimum-norm particular solution F_p, and
    every solution is F_p + N z with N (nc x nc-3) a basis of B's null space; tau = offset -
    gain z with offset = Q_joints - J^T F_p and gain = J^T N.  The least sum(tau^2) with the
    unit inequality rows G F <= 0 (the nonzero rows of ``table`` for both sides) is found by
    ``active_set_search`` over z, starting from the previous sample's optimal active set when
    the phases are the same; fewer than 4 used slots leave no freedom (F = F_p).
    """
    count = phase.shape[0]
    most = 2 * table.shape[2]  # inequality rows of two soles
    rows = np.empty((6, 9))  # the used rows of J_c, one per force slot
    slots = np.empty(6, dtype=np.int64)
    base = np.empty((3, 6))
    gram, y = np.empty((3, 3)), np.empty(3)
    particular, offset, force = np.empty(6), np.empty(6), np.empty(6)
    columns, reflectors, null_space = np.empty((6, 3)), np.empty((3, 6)), np.empty((6, 3))
    gain, hessian, inverse_hessian = np.empty((6, 3)), np.empty((3, 3)), np.empty((3, 3))
    unit, column, linear, unconstrained, best_z = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    lu, rhs = np.empty((3, 3)), np.empty(3)
    inequality, constraint, bound = np.empty((most, 6)), np.empty((most, 3)), np.empty(most)
    workspace = active_set_workspace(3)
    residual = np.empty(9)
    optimum = -1  # the previous sample's optimal active set, tried first when the phases are the same
    for n in range(count):
        # Element loops, not slice assignments: numba guards those against overlap with a copy.
        for c in range(6):
            force[c] = 0.0
        unsplittable = False
        used = 0
        for side in range(2):
            for component in range(3):
                if slots_used[phase[n, side], component]:
                    for i in range(9):
                        rows[used, i] = (jacobian[n, side, point[phase[n, side]], component, i] if component < 2
                                         else pitch_jacobian[n, side, i])
                    slots[used] = 3 * side + component
                    used += 1
        if used == 0:
            for i in range(6):
                tau[n, i] = forces[n, i]
        else:
            for i in range(3):
                for c in range(used):
                    base[i, c] = rows[c, 6 + i]
            if used < 3 or not minimum_norm_rows_solution(base[:, :used], forces[n, 6:], gram, y, particular[:used]):
                particular[:used] = np.linalg.pinv(base[:, :used]) @ forces[n, 6:]  # rare: dependent rows
            for i in range(6):  # offset = Q_joints - J_joints^T F_p
                total = forces[n, i]
                for c in range(used):
                    total -= rows[c, i] * particular[c]
                offset[i] = total
            free = used - 3
            if free <= 0:
                for i in range(6):
                    tau[n, i] = offset[i]
                for c in range(used):
                    force[slots[c]] = particular[c]
            else:
                for c in range(used):
                    for i in range(3):
                        columns[c, i] = base[i, c]
                orthogonal_complement(columns[:used], reflectors[:, :used], null_space[:used, :free])
                for i in range(6):
                    for a in range(free):
                        total = 0.0
                        for c in range(used):
                            total += rows[c, i] * null_space[c, a]
                        gain[i, a] = total
                trace = 0.0
                for a in range(free):
                    for b in range(free):
                        total = 0.0
                        for i in range(6):
                            total += gain[i, a] * gain[i, b]
                        hessian[a, b] = total
                    trace += hessian[a, a]
                for a in range(free):
                    hessian[a, a] += 1e-12 * trace + 1e-12
                for a in range(free):
                    unit[:free] = 0.0
                    unit[a] = 1.0
                    solve_small(hessian, unit, free, column, lu, rhs)
                    for b in range(free):
                        inverse_hessian[b, a] = column[b]
                for a in range(free):
                    total = 0.0
                    for i in range(6):
                        total += gain[i, a] * offset[i]
                    linear[a] = total
                for a in range(free):
                    total = 0.0
                    for b in range(free):
                        total += inverse_hessian[a, b] * linear[b]
                    unconstrained[a] = total
                count_rows = 0
                for side in range(2):  # both sides' rows on the used slots, zero rows dropped
                    for r in range(table.shape[2]):
                        nonzero = False
                        for c in range(used):
                            value = table[side, phase[n, side], r, slots[c] % 3] if slots[c] // 3 == side else 0.0
                            inequality[count_rows, c] = value
                            nonzero = nonzero or value != 0.0
                        if nonzero:
                            count_rows += 1
                for r in range(count_rows):  # G N z <= -G F_p
                    for a in range(free):
                        total = 0.0
                        for c in range(used):
                            total += inequality[r, c] * null_space[c, a]
                        constraint[r, a] = total
                    total = 0.0
                    for c in range(used):
                        total -= inequality[r, c] * particular[c]
                    bound[r] = total
                tolerance = _base_force_scale(forces[n]) * relative_tolerance
                same_phases = n > 0 and phase[n, 0] == phase[n - 1, 0] and phase[n, 1] == phase[n - 1, 1]
                cost, optimum = active_set_search(unconstrained[:free], inverse_hessian[:free, :free],
                                                  constraint[:count_rows, :free], bound[:count_rows], offset,
                                                  gain[:, :free], tolerance, active_sets, sizes, best_z[:free],
                                                  optimum if same_phases else -1, workspace)
                unsplittable = not np.isfinite(cost)
                for i in range(6):
                    total = offset[i]
                    for a in range(free):
                        total -= gain[i, a] * best_z[a]
                    tau[n, i] = total
                for c in range(used):
                    total = particular[c]
                    for a in range(free):
                        total += null_space[c, a] * best_z[a]
                    force[slots[c]] = total
        bits = _check_sample(phase[n], position[n], jacobian[n], pitch_jacobian[n], forces[n], tau[n], force, table,
                             point, sole, slots_used, relative_tolerance, unrealisable_bit, wrench[n], residual)
        problems[n] = bits | (1 << unsplittable_bit) if unsplittable else bits
