"""Dense linear algebra on tiny matrices (at most 9 x 12), compiled by numba for use inside
per-sample kernels, where a LAPACK call's overhead would exceed the arithmetic.

Used by ``contacts``: the minimum-norm solution of the base rows of Eq. 13, a basis of
their null space, and the exact active-set search of the constrained split's small
convex QP.  Every function works on one sample's arrays; those a kernel calls per sample
(``minimum_norm_rows_solution``, ``orthogonal_complement``, ``active_set_search``,
``solve_small``) allocate nothing, their scratch is made once by the caller: an
allocation costs more than one of these tiny solves.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numba
import numpy as np


@numba.njit(cache=True)
def minimum_norm_rows_solution(matrix: np.ndarray, rhs: np.ndarray, gram: np.ndarray, y: np.ndarray,
                               solution: np.ndarray) -> bool:
    """solution = M^T (M M^T)^-1 rhs for one (r, c) matrix M, r <= c, by Cholesky of M M^T
    (``gram`` (r, r) and ``y`` (r,) scratch): the minimum-norm solution of M x = rhs.

    Returns False (``solution`` unspecified) when a pivot is not clearly positive, i.e. the
    rows of M are dependent to rounding; the caller then takes the pseudoinverse.
    """
    rows, columns = matrix.shape
    scale = 0.0
    for i in range(rows):
        for j in range(i + 1):
            total = 0.0
            for c in range(columns):
                total += matrix[i, c] * matrix[j, c]
            gram[i, j] = total
        scale = max(scale, gram[i, i])
    for j in range(rows):  # in place: gram's lower triangle becomes L, M M^T = L L^T
        pivot = gram[j, j]
        for q in range(j):
            pivot -= gram[j, q] * gram[j, q]
        if pivot <= 1e-12 * scale:
            return False
        pivot = np.sqrt(pivot)
        gram[j, j] = pivot
        for i in range(j + 1, rows):
            total = gram[i, j]
            for q in range(j):
                total -= gram[i, q] * gram[j, q]
            gram[i, j] = total / pivot
    for i in range(rows):  # L z = rhs
        total = rhs[i]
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
            total += matrix[i, c] * y[i]
        solution[c] = total
    return True


@numba.njit(cache=True)
def batched_minimum_norm_rows_solution(matrix: np.ndarray, rhs: np.ndarray, solution: np.ndarray,
                                       solved: np.ndarray) -> None:
    """``minimum_norm_rows_solution`` of each sample k of (n, r, c) ``matrix`` and (n, r)
    ``rhs`` into solution[k], solved[k] set; solved[k] left False where the rows are dependent."""
    count, rows, _ = matrix.shape
    gram = np.empty((rows, rows))
    y = np.empty(rows)
    for k in range(count):
        solved[k] = minimum_norm_rows_solution(matrix[k], rhs[k], gram, y, solution[k])


@numba.njit(cache=True)
def minimum_norm_solution(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """pinv(matrix) rhs for one (r, c) matrix: by ``minimum_norm_rows_solution`` where the
    rows are clearly independent, by the SVD pseudoinverse otherwise (c < r, or dependent rows)."""
    rows, columns = matrix.shape
    solution = np.zeros(columns)
    if columns >= rows and minimum_norm_rows_solution(matrix, rhs, np.empty((rows, rows)), np.empty(rows), solution):
        return solution
    pseudoinverse_solution: np.ndarray = np.linalg.pinv(matrix) @ rhs
    return pseudoinverse_solution


@numba.njit(cache=True)
def orthogonal_complement(work: np.ndarray, reflectors: np.ndarray, basis: np.ndarray) -> None:
    """basis (n, n - k) = an orthonormal basis of the complement of the span of the k
    columns of ``work`` (n, k), k <= n: the last n - k columns of Q in the complete
    Householder QR ``work = Q R`` (as LAPACK's geqrf/orgqr; a column already zero below
    the diagonal is left unreflected).  ``work`` is overwritten (with R) and
    ``reflectors`` (k, n) is scratch, so a per-sample caller allocates nothing."""
    n, k = work.shape
    for j in range(k):
        norm = 0.0
        for i in range(j, n):
            norm += work[i, j] * work[i, j]
        norm = np.sqrt(norm)
        if norm == 0.0:
            for i in range(j, n):
                reflectors[j, i] = 0.0  # no reflection: H_j = I below
            continue
        alpha = work[j, j]
        beta = -norm if alpha >= 0.0 else norm
        v = reflectors[j]
        v[j] = alpha - beta
        for i in range(j + 1, n):
            v[i] = work[i, j]
        length = 0.0
        for i in range(j, n):
            length += v[i] * v[i]
        for i in range(j, n):
            v[i] /= np.sqrt(length)
        for c in range(j, k):  # work = (I - 2 v v^T) work
            dot = 0.0
            for i in range(j, n):
                dot += v[i] * work[i, c]
            for i in range(j, n):
                work[i, c] -= 2.0 * v[i] * dot
    for i in range(n):
        for c in range(n - k):
            basis[i, c] = 1.0 if i == k + c else 0.0
    for j in range(k - 1, -1, -1):  # basis = H_0 H_1 ... H_{k-1} [e_k ... e_{n-1}]
        v = reflectors[j]
        for c in range(n - k):
            dot = 0.0
            for i in range(j, n):
                dot += v[i] * basis[i, c]
            for i in range(j, n):
                basis[i, c] -= 2.0 * v[i] * dot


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
