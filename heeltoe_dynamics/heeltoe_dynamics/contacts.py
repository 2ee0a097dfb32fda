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
from typing import NamedTuple

import numba
import numpy as np

from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import SIDES, RobotModel
from heeltoe_ros.choices import Choice, parse_choice

from .model_cache import per_model
from .parameters import CONTACT_POINTS
from .rigid_body import ContactKinematics
from .small_linear_algebra import (
    ActiveSetWorkspace,
    active_set_search,
    active_set_table,
    active_set_workspace,
    batched_minimum_norm_rows_solution,
    lane_inverse,
    lane_minimum_norm_rows_solution,
    lane_orthogonal_complement,
    lane_products,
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
    ("" when feasible) naming each violated contact condition, from problems (N,), the bit set
    of those conditions (``problem_reasons``)."""

    tau: np.ndarray
    wrench: np.ndarray
    feasible: np.ndarray
    reason: np.ndarray
    problems: np.ndarray


def solution_with_mirrored_step(first: ContactSolution) -> ContactSolution:
    """The solution of a whole cycle of 2n samples from that of its first n, ``first``, when
    sample k + n is sample k with the legs swapped (a robot whose legs are alike, one step
    later: ``dynamics.compute_dynamics``' ``mirror_steps``): the torques' joints, the wrenches'
    sides and the sides named in the problems swap places."""
    tau, wrench, feasible, problems, any_problem = _mirrored_solution(first.tau, first.wrench, first.feasible,
                                                                       first.problems)
    reason = problem_reasons(problems, any_problem)
    return ContactSolution(tau=tau, wrench=wrench, feasible=feasible, reason=reason, problems=problems)


@numba.njit(cache=True)
def _mirrored_solution(tau: np.ndarray, wrench: np.ndarray, feasible: np.ndarray, problems: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """``solution_with_mirrored_step``'s arrays (2n samples from the n given) and whether any
    sample has a problem.  A problem bit set holds ``_INEQUALITIES_PER_SIDE`` bits per side
    (right's lowest), then the two whole-sample bits, which stay."""
    count = tau.shape[0]
    per_side = _INEQUALITIES_PER_SIDE
    side_bits = (1 << per_side) - 1
    whole_tau, whole_wrench = np.empty((2 * count, 6)), np.empty((2 * count, 2, 3))
    whole_feasible, whole_problems = np.empty(2 * count, dtype=np.bool_), np.empty(2 * count, dtype=np.int64)
    any_problem = False
    for sample in range(count):
        later = sample + count
        for joint in range(6):
            whole_tau[sample, joint] = tau[sample, joint]
            whole_tau[later, joint] = tau[sample, (joint + 3) % 6]
        for side in range(2):
            for axis in range(3):
                whole_wrench[sample, side, axis] = wrench[sample, side, axis]
                whole_wrench[later, side, axis] = wrench[sample, 1 - side, axis]
        whole_feasible[sample] = whole_feasible[later] = feasible[sample]
        bits = problems[sample]
        whole_problems[sample] = bits
        whole_problems[later] = (bits & ~(side_bits | side_bits << per_side)) | (bits & side_bits) << per_side \
            | (bits >> per_side & side_bits)
        any_problem = any_problem or bits != 0
    return whole_tau, whole_wrench, whole_feasible, whole_problems, any_problem


def problem_reasons(problems: np.ndarray, any_problem: bool) -> np.ndarray:
    """(N,) str: each sample's bit set of contact problems as text, "" for none; ``any_problem``
    whether any bit is set (the kernels that fill ``problems`` report it)."""
    if not any_problem:  # the usual case: no reason to build
        return np.zeros(problems.shape[0], dtype="<U1")
    codes, sample_code = np.unique(problems, return_inverse=True)
    reason: np.ndarray = np.array([_describe(int(code)) for code in codes], dtype=str)[sample_code.reshape(-1)]
    return reason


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
    phase = np.ascontiguousarray(phase, dtype=np.int64)
    if not _phases_valid(phase, len(FootPhase)):
        raise ValueError(f"foot phases must be FootPhase values 0-{len(FootPhase) - 1}, got {np.unique(phase)}")
    count = phase.shape[0]
    table = _inequality_table(model, float(friction_coefficient))
    position = np.ascontiguousarray(kinematics.position, dtype=float)
    jacobian = np.ascontiguousarray(kinematics.jacobian, dtype=float)
    pitch_jacobian = np.ascontiguousarray(kinematics.pitch_jacobian, dtype=float)
    forces = np.ascontiguousarray(generalized_forces, dtype=float)
    wrench, problems, feasible = np.empty((count, 2, 3)), np.empty(count, dtype=np.int64), np.empty(count, dtype=bool)
    if split == Split.PSEUDOINVERSE:
        tau, force = (np.ascontiguousarray(array) for array in _minimum_norm(
            _contact_jacobian(phase, kinematics), forces, _SLOTS_USED[phase].reshape(count, 6)))
        any_problem = _check_contacts_kernel(phase, position, jacobian, pitch_jacobian, forces, tau, force, table,
                                             wrench, problems, feasible)
    else:
        tau = np.empty((count, 6))
        any_problem = _least_torque_kernel(phase, position, jacobian, pitch_jacobian, forces, table, tau, wrench,
                                           problems, feasible)
    return ContactSolution(tau=tau, wrench=wrench, feasible=feasible, reason=problem_reasons(problems, any_problem),
                           problems=problems)


@numba.njit(cache=True)
def _phases_valid(phase: np.ndarray, phases: int) -> bool:
    """Whether every entry of ``phase`` (N, 2) is a FootPhase value, 0 to ``phases`` - 1."""
    for n in range(phase.shape[0]):
        for side in range(phase.shape[1]):
            if not 0 <= phase[n, side] < phases:
                return False
    return True


@numba.njit(cache=True)
def _feasibility(problems: np.ndarray, feasible: np.ndarray) -> bool:
    """feasible[n] = no bit of problems[n] (N,) set; returns whether any sample has a problem."""
    any_problem = False
    for n in range(problems.shape[0]):
        feasible[n] = problems[n] == 0
        any_problem = any_problem or problems[n] != 0
    return any_problem


@numba.njit(cache=True)
def _base_force_scale(forces: np.ndarray) -> float:
    """max(|Q_base|, 1) of one sample's generalised forces (9,): what its tolerances are relative to."""
    largest = 1.0
    for i in range(6, 9):
        largest = max(largest, abs(forces[i]))
    return largest


@numba.njit(cache=True)
def _phase_pair_groups(phase: np.ndarray, phases: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples grouped by phase pair (code phase[n, 0] * phases + phase[n, 1]), each group
    in sample order: (order (N,), starts (phases^2 + 1,)), group g being order[starts[g]:starts[g + 1]]."""
    count = phase.shape[0]
    starts = np.zeros(phases * phases + 1, dtype=np.int64)
    for n in range(count):
        starts[phase[n, 0] * phases + phase[n, 1] + 1] += 1
    for code in range(phases * phases):
        starts[code + 1] += starts[code]
    filled = starts[:-1].copy()
    order = np.empty(count, dtype=np.int64)
    for n in range(count):
        code = phase[n, 0] * phases + phase[n, 1]
        order[filled[code]] = n
        filled[code] += 1
    return order, starts


@numba.njit(cache=True)
def _gather_rows(samples: np.ndarray, pair: np.ndarray, point: np.ndarray, slots_used: np.ndarray,
                 jacobian: np.ndarray, pitch_jacobian: np.ndarray, slots: np.ndarray, rows: np.ndarray) -> int:
    """The force slots the phase ``pair`` (2,) uses (side-major, 3 * side + component) into
    slots[:used], and for each of them the Jacobian row (9,) of every sample k of ``samples``
    into rows[slot, :, k]: the contact point's x or z row, or the foot pitch row for My.
    Returns ``used``."""
    used = 0
    for side in range(2):
        for component in range(3):
            if slots_used[pair[side], component]:
                slots[used] = 3 * side + component
                used += 1
    for c in range(used):
        side, component = slots[c] // 3, slots[c] % 3
        contact = point[pair[side]]
        for k in range(samples.shape[0]):
            for i in range(9):
                rows[c, i, k] = (jacobian[samples[k], side, contact, component, i] if component < 2
                                 else pitch_jacobian[samples[k], side, i])
    return used


@numba.njit(cache=True, error_model="numpy")
def _check_group(
    samples: np.ndarray, pair: np.ndarray, slots: np.ndarray, used: int, rows: np.ndarray, position: np.ndarray,
    forces: np.ndarray, tau: np.ndarray, force: np.ndarray, tolerance: np.ndarray, table: np.ndarray,
    point: np.ndarray, sole: int, unrealisable_bit: int, wrench: np.ndarray, problems: np.ndarray,
) -> None:
    """The check of the samples k of one phase ``pair`` (2,) with the ``used`` ``slots`` and
    their Jacobian ``rows`` (``_gather_rows``): problems[n] = the bit set of broken contact
    conditions (bit 5 side + row of ``table``, G F > tolerance) and of a residual Q - S^T tau
    - J_c^T F above 1e3 tolerances (the contacts cannot produce the motion), tolerance[k]
    (m, relative to the sample's base force) for sample n = samples[k]; fills wrench[n] (2, 3):
    the padded (6,) forces at their contact points as (Fx, Fz, My) about each sole point (My
    gains the edge force's moment about it; zero for a sole).  A zero row of ``table`` (a
    condition the phase does not have) is skipped: G F is then 0 (or NaN), never above the
    positive tolerance.  One pass per sample: its residual is never stored."""
    rows_per_side = table.shape[2]
    for k in range(samples.shape[0]):
        n = samples[k]
        largest = 0.0
        for i in range(9):
            residual = forces[n, i] - (tau[n, i] if i < 6 else 0.0)
            for c in range(used):
                residual -= rows[c, i, k] * force[n, slots[c]]
            largest = max(largest, abs(residual))
        broken = 0
        for side in range(2):
            foot = pair[side]
            contact = point[foot]
            fx, fz, my = force[n, 3 * side], force[n, 3 * side + 1], force[n, 3 * side + 2]
            for r in range(rows_per_side):
                g = table[side, foot, r]
                if g[0] == 0.0 and g[1] == 0.0 and g[2] == 0.0:
                    continue
                if g[0] * fx + g[1] * fz + g[2] * my > tolerance[k]:
                    broken |= 1 << (side * rows_per_side + r)
            lever_x = position[n, side, contact, 0] - position[n, side, sole, 0]
            lever_z = position[n, side, contact, 1] - position[n, side, sole, 1]
            wrench[n, side, 0] = fx
            wrench[n, side, 1] = fz
            wrench[n, side, 2] = my + lever_z * fx - lever_x * fz
        if largest > tolerance[k] * 1e3:
            broken |= 1 << unrealisable_bit
        problems[n] = broken


@numba.njit(cache=True)
def _group_tolerance(samples: np.ndarray, forces: np.ndarray, relative_tolerance: float,
                     tolerance: np.ndarray) -> None:
    """tolerance[k] = the constraint and residual tolerance of sample samples[k]: its base force
    scale times ``relative_tolerance``."""
    for k in range(samples.shape[0]):
        tolerance[k] = _base_force_scale(forces[samples[k]]) * relative_tolerance


@numba.njit(cache=True)
def _check_contacts_kernel(
    phase: np.ndarray, position: np.ndarray, jacobian: np.ndarray, pitch_jacobian: np.ndarray, forces: np.ndarray,
    tau: np.ndarray, force: np.ndarray, table: np.ndarray, wrench: np.ndarray, problems: np.ndarray,
    feasible: np.ndarray,
) -> bool:
    """``_check_group`` of every sample n of the split tau (N, 6), padded forces (N, 6), and
    ``_feasibility``'s feasible (N,) and its answer (whether any sample has a problem).  The
    module's tables and tolerances are compiled in as constants."""
    point, sole, slots_used = _POINT, _SOLE, _SLOTS_USED
    relative_tolerance, unrealisable_bit = _RELATIVE_TOLERANCE, _UNREALISABLE_BIT
    count = phase.shape[0]
    order, starts = _phase_pair_groups(phase, slots_used.shape[0])
    slots, rows, tolerance = np.empty(6, dtype=np.int64), np.empty((6, 9, count)), np.empty(count)
    for group in range(starts.shape[0] - 1):
        samples = order[starts[group]:starts[group + 1]]
        if samples.shape[0] == 0:
            continue
        pair = phase[samples[0]]
        used = _gather_rows(samples, pair, point, slots_used, jacobian, pitch_jacobian, slots, rows)
        _group_tolerance(samples, forces, relative_tolerance, tolerance)
        _check_group(samples, pair, slots, used, rows, position, forces, tau, force, tolerance, table, point, sole,
                     unrealisable_bit, wrench, problems)
    return _feasibility(problems, feasible)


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


_LANES = 64
"""Samples the constrained split solves together (see ``_least_torque_kernel``)."""
_ACTIVE_SETS, _ACTIVE_SET_SIZES = active_set_table(2 * _INEQUALITIES_PER_SIDE, 3)
"""Candidate active sets of the constrained split: at most 3 (the most free force
components, two soles) of the at most 10 inequality rows of a sample."""


@numba.njit(cache=True)
def _least_torque_kernel(
    phase: np.ndarray, position: np.ndarray, jacobian: np.ndarray, pitch_jacobian: np.ndarray, forces: np.ndarray,
    table: np.ndarray, tau: np.ndarray, wrench: np.ndarray, problems: np.ndarray, feasible: np.ndarray,
) -> bool:
    """The constrained split of every sample n and its check: min sum(tau^2) over the forces
    meeting the base rows of Eq. 13 and G F <= 0 into tau[n] (6,), and ``_check_group``'s
    wrench[n] (2, 3) and problems[n], with the unsplittable bit where no split meets G F <= 0
    (tau then the least-torque split of the equalities alone); ``_feasibility``'s feasible
    (N,) and its answer (whether any sample has a problem).  The module's tables and
    tolerances are compiled in as constants.

    The samples are solved in groups of one phase pair, in chunks of up to ``_LANES``
    consecutive samples of a group (``_least_torque_group``), each step over all samples of
    the chunk at once: every sample's arithmetic is independent of the others', so the
    processor overlaps them (and vectorises the steps that do not branch) instead of waiting
    on one sample's chain of tiny dependent operations, and a chunk's scratch stays in the
    processor's cache; the numbers are those of solving each sample alone, operation for
    operation.
    """
    point, sole, slots_used, active_sets, sizes = _POINT, _SOLE, _SLOTS_USED, _ACTIVE_SETS, _ACTIVE_SET_SIZES
    relative_tolerance, unrealisable_bit, unsplittable_bit = _RELATIVE_TOLERANCE, _UNREALISABLE_BIT, _UNSPLITTABLE_BIT
    count = phase.shape[0]
    order, starts = _phase_pair_groups(phase, slots_used.shape[0])
    force = np.zeros((count, 6))
    unsplittable = np.zeros(count, dtype=np.bool_)
    lanes = max(1, min(count, _LANES))
    workspace = _group_workspace(lanes)
    slots, rows = np.empty(6, dtype=np.int64), np.empty((6, 9, lanes))
    for group in range(starts.shape[0] - 1):
        optimum, previous = -1, -2  # the last sample solved in this group and its optimal active set
        for start in range(starts[group], starts[group + 1], lanes):
            samples = order[start:min(start + lanes, starts[group + 1])]
            pair = phase[samples[0]]
            used = _gather_rows(samples, pair, point, slots_used, jacobian, pitch_jacobian, slots, rows)
            _group_tolerance(samples, forces, relative_tolerance, workspace.tolerance)
            optimum = _least_torque_group(samples, previous, optimum, pair, slots, used, rows, forces, table,
                                          active_sets, sizes, tau, force, unsplittable, workspace)
            _check_group(samples, pair, slots, used, rows, position, forces, tau, force, workspace.tolerance, table,
                         point, sole, unrealisable_bit, wrench, problems)
            previous = samples[-1]
    for n in range(count):
        if unsplittable[n]:
            problems[n] |= 1 << unsplittable_bit
    return _feasibility(problems, feasible)


class _GroupWorkspace(NamedTuple):
    """Scratch of ``_least_torque_group`` for up to ``lanes`` samples, the sample (lane) last,
    made once per kernel call.  Per lane: the base rows B (3, 6), their right-hand side (3,)
    and minimum-norm solution F_p (6,) with its success flag, the offset (6, 1), the null
    space work (6, 3), reflectors (3, 6) and basis N (6, 3), the gain (6, 3), Hessian (3, 3)
    and the columns of its inverse (3, 3), the linear term (3, 1) and free optimum (3, 1) with
    whether it meets every row and its cost, the inequality rows in z (10, 3), their bounds
    (10,), the tolerance, the optimum z (3,); and, the same for every sample of a phase pair,
    the inequality rows on the slots G^T (6, 10); one sample's base rows (3, 6) and
    ``active_set_search`` scratch."""

    base: np.ndarray
    base_rhs: np.ndarray
    particular: np.ndarray
    solved: np.ndarray
    offset: np.ndarray
    work: np.ndarray
    reflectors: np.ndarray
    null_space: np.ndarray
    gain: np.ndarray
    hessian: np.ndarray
    inverse_columns: np.ndarray
    linear: np.ndarray
    unconstrained: np.ndarray
    free_feasible: np.ndarray
    free_cost: np.ndarray
    constraint: np.ndarray
    bound: np.ndarray
    tolerance: np.ndarray
    best_z: np.ndarray
    inequality: np.ndarray
    sample_base: np.ndarray
    search: ActiveSetWorkspace


@numba.njit(cache=True)
def _group_workspace(lanes: int) -> _GroupWorkspace:
    most = 2 * _INEQUALITIES_PER_SIDE
    return _GroupWorkspace(
        np.empty((3, 6, lanes)), np.empty((3, lanes)), np.empty((6, lanes)), np.empty(lanes, dtype=np.bool_),
        np.empty((6, 1, lanes)), np.empty((6, 3, lanes)), np.empty((3, 6, lanes)), np.empty((6, 3, lanes)),
        np.empty((6, 3, lanes)), np.empty((3, 3, lanes)), np.empty((3, 3, lanes)), np.empty((3, 1, lanes)),
        np.empty((3, 1, lanes)), np.empty(lanes, dtype=np.bool_), np.empty(lanes), np.empty((most, 3, lanes)),
        np.empty((most, lanes)), np.empty(lanes), np.empty((3, lanes)), np.empty((6, most)), np.empty((3, 6)),
        active_set_workspace(3))


@numba.njit(cache=True, error_model="numpy")
def _least_torque_group(
    samples: np.ndarray, previous: int, optimum: int, pair: np.ndarray, slots: np.ndarray, used: int,
    rows: np.ndarray, forces: np.ndarray, table: np.ndarray, active_sets: np.ndarray, sizes: np.ndarray,
    tau: np.ndarray, force: np.ndarray, unsplittable: np.ndarray, workspace: _GroupWorkspace,
) -> int:
    """The constrained split of the ``samples`` k (increasing) of one phase ``pair`` (2,),
    with the ``used`` force ``slots`` and their Jacobian ``rows`` (``_gather_rows``) and
    ``workspace.tolerance`` filled: tau[n] (6,), the padded forces force[n] (6,) and
    unsplittable[n] for each sample n = samples[k].  ``previous`` is the sample of the same
    phases solved just before (-2 for none) and ``optimum`` its optimal active set; returns
    the last sample's (-1 when the samples have no freedom or no set is optimal).

    On the force slots the phases use (nc of the 6, side-major): the base rows B F = Q_base
    (B the base columns of J_c^T, 3 x nc) have the minimum-norm particular solution F_p, and
    every solution is F_p + N z with N (nc x nc-3) a basis of B's null space; tau = offset -
    gain z with offset = Q_joints - J^T F_p and gain = J^T N.  The least sum(tau^2) with the
    unit inequality rows G F <= 0 (the nonzero rows of ``table`` for both sides) is found by
    ``active_set_search`` over z, starting from the previous sample's optimal active set when
    that sample has the same phases (``previous`` for the first sample k); fewer than 4 used slots leave no freedom (F = F_p).
    The free optimum, when it meets every row, is taken without calling the search (whose
    first candidate it then is, and its answer).
    """
    lanes = samples.shape[0]
    if used == 0:  # flight: no force, tau balances Q's joint rows
        for k in range(lanes):
            for i in range(6):
                tau[samples[k], i] = forces[samples[k], i]
        return -1
    base, rhs, particular, solved = workspace.base, workspace.base_rhs, workspace.particular, workspace.solved
    for i in range(3):
        for c in range(used):
            for k in range(lanes):
                base[i, c, k] = rows[c, 6 + i, k]
        for k in range(lanes):
            rhs[i, k] = forces[samples[k], 6 + i]
    if used >= 3:
        lane_minimum_norm_rows_solution(base, rhs, 3, used, lanes, particular, solved)
    for k in range(lanes):
        if used < 3 or not solved[k]:  # rare: dependent rows, or too few to determine F
            sample_base = workspace.sample_base
            for i in range(3):
                for c in range(used):
                    sample_base[i, c] = base[i, c, k]
            solution = np.linalg.pinv(sample_base[:, :used]) @ forces[samples[k], 6:]
            for c in range(used):  # element-wise: a slice assignment would compile its shape-error message
                particular[c, k] = solution[c]
    offset = workspace.offset  # Q_joints - J_joints^T F_p
    for i in range(6):
        for k in range(lanes):
            offset[i, 0, k] = forces[samples[k], i]
        for c in range(used):
            for k in range(lanes):
                offset[i, 0, k] -= rows[c, i, k] * particular[c, k]
    free = used - 3
    if free <= 0:
        for k in range(lanes):
            for i in range(6):
                tau[samples[k], i] = offset[i, 0, k]
            for c in range(used):
                force[samples[k], slots[c]] = particular[c, k]
        return -1
    work, null_space, gain, hessian = workspace.work, workspace.null_space, workspace.gain, workspace.hessian
    for c in range(used):
        for i in range(3):
            for k in range(lanes):
                work[c, i, k] = base[i, c, k]
    lane_orthogonal_complement(work, workspace.reflectors, null_space, used, 3, lanes)
    lane_products(rows, null_space, gain, 6, free, used, lanes)
    lane_products(gain, gain, hessian, free, free, 6, lanes)
    for k in range(lanes):
        trace = 0.0
        for a in range(free):
            trace += hessian[a, a, k]
        for a in range(free):
            hessian[a, a, k] += 1e-12 * trace + 1e-12
    inverse_columns, linear, unconstrained = workspace.inverse_columns, workspace.linear, workspace.unconstrained
    lane_inverse(hessian, free, lanes, inverse_columns)
    lane_products(gain, offset, linear, free, 1, 6, lanes)
    lane_products(inverse_columns, linear, unconstrained, free, 1, free, lanes)  # row a of H^-1 is its column a
    inequality, count_rows = workspace.inequality, 0
    for side in range(2):  # both sides' rows on the used slots, zero rows dropped: the same for every sample
        for r in range(table.shape[2]):
            nonzero = False
            for c in range(used):
                inequality[c, count_rows] = table[side, pair[side], r, slots[c] % 3] if slots[c] // 3 == side else 0.0
                nonzero = nonzero or inequality[c, count_rows] != 0.0
            if nonzero:
                count_rows += 1
    constraint, bound, tolerance = workspace.constraint, workspace.bound, workspace.tolerance
    for r in range(count_rows):  # G N z <= -G F_p, each sum from 0.0 in the order of the slots
        for a in range(free):
            for k in range(lanes):
                constraint[r, a, k] = 0.0
            for c in range(used):
                for k in range(lanes):
                    constraint[r, a, k] += inequality[c, r] * null_space[c, a, k]
        for k in range(lanes):
            bound[r, k] = 0.0
        for c in range(used):
            for k in range(lanes):
                bound[r, k] -= inequality[c, r] * particular[c, k]
    free_feasible, free_cost = workspace.free_feasible, workspace.free_cost  # of the free optimum
    for k in range(lanes):
        free_feasible[k] = True
        free_cost[k] = 0.0
    for r in range(count_rows):
        for k in range(lanes):
            total = -bound[r, k]
            for a in range(free):
                total += constraint[r, a, k] * unconstrained[a, 0, k]
            free_feasible[k] = free_feasible[k] and not total > tolerance[k]
    for i in range(6):
        for k in range(lanes):
            residual = offset[i, 0, k]
            for a in range(free):
                residual -= gain[i, a, k] * unconstrained[a, 0, k]
            free_cost[k] += residual * residual
    best_z = workspace.best_z
    # The previous sample's optimal active set, tried first when it has the same phases and is the sample before.
    for k in range(lanes):
        first = optimum if previous == samples[k] - 1 else -1
        previous = samples[k]
        cost = free_cost[k]
        if first <= 0 and free_feasible[k] and np.isfinite(cost):
            optimum = 0
            for a in range(free):
                best_z[a, k] = unconstrained[a, 0, k]
        else:
            cost, optimum = active_set_search(unconstrained[:free, 0, k], inverse_columns[:free, :free, k].T,
                                              constraint[:count_rows, :free, k], bound[:count_rows, k],
                                              offset[:, 0, k], gain[:, :free, k], tolerance[k], active_sets, sizes,
                                              best_z[:free, k], first, workspace.search)
        unsplittable[samples[k]] = not np.isfinite(cost)
    for k in range(lanes):
        for i in range(6):
            total = offset[i, 0, k]
            for a in range(free):
                total -= gain[i, a, k] * best_z[a, k]
            tau[samples[k], i] = total
        for c in range(used):
            total = particular[c, k]
            for a in range(free):
                total += null_space[c, a, k] * best_z[a, k]
            force[samples[k], slots[c]] = total
    return optimum
