"""Ground reactions and joint torques from Eq. 13, M qdd + C + G = S^T tau + sum J_c^T F_c.

Table 4 in 2D: a flat sole transmits (Fx, Fz, My) through the 3x9 Jacobian of its sole
point and foot pitch; a heel or toe edge transmits (Fx, Fz) through the 2x9 Jacobian of
that point.  Every phase pair (and its mirror) is handled alike: each sample carries three
force slots per foot, and the slots its phases do not use have zero Jacobian rows, so all
samples are solved together (the constrained split groups them by phase pair).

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

import functools
import itertools
from dataclasses import dataclass

import numba
import numpy as np

from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import SIDES, RobotModel

from .parameters import CONTACT_POINTS
from .rigid_body import ContactKinematics

SPLITS: tuple[str, ...] = ("pseudoinverse", "constrained")
"""Ways to split the ground reaction between the feet in double support."""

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


@functools.lru_cache(maxsize=16)
def _inequality_table(model: RobotModel, friction: float) -> np.ndarray:
    """(2, 4, 5, 3) per side and FootPhase, unit rows G with G (Fx, Fz, My) <= 0 for a
    physical contact force; rows a phase does not have are zero."""
    table = np.zeros((2, 4, _INEQUALITIES_PER_SIDE, 3))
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
    split: str = "pseudoinverse",
    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
) -> ContactSolution:
    """Joint torques and ground wrenches from Q = M qdd + C + G (N, 9) and the phases (N, 2).

    ``kinematics`` is ``rigid_body.contact_kinematics`` at the same samples.  Samples whose
    contacts cannot produce Q (e.g. flight) or whose forces break a contact condition are
    flagged; with split="constrained", a sample with no physical split keeps the
    least-torque split of the equalities alone and is flagged.
    """
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if friction_coefficient <= 0.0:
        raise ValueError(f"friction coefficient must be positive, got {friction_coefficient}")
    phase = np.asarray(phase, dtype=np.intp)
    if phase.size and (phase.min() < 0 or phase.max() >= len(FootPhase)):
        raise ValueError(f"foot phases must be FootPhase values 0-{len(FootPhase) - 1}, got {np.unique(phase)}")
    count = phase.shape[0]
    jacobian = _contact_jacobian(phase, kinematics)
    inequalities = _inequality_table(model, float(friction_coefficient))[np.arange(2), phase]  # (N, 2, 5, 3)
    if split == "pseudoinverse":
        tau, force = _minimum_norm(jacobian, generalized_forces, _SLOTS_USED[phase].reshape(count, 6))
        unsplittable = np.zeros(count, dtype=bool)
    else:
        tau, force, unsplittable = _least_torque_by_phase(phase, jacobian, generalized_forces, inequalities)
    scale = np.maximum(np.max(np.abs(generalized_forces[:, 6:]), axis=1), 1.0) * _RELATIVE_TOLERANCE
    residual = generalized_forces - _generalized(tau, jacobian, force)
    unrealisable = np.max(np.abs(residual), axis=1) > scale * 1e3
    side_force = force.reshape(count, 2, 3)
    violated = np.einsum("nsrc,nsc->nsr", inequalities, side_force).reshape(count, -1) > scale[:, None]
    problems = (
        violated @ (1 << np.arange(len(_INEQUALITY_NAMES)))
        | unrealisable.astype(np.int64) << _UNREALISABLE_BIT
        | unsplittable.astype(np.int64) << _UNSPLITTABLE_BIT
    )
    codes, sample_code = np.unique(problems, return_inverse=True)
    reason = np.array([_describe(int(code)) for code in codes], dtype=str)[sample_code.reshape(-1)]
    return ContactSolution(
        tau=tau, wrench=_wrench_about_sole(phase, kinematics, side_force), feasible=problems == 0, reason=reason
    )


def _describe(problems: int) -> str:
    """The reason text of a bit set of contact problems ("" for none)."""
    texts = []
    if problems >> _UNREALISABLE_BIT & 1:
        texts.append("the contacts cannot produce the motion (underactuated)")
    elif problems >> _UNSPLITTABLE_BIT & 1:
        texts.append("no split with Fz >= 0, |Fx| <= mu Fz and CoP under the feet")
    texts += sorted({name for bit, name in enumerate(_INEQUALITY_NAMES) if problems >> bit & 1})
    return "; ".join(texts)


def _generalized(tau: np.ndarray, jacobian: np.ndarray, force: np.ndarray) -> np.ndarray:
    """S^T tau + J_c^T F: (n, 9)."""
    result = np.einsum("nci,nc->ni", jacobian, force)
    result[:, :6] += tau
    return result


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
    where the r rows are clearly independent (``_independent_rows_solution``), the
    pseudoinverse elsewhere (c < r, or rows dependent to rounding, e.g. two edges at one point)."""
    count, rows, columns = matrix.shape
    solution = np.zeros((count, columns))
    solved = np.zeros(count, dtype=bool)
    if columns >= rows:
        _independent_rows_solution(np.ascontiguousarray(matrix), np.ascontiguousarray(rhs), solution, solved)
    rest = np.flatnonzero(~solved)
    if rest.size:
        solution[rest] = np.einsum("ncr,nr->nc", np.linalg.pinv(matrix[rest]), rhs[rest])
    return solution


@numba.njit(cache=True)
def _independent_rows_solution(matrix: np.ndarray, rhs: np.ndarray, solution: np.ndarray, solved: np.ndarray) -> None:
    """Per sample k: y = (M M^T)^-1 rhs by Cholesky and solution[k] = M^T y, solved[k] set;
    skipped (solved[k] left False) when a pivot is not clearly positive, i.e. the rows of M
    are dependent to rounding."""
    count, rows, columns = matrix.shape
    gram = np.empty((rows, rows))
    y = np.empty(rows)
    for k in range(count):
        m = matrix[k]
        scale = 0.0
        for i in range(rows):
            for j in range(i + 1):
                total = 0.0
                for c in range(columns):
                    total += m[i, c] * m[j, c]
                gram[i, j] = total
            scale = max(scale, gram[i, i])
        definite = True
        for j in range(rows):  # in place: gram's lower triangle becomes L, M M^T = L L^T
            pivot = gram[j, j]
            for q in range(j):
                pivot -= gram[j, q] * gram[j, q]
            if pivot <= 1e-12 * scale:
                definite = False
                break
            pivot = np.sqrt(pivot)
            gram[j, j] = pivot
            for i in range(j + 1, rows):
                total = gram[i, j]
                for q in range(j):
                    total -= gram[i, q] * gram[j, q]
                gram[i, j] = total / pivot
        if not definite:
            continue
        for i in range(rows):  # L z = rhs
            total = rhs[k, i]
            for q in range(i):
                total -= gram[i, q] * y[q]
            y[i] = total / gram[i, i]
        for i in range(rows - 1, -1, -1):  # L^T y = z
            total = y[i]
            for q in range(i + 1, rows):
                total -= gram[q, i] * y[q]
            y[i] = total / gram[i, i]
        for c in range(columns):
            total = 0.0
            for i in range(rows):
                total += m[i, c] * y[i]
            solution[k, c] = total
        solved[k] = True


def _least_torque_by_phase(
    phase: np.ndarray, jacobian: np.ndarray, forces: np.ndarray, inequalities: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``_least_torque`` for each phase pair on its used force slots; padded (N, 6) forces."""
    count = phase.shape[0]
    tau, force = np.zeros((count, 6)), np.zeros((count, 6))
    unsplittable = np.zeros(count, dtype=bool)
    pair_code = phase[:, 0] * 4 + phase[:, 1]
    for code in np.unique(pair_code):
        samples = np.flatnonzero(pair_code == code)
        first = samples[0]
        slots = np.flatnonzero(_SLOTS_USED[phase[first]].reshape(-1))
        block = np.zeros((2 * _INEQUALITIES_PER_SIDE, 6))  # both sides' rows, block-diagonal
        for side in range(2):
            block[side * _INEQUALITIES_PER_SIDE : (side + 1) * _INEQUALITIES_PER_SIDE, 3 * side : 3 * side + 3] = (
                inequalities[first, side]
            )
        rows = block[:, slots]
        rows = rows[np.any(rows != 0.0, axis=1)]
        group_jacobian = jacobian[samples][:, slots]
        tau[samples], group_force, unsplittable[samples] = _least_torque(group_jacobian, forces[samples], rows)
        force[samples[:, None], slots] = group_force
    return tau, force, unsplittable


def _least_torque(
    jacobian: np.ndarray, forces: np.ndarray, inequalities: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """min sum(tau^2) over the forces meeting the base rows and G F <= 0; exact active-set search.

    Returns tau, F and a mask of samples with no feasible split (those keep the
    unconstrained least-torque split).
    """
    count, contacts, _ = jacobian.shape
    if contacts == 0:
        return forces[:, :6].copy(), np.zeros((count, 0)), np.zeros(count, dtype=bool)
    base = np.swapaxes(jacobian[:, :, 6:], 1, 2)  # (n, 3, nc): base rows of J_c^T
    joints = np.swapaxes(jacobian[:, :, :6], 1, 2)  # (n, 6, nc)
    particular = _minimum_norm_solution(base, forces[:, 6:])
    free = max(contacts - 3, 0)
    if free == 0:
        force = particular
        return forces[:, :6] - np.einsum("nij,nj->ni", joints, force), force, np.zeros(count, dtype=bool)
    # Q of base^T = Q R: its first 3 columns hold the range of base^T, the others its
    # orthogonal complement, i.e. (a basis of) the null space of base.
    null_space = np.linalg.qr(np.swapaxes(base, 1, 2), mode="complete")[0][:, :, 3:]  # (n, nc, d)
    offset = forces[:, :6] - np.einsum("nij,nj->ni", joints, particular)
    gain = joints @ null_space  # tau = offset - gain z
    hessian = np.swapaxes(gain, 1, 2) @ gain
    hessian += np.eye(free) * (1e-12 * np.trace(hessian, axis1=1, axis2=2)[:, None, None] + 1e-12)
    linear = np.einsum("nji,nj->ni", gain, offset)
    constraint = inequalities @ null_space  # (n, m, d): G N z <= -G F_p
    bound = -particular @ inequalities.T
    tolerance = np.maximum(np.max(np.abs(forces[:, 6:]), axis=1), 1.0) * _RELATIVE_TOLERANCE
    inverse_hessian = np.linalg.inv(hessian)
    unconstrained = np.einsum("nij,nj->ni", inverse_hessian, linear)
    best_z = unconstrained.copy()
    best_cost = np.full(count, np.inf)
    active_sets, sizes = _active_sets(inequalities.shape[0], free)
    # numba's stubs type a jitted kernel's __call__ without its arguments
    _active_set_search(*(np.ascontiguousarray(array) for array in (  # type: ignore[call-arg]
        unconstrained, inverse_hessian, constraint, bound, offset, gain, tolerance)), active_sets, sizes,
        best_z, best_cost)
    force = particular + np.einsum("nij,nj->ni", null_space, best_z)
    tau = offset - np.einsum("nij,nj->ni", gain, best_z)
    return tau, force, ~np.isfinite(best_cost)


@functools.cache
def _active_sets(rows: int, largest: int) -> tuple[np.ndarray, np.ndarray]:
    """Every set of at most ``largest`` of ``rows`` constraints, smallest first: (J, largest)
    row indices (the first sizes[j] of row j used) and (J,) sizes."""
    sets = [active for size in range(largest + 1) for active in itertools.combinations(range(rows), size)]
    table = np.full((len(sets), max(largest, 1)), -1, dtype=np.int64)
    for index, active in enumerate(sets):
        table[index, : len(active)] = active
    return table, np.array([len(active) for active in sets], dtype=np.int64)


@numba.njit(cache=True)
def _active_set_search(
    unconstrained: np.ndarray, inverse_hessian: np.ndarray, constraint: np.ndarray, bound: np.ndarray,
    offset: np.ndarray, gain: np.ndarray, tolerance: np.ndarray, active_sets: np.ndarray, sizes: np.ndarray,
    best_z: np.ndarray, best_cost: np.ndarray,
) -> None:
    """Per sample n, the equality-constrained optimum of each active set in turn (z minimising
    |offset - gain z|^2 with constraint rows A at their bound): the cheapest feasible one goes
    to best_z[n], best_cost[n] (left at inf if none is feasible), and the search stops at the
    first that also has multipliers >= 0, the KKT point and so the optimum of the convex QP."""
    count, rows, free = constraint.shape
    z = np.empty(free)
    projected = np.empty((free, free))
    schur = np.empty((free, free))
    gap = np.empty(free)
    multiplier = np.empty(free)
    for n in range(count):
        for j in range(active_sets.shape[0]):
            size = sizes[j]
            z[:] = unconstrained[n]
            optimal = True
            if size > 0:
                for r in range(size):
                    row = active_sets[j, r]
                    for a in range(free):
                        total = 0.0
                        for b in range(free):
                            total += constraint[n, row, b] * inverse_hessian[n, b, a]
                        projected[r, a] = total
                    total = -bound[n, row]
                    for a in range(free):
                        total += constraint[n, row, a] * z[a]
                    gap[r] = total
                for r in range(size):
                    for c in range(size):
                        total = 0.0
                        for a in range(free):
                            total += projected[r, a] * constraint[n, active_sets[j, c], a]
                        schur[r, c] = total
                diagonal = 1.0
                for r in range(size):
                    diagonal *= schur[r, r]
                determinant = _solve_small(schur, gap, size, multiplier)
                if not (diagonal > 0.0 and abs(determinant) > 1e-10 * abs(diagonal)):
                    continue  # the active rows are dependent: no candidate
                for a in range(free):
                    for r in range(size):
                        z[a] -= projected[r, a] * multiplier[r]
                for r in range(size):
                    if multiplier[r] < -tolerance[n]:
                        optimal = False
            feasible = True
            for row in range(rows):
                total = -bound[n, row]
                for a in range(free):
                    total += constraint[n, row, a] * z[a]
                if total > tolerance[n]:
                    feasible = False
                    break
            if not feasible:
                continue
            cost = 0.0
            for i in range(offset.shape[1]):
                residual = offset[n, i]
                for a in range(free):
                    residual -= gain[n, i, a] * z[a]
                cost += residual * residual
            if cost < best_cost[n]:
                best_cost[n] = cost
                best_z[n] = z
            if optimal:
                break


@numba.njit(cache=True)
def _solve_small(matrix: np.ndarray, rhs: np.ndarray, size: int, solution: np.ndarray) -> float:
    """solution[:size] = matrix[:size, :size]^-1 rhs[:size] by LU with partial pivoting (as
    LAPACK's gesv); returns the determinant (0 and solution untouched if exactly singular)."""
    lu = matrix[:size, :size].copy()
    b = rhs[:size].copy()
    determinant = 1.0
    for c in range(size):
        pivot = c
        for r in range(c + 1, size):
            if abs(lu[r, c]) > abs(lu[pivot, c]):
                pivot = r
        if lu[pivot, c] == 0.0:
            return 0.0
        if pivot != c:
            for k in range(size):
                lu[c, k], lu[pivot, k] = lu[pivot, k], lu[c, k]
            b[c], b[pivot] = b[pivot], b[c]
            determinant = -determinant
        determinant *= lu[c, c]
        for r in range(c + 1, size):
            factor = lu[r, c] / lu[c, c]
            for k in range(c, size):
                lu[r, k] -= factor * lu[c, k]
            b[r] -= factor * b[c]
    for r in range(size - 1, -1, -1):
        total = b[r]
        for k in range(r + 1, size):
            total -= lu[r, k] * solution[k]
        solution[r] = total / lu[r, r]
    return determinant


def _wrench_about_sole(phase: np.ndarray, kinematics: ContactKinematics, side_force: np.ndarray) -> np.ndarray:
    """(N, 2, 3) per side (Fx, Fz, My) about the sole point from the (N, 2, 3) forces at the
    contact points: My gains the moment of (Fx, Fz) about the sole point (zero for a sole)."""
    count = phase.shape[0]
    samples, sides = np.arange(count)[:, None], np.arange(2)[None, :]
    lever = kinematics.position[samples, sides, _POINT[phase]] - kinematics.position[:, :, _SOLE]
    wrench = side_force.copy()
    wrench[..., 2] += lever[..., 1] * side_force[..., 0] - lever[..., 0] * side_force[..., 1]
    return wrench
