"""Dense linear algebra on tiny matrices (at most 9 x 12), compiled by numba for use inside
per-sample kernels, where a LAPACK call's overhead would exceed the arithmetic.

Used by ``contacts``: the minimum-norm solution of the base rows of Eq. 13, a basis of
their null space, and the exact active-set search of the constrained split's small
convex QP.  The ``lane_`` functions work on many samples at once, each sample a lane: the
last axis of every array, with the sizes given (the arrays may be larger).  Each lane gets
exactly the operations, in the same order, that the one-sample computation would do, so
the numbers do not depend on how many lanes run together; but since the lanes are
independent, the processor overlaps them (and vectorises the steps without branches,
which is why the rare branches, e.g. a column needing no reflection, are selects).  Each
is compiled for its one signature (C-contiguous arrays, int64 sizes): numba would otherwise
compile another specialisation for every call with a literal size.
``active_set_search`` and ``solve_small`` work on one sample's arrays and allocate
nothing, their scratch made once by the caller: an allocation costs more than one of
these tiny solves.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numba
import numpy as np


@numba.njit("void(f8[:, :, ::1], f8[:, :, ::1], f8[:, :, ::1], i8, i8, i8, i8)", cache=True, error_model="numpy")
def lane_products(left: np.ndarray, right: np.ndarray, out: np.ndarray, rows: int, columns: int, terms: int,
                  count: int) -> None:
    """out[i, j, k] = sum over c < terms of left[c, i, k] * right[c, j, k], for i < rows,
    j < columns and the lanes k < count: left^T right of each lane, the terms added in
    order of c from 0.0 (as a scalar dot product)."""
    for i in range(rows):
        for j in range(columns):
            for k in range(count):
                out[i, j, k] = 0.0
            for c in range(terms):
                for k in range(count):
                    out[i, j, k] += left[c, i, k] * right[c, j, k]


@numba.njit("void(f8[:, :, ::1], f8[:, ::1], i8, i8, i8, f8[:, ::1], b1[::1])", cache=True, error_model="numpy")
def lane_minimum_norm_rows_solution(matrix: np.ndarray, rhs: np.ndarray, rows: int, columns: int, count: int,
                                    solution: np.ndarray, solved: np.ndarray) -> None:
    """solution[:columns, k] = M^T (M M^T)^-1 rhs[:rows, k], the minimum-norm solution of
    M x = rhs, for the (rows, columns) matrix M = matrix[:rows, :columns, k] of each lane
    k < count, rows <= columns, by Cholesky of M M^T.

    solved[k] is False (``solution[:, k]`` unspecified) where a pivot is not clearly positive,
    i.e. the rows of M are dependent to rounding; the caller then takes the pseudoinverse.
    """
    gram, y, scale = np.empty((rows, rows, count)), np.empty((rows, count)), np.zeros(count)
    for i in range(rows):
        for j in range(i + 1):
            for k in range(count):
                gram[i, j, k] = 0.0
            for c in range(columns):
                for k in range(count):
                    gram[i, j, k] += matrix[i, c, k] * matrix[j, c, k]
        for k in range(count):
            scale[k] = max(scale[k], gram[i, i, k])
    for k in range(count):
        solved[k] = True
    pivot = np.empty(count)
    for j in range(rows):  # in place: gram's lower triangle becomes L, M M^T = L L^T
        for k in range(count):
            pivot[k] = gram[j, j, k]
        for q in range(j):
            for k in range(count):
                pivot[k] -= gram[j, q, k] * gram[j, q, k]
        for k in range(count):  # a lane that fails goes on with a harmless pivot, its solution unused
            failed = pivot[k] <= 1e-12 * scale[k]
            solved[k] = solved[k] and not failed
            gram[j, j, k] = np.sqrt(1.0 if failed else pivot[k])
        for i in range(j + 1, rows):
            for q in range(j):
                for k in range(count):
                    gram[i, j, k] -= gram[i, q, k] * gram[j, q, k]
            for k in range(count):
                gram[i, j, k] = gram[i, j, k] / gram[j, j, k]
    for i in range(rows):  # L z = rhs
        for k in range(count):
            y[i, k] = rhs[i, k]
        for q in range(i):
            for k in range(count):
                y[i, k] -= gram[i, q, k] * y[q, k]
        for k in range(count):
            y[i, k] = y[i, k] / gram[i, i, k]
    for i in range(rows - 1, -1, -1):  # L^T y = z
        for q in range(i + 1, rows):
            for k in range(count):
                y[i, k] -= gram[q, i, k] * y[q, k]
        for k in range(count):
            y[i, k] = y[i, k] / gram[i, i, k]
    for c in range(columns):
        for k in range(count):
            solution[c, k] = 0.0
        for i in range(rows):
            for k in range(count):
                solution[c, k] += matrix[i, c, k] * y[i, k]


@numba.njit(cache=True)
def batched_minimum_norm_rows_solution(matrix: np.ndarray, rhs: np.ndarray, solution: np.ndarray,
                                       solved: np.ndarray) -> None:
    """``lane_minimum_norm_rows_solution`` of each sample k of (n, r, c) ``matrix`` and (n, r)
    ``rhs`` into solution[k], solved[k] set; solution[k] left as it is where the rows are dependent."""
    count, rows, columns = matrix.shape
    lanes = np.empty((columns, count))
    lane_minimum_norm_rows_solution(np.ascontiguousarray(matrix.transpose(1, 2, 0)), np.ascontiguousarray(rhs.T),
                                    rows, columns, count, lanes, solved)
    for k in range(count):
        if solved[k]:
            for c in range(columns):
                solution[k, c] = lanes[c, k]


@numba.njit(cache=True)
def minimum_norm_solution(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """pinv(matrix) rhs for one (r, c) matrix: by ``lane_minimum_norm_rows_solution`` where the
    rows are clearly independent, by the SVD pseudoinverse otherwise (c < r, or dependent rows)."""
    rows, columns = matrix.shape
    solution = np.zeros((columns, 1))
    solved = np.zeros(1, dtype=np.bool_)
    if columns >= rows:
        lane_minimum_norm_rows_solution(np.ascontiguousarray(matrix).reshape(rows, columns, 1),
                                        np.ascontiguousarray(rhs).reshape(rows, 1), rows, columns, 1, solution, solved)
    if solved[0]:
        return solution[:, 0].copy()
    pseudoinverse_solution: np.ndarray = np.linalg.pinv(matrix) @ rhs
    return pseudoinverse_solution


@numba.njit("void(f8[:, :, ::1], f8[:, :, ::1], f8[:, :, ::1], i8, i8, i8)", cache=True, error_model="numpy")
def lane_orthogonal_complement(work: np.ndarray, reflectors: np.ndarray, basis: np.ndarray, n: int, m: int,
                               count: int) -> None:
    """basis[:n, :n - m, k] = an orthonormal basis of the complement of the span of the m
    columns of work[:n, :m, k], m <= n, for each lane k < count: the last n - m columns of Q
    in the complete Householder QR ``work = Q R`` (as LAPACK's geqrf/orgqr; a column already
    zero below the diagonal is left unreflected).  ``work`` is overwritten (with R) and
    ``reflectors`` (>= m, >= n, >= count) is scratch."""
    norm, length, dot = np.empty(count), np.empty(count), np.empty(count)
    unreflected = np.empty(count, dtype=np.bool_)
    for j in range(m):
        for k in range(count):
            norm[k] = 0.0
        for i in range(j, n):
            for k in range(count):
                norm[k] += work[i, j, k] * work[i, j, k]
        for k in range(count):
            norm[k] = np.sqrt(norm[k])
            unreflected[k] = norm[k] == 0.0  # no reflection: H_j = I, its reflector zero
            beta = -norm[k] if work[j, j, k] >= 0.0 else norm[k]
            reflectors[j, j, k] = 0.0 if unreflected[k] else work[j, j, k] - beta
        for i in range(j + 1, n):
            for k in range(count):
                reflectors[j, i, k] = 0.0 if unreflected[k] else work[i, j, k]
        for k in range(count):
            length[k] = 0.0
        for i in range(j, n):
            for k in range(count):
                length[k] += reflectors[j, i, k] * reflectors[j, i, k]
        for k in range(count):  # the reflector's norm, taken once per lane
            length[k] = 1.0 if unreflected[k] else np.sqrt(length[k])
        for i in range(j, n):
            for k in range(count):
                reflectors[j, i, k] = reflectors[j, i, k] / length[k]
        for c in range(j, m):  # work = (I - 2 v v^T) work
            for k in range(count):
                dot[k] = 0.0
            for i in range(j, n):
                for k in range(count):
                    dot[k] += reflectors[j, i, k] * work[i, c, k]
            for i in range(j, n):
                for k in range(count):
                    reflected = work[i, c, k] - 2.0 * reflectors[j, i, k] * dot[k]
                    work[i, c, k] = work[i, c, k] if unreflected[k] else reflected
    for i in range(n):
        for c in range(n - m):
            for k in range(count):
                basis[i, c, k] = 1.0 if i == m + c else 0.0
    for j in range(m - 1, -1, -1):  # basis = H_0 H_1 ... H_{m-1} [e_m ... e_{n-1}]
        for c in range(n - m):
            for k in range(count):
                dot[k] = 0.0
            for i in range(j, n):
                for k in range(count):
                    dot[k] += reflectors[j, i, k] * basis[i, c, k]
            for i in range(j, n):
                for k in range(count):
                    basis[i, c, k] -= 2.0 * reflectors[j, i, k] * dot[k]


@numba.njit(cache=True)
def orthogonal_complement(work: np.ndarray, reflectors: np.ndarray, basis: np.ndarray) -> None:
    """``lane_orthogonal_complement`` of one (n, k) matrix ``work`` (C-contiguous, like
    ``reflectors`` (k, n) and ``basis`` (n, n - k)): basis = an orthonormal basis of the
    complement of the span of its columns; work is overwritten, reflectors is scratch."""
    n, k = work.shape
    lane_orthogonal_complement(work.reshape(n, k, 1), reflectors.reshape(k, n, 1), basis.reshape(n, n - k, 1), n, k,
                               1)


@numba.njit("void(f8[:, :, ::1], i8, i8, f8[:, :, ::1])", cache=True, error_model="numpy")
def lane_inverse(matrix: np.ndarray, size: int, count: int, inverse: np.ndarray) -> None:
    """inverse[a, :size, k] = column a of matrix[:size, :size, k]^-1, for each lane k < count:
    what ``solve_small`` gives for each unit vector, from one LU factorisation with partial
    pivoting per lane (the same operations, so the same numbers; the pivot choices and row
    swaps are selects, so every lane takes one path).  A lane whose matrix is exactly
    singular gets NaN columns (its other arithmetic, divisions by a zero pivot, is discarded)."""
    lu, b = np.empty((size, size, count)), np.empty((size, count))
    pivots, factors = np.empty((size, count), dtype=np.int64), np.empty((size, size, count))
    largest, singular = np.empty(count), np.zeros(count, dtype=np.bool_)
    for r in range(size):
        for c in range(size):
            for k in range(count):
                lu[r, c, k] = matrix[r, c, k]
    for c in range(size):
        for k in range(count):  # the first row of largest |entry| at or below the diagonal
            pivots[c, k] = c
            largest[k] = abs(lu[c, c, k])
        for r in range(c + 1, size):
            for k in range(count):
                larger = abs(lu[r, c, k]) > largest[k]
                pivots[c, k] = r if larger else pivots[c, k]
                largest[k] = abs(lu[r, c, k]) if larger else largest[k]
        for k in range(count):
            singular[k] = singular[k] or largest[k] == 0.0
        for r in range(c + 1, size):
            for q in range(size):
                for k in range(count):
                    swap = pivots[c, k] == r
                    upper, lower = lu[c, q, k], lu[r, q, k]
                    lu[c, q, k] = lower if swap else upper
                    lu[r, q, k] = upper if swap else lower
        for r in range(c + 1, size):
            for k in range(count):
                factors[r, c, k] = lu[r, c, k] / lu[c, c, k]
            for q in range(c, size):
                for k in range(count):
                    lu[r, q, k] -= factors[r, c, k] * lu[c, q, k]
    for a in range(size):
        for r in range(size):
            for k in range(count):
                b[r, k] = 1.0 if r == a else 0.0
        for c in range(size):
            for r in range(c + 1, size):
                for k in range(count):
                    swap = pivots[c, k] == r
                    upper, lower = b[c, k], b[r, k]
                    b[c, k] = lower if swap else upper
                    b[r, k] = upper if swap else lower
            for r in range(c + 1, size):
                for k in range(count):
                    b[r, k] -= factors[r, c, k] * b[c, k]
        for r in range(size - 1, -1, -1):
            for k in range(count):
                total = b[r, k]
                for q in range(r + 1, size):
                    total -= lu[r, q, k] * inverse[a, q, k]
                inverse[a, r, k] = np.nan if singular[k] else total / lu[r, r, k]


def active_set_table(rows: int, largest: int) -> tuple[np.ndarray, np.ndarray]:
    """Every set of at most ``largest`` of ``rows`` constraints, smallest first and each size in
    lexicographic order: (J, largest) row indices (the first sizes[j] of row j used) and (J,)
    sizes.  The sets of fewer rows are the subsequence of those whose indices are all below
    their count, in the same order."""
    sets = [active for size in range(largest + 1) for active in itertools.combinations(range(rows), size)]
    table = np.full((len(sets), max(largest, 1)), -1, dtype=np.int64)
    for index, active in enumerate(sets):
        table[index, : len(active)] = active
    return table, np.array([len(active) for active in sets], dtype=np.int64)


class ActiveSetWorkspace(NamedTuple):
    """Scratch of ``active_set_search`` for QPs of up to d free variables (``active_set_workspace``):
    a candidate z (d,), the active rows times the inverse Hessian (d, d), their Schur
    complement (d, d), the active rows' gaps and multipliers (d,), and ``solve_small``'s LU
    (d, d) and right-hand side (d,)."""

    z: np.ndarray
    projected: np.ndarray
    schur: np.ndarray
    gap: np.ndarray
    multiplier: np.ndarray
    lu: np.ndarray
    b: np.ndarray


@numba.njit(cache=True)
def active_set_workspace(largest: int) -> ActiveSetWorkspace:
    """An ``ActiveSetWorkspace`` for QPs of up to ``largest`` free variables: made once per
    kernel, not per sample."""
    return ActiveSetWorkspace(np.empty(largest), np.empty((largest, largest)), np.empty((largest, largest)),
                              np.empty(largest), np.empty(largest), np.empty((largest, largest)), np.empty(largest))


@numba.njit(cache=True)
def _active_set_candidate(
    active: np.ndarray, size: int, unconstrained: np.ndarray, inverse_hessian: np.ndarray, constraint: np.ndarray,
    bound: np.ndarray, offset: np.ndarray, gain: np.ndarray, tolerance: float, workspace: ActiveSetWorkspace,
) -> tuple[float, bool]:
    """The optimum z (into ``workspace.z``) of |offset - gain z|^2 with the constraint rows
    ``active[:size]`` at their bound: (its cost, whether its multipliers are all >=
    -tolerance), cost inf when the rows are dependent or z breaks a row of ``constraint``
    by more than ``tolerance``."""
    rows, free = constraint.shape
    z, projected, schur = workspace.z, workspace.projected, workspace.schur
    gap, multiplier = workspace.gap, workspace.multiplier
    for a in range(free):
        z[a] = unconstrained[a]
    optimal = True
    if size > 0:
        for r in range(size):
            row = active[r]
            for a in range(free):
                total = 0.0
                for b in range(free):
                    total += constraint[row, b] * inverse_hessian[b, a]
                projected[r, a] = total
            total = -bound[row]
            for a in range(free):
                total += constraint[row, a] * z[a]
            gap[r] = total
        for r in range(size):
            for c in range(size):
                total = 0.0
                for a in range(free):
                    total += projected[r, a] * constraint[active[c], a]
                schur[r, c] = total
        diagonal = 1.0
        for r in range(size):
            diagonal *= schur[r, r]
        determinant = solve_small(schur, gap, size, multiplier, workspace.lu, workspace.b)
        if not (diagonal > 0.0 and abs(determinant) > 1e-10 * abs(diagonal)):
            return np.inf, False  # the active rows are dependent: no candidate
        for a in range(free):
            for r in range(size):
                z[a] -= projected[r, a] * multiplier[r]
        for r in range(size):
            if multiplier[r] < -tolerance:
                optimal = False
    for row in range(rows):
        total = -bound[row]
        for a in range(free):
            total += constraint[row, a] * z[a]
        if total > tolerance:
            return np.inf, False
    cost = 0.0
    for i in range(offset.shape[0]):
        residual = offset[i]
        for a in range(free):
            residual -= gain[i, a] * z[a]
        cost += residual * residual
    return cost, optimal


@numba.njit(cache=True)
def _rows_within(active: np.ndarray, size: int, rows: int) -> bool:
    """Whether the first ``size`` indices of ``active`` are all below ``rows``."""
    largest = -1
    for r in range(size):
        largest = max(largest, active[r])
    return largest < rows


@numba.njit(cache=True)
def active_set_search(
    unconstrained: np.ndarray, inverse_hessian: np.ndarray, constraint: np.ndarray, bound: np.ndarray,
    offset: np.ndarray, gain: np.ndarray, tolerance: float, active_sets: np.ndarray, sizes: np.ndarray,
    best_z: np.ndarray, first: int, workspace: ActiveSetWorkspace,
) -> tuple[float, int]:
    """min |offset - gain z|^2 subject to constraint z <= bound, for one sample: z (d,), d <= 3.

    ``unconstrained`` is the free optimum and ``inverse_hessian`` (d, d) the inverse of the
    cost's Hessian (gain^T gain, regularised).  The set ``active_sets[first]`` (e.g. the
    previous sample's optimum; -1 for none) is tried first and taken if it is a KKT point
    (feasible to ``tolerance``, multipliers >= -tolerance), the optimum of the convex QP.
    Otherwise the active sets of ``active_sets, sizes`` (``active_set_table``) with at most
    d rows, all of them rows of ``constraint`` (m, d), are tried in order: each one's
    equality-constrained optimum that is feasible and cheaper than the best so far goes to
    ``best_z``, and the search stops at the first KKT point.  Returns the best cost (inf if
    no set is feasible; ``best_z`` then keeps ``unconstrained``) and the index of the KKT
    set (-1 if none was found).  ``workspace`` (``active_set_workspace(d)`` or larger) is scratch.
    """
    rows, free = constraint.shape
    z = workspace.z
    for a in range(free):
        best_z[a] = unconstrained[a]
    if 0 <= first < active_sets.shape[0] and sizes[first] <= free and _rows_within(active_sets[first], sizes[first],
                                                                                    rows):
        cost, optimal = _active_set_candidate(active_sets[first], sizes[first], unconstrained, inverse_hessian,
                                              constraint, bound, offset, gain, tolerance, workspace)
        if optimal and np.isfinite(cost):
            for a in range(free):
                best_z[a] = z[a]
            return cost, first
    best_cost = np.inf
    for j in range(active_sets.shape[0]):
        size = sizes[j]
        if size > free:
            break  # the table is ordered by size
        if not _rows_within(active_sets[j], size, rows):
            continue
        cost, optimal = _active_set_candidate(active_sets[j], size, unconstrained, inverse_hessian, constraint, bound,
                                              offset, gain, tolerance, workspace)
        if cost < best_cost:
            best_cost = cost
            for a in range(free):
                best_z[a] = z[a]
        if optimal and np.isfinite(cost):
            return best_cost, j
    return best_cost, -1


@numba.njit(cache=True)
def solve_small(matrix: np.ndarray, rhs: np.ndarray, size: int, solution: np.ndarray, lu: np.ndarray,
                b: np.ndarray) -> float:
    """solution[:size] = matrix[:size, :size]^-1 rhs[:size] by LU with partial pivoting (as
    LAPACK's gesv); returns the determinant (0 and solution untouched if exactly singular).
    ``lu`` (>= size, >= size) and ``b`` (>= size) are scratch; matrix and rhs are kept."""
    for r in range(size):
        b[r] = rhs[r]
        for c in range(size):
            lu[r, c] = matrix[r, c]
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
