"""The realisability checks' and the objectives' per-sample arithmetic, each in one compiled pass.

``check_pass`` computes, for each bound check of ``heeltoe_optimizer.realisability``, what
its verdict and text need: the first smallest slack (numpy's ``argmin`` order: row-major,
the first NaN wins), the value at that sample, and how many samples fail and the first of
them; and for the contact check the count and first infeasible sample.  It forms each slack
with the same floating-point operations as the numpy definition (``np.minimum`` and
``np.maximum`` propagate NaN), so verdicts, amounts and texts are bit-identical to it; it
scans each slack as it forms it, so it stores none.  ``objective_pass``
computes the objectives' sums and extremes as ``heeltoe_optimizer.objectives`` defines
them, in numpy's order of summation.  They compile on first use, which ``GaitFitness.warm_up`` (one
evaluation) triggers; numba caches the machine code on disk.
"""

from __future__ import annotations

import numba
import numpy as np

CHECKS = ("zmp_margin", "joint_position", "joint_velocity", "joint_effort", "knee_singularity",
          "foot_below_ground", "power_limit", "contact_forces")
"""Row of each check in ``check_pass``'s outputs."""
ZMP, POSITION, VELOCITY, EFFORT, KNEE, FOOT, POWER, CONTACT = range(len(CHECKS))
SAMPLE, COLUMN, FAILING, FIRST_FAILING = range(4)
"""Columns of ``check_pass``'s integer output: argmin sample and column, failing sample count, first failing sample."""
HEADROOM, WORST_VALUE = range(2)
"""Columns of its float output: the smallest slack and the checked quantity where it is."""

_compile = numba.njit(cache=True)
_inline = numba.njit(cache=True, inline="always")
"""The per-element helpers: inlined by numba, so no call passes (and reference-counts) arrays."""


@_inline
def _minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats (a NaN wins)."""
    return a if (a < b or a != a) else b


@_inline
def _maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (a NaN wins)."""
    return a if (a > b or a != a) else b


@_inline
def _positive_part(value: float) -> float:
    """``np.maximum(value, 0.0)`` but for a zero's sign (a NaN wins; -0.0 stays -0.0, where numpy gives
    0.0: a sum of such terms differs only when it is a zero, which ``_pairwise_sums`` adds to 0.0)."""
    return value if (value >= 0.0 or value != value) else 0.0


@_inline
def _keeps(found: bool, best: float, slack: float) -> bool:
    """Whether ``slack`` replaces ``best`` as the first smallest so far in numpy's argmin order
    (nothing found yet, or a first NaN; a NaN once found stays)."""
    return not found or (best == best and (slack != slack or slack < best))


@_compile
def check_pass(q: np.ndarray, qd: np.ndarray, tau: np.ndarray, zmp: np.ndarray, support_interval: np.ndarray,
               contact_feasible: np.ndarray, lower: np.ndarray, upper: np.ndarray, velocity: np.ndarray,
               effort: np.ndarray, velocity_joints: np.ndarray, effort_joints: np.ndarray, knees: np.ndarray,
               foot_point_height: np.ndarray, foot_points: np.ndarray, zmp_margin: float,
               no_support_margin: float, knee_min_angle: float, ground_tolerance: float, power_limit: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Every check's argmin, worst value and failing samples, in one pass.

    ``q, qd`` (N, >=6) with the joints first (rad, rad/s); ``tau`` (N, 6) N m; ``zmp`` (N,)
    and ``support_interval`` (N, 2) world x (m); ``contact_feasible`` (N,) bool, or empty to
    skip the contact row; ``lower, upper, velocity, effort`` (6,) the URDF's limits and
    ``velocity_joints, effort_joints`` the joints whose velocity/effort limit is given;
    ``knees`` the knee columns; ``foot_point_height`` (N, 2, P) and ``foot_points`` the
    indices of the checked points (each side's points in that order make the columns);
    ``no_support_margin`` the margin (m) a sample with a non-finite one counts as.
    Returns (8, 4) int64 and (8, 2) float arrays indexed by the constants above (a check
    without columns, e.g. no velocity limits given, reports zeros).  Each bound check forms
    its slack and checked quantity per sample and column and scans them as it goes
    (``_visit``, ``_end_row``), storing neither.
    """
    samples = q.shape[0]
    indices = np.zeros((len(CHECKS), 4), dtype=np.int64)
    values = np.zeros((len(CHECKS), 2))
    scan = _START
    for s in range(samples):
        low = _minimum(support_interval[s, 0], support_interval[s, 1])
        high = _maximum(support_interval[s, 0], support_interval[s, 1])
        margin = _minimum(zmp[s] - low, high - zmp[s])
        if not np.isfinite(margin):
            margin = no_support_margin
        scan = _end_row(_visit(scan, s, 0, margin - zmp_margin, margin), s, margin - zmp_margin < 0.0)
    _store(scan, indices[ZMP], values[ZMP])
    scan = _START
    for s in range(samples):
        row_fails = False
        for c in range(lower.shape[0]):
            slack = _minimum(q[s, c] - lower[c], upper[c] - q[s, c])
            scan, row_fails = _visit(scan, s, c, slack, q[s, c]), row_fails | (slack < 0.0)
        scan = _end_row(scan, s, row_fails)
    _store(scan, indices[POSITION], values[POSITION])
    for check, quantity, bound, joints in ((VELOCITY, qd, velocity, velocity_joints), (EFFORT, tau, effort, effort_joints)):
        scan = _START
        for s in range(samples):
            row_fails = False
            for c in range(joints.shape[0]):
                value = quantity[s, joints[c]]
                slack = bound[joints[c]] - abs(value)
                scan, row_fails = _visit(scan, s, c, slack, value), row_fails | (slack < 0.0)
            scan = _end_row(scan, s, row_fails)
        _store(scan, indices[check], values[check])
    scan = _START
    for s in range(samples):
        row_fails = False
        for c in range(knees.shape[0]):
            slack = q[s, knees[c]] - knee_min_angle
            scan, row_fails = _visit(scan, s, c, slack, q[s, knees[c]]), row_fails | (slack < 0.0)
        scan = _end_row(scan, s, row_fails)
    _store(scan, indices[KNEE], values[KNEE])
    scan = _START
    for s in range(samples):
        row_fails = False
        for side in range(foot_point_height.shape[1]):
            for point in range(foot_points.shape[0]):
                value = foot_point_height[s, side, foot_points[point]]
                slack = value + ground_tolerance
                c = side * foot_points.shape[0] + point
                scan, row_fails = _visit(scan, s, c, slack, value), row_fails | (slack < 0.0)
        scan = _end_row(scan, s, row_fails)
    _store(scan, indices[FOOT], values[FOOT])
    scan = _START
    for s in range(samples):
        row_fails = False
        for c in range(tau.shape[1]):
            value = abs(tau[s, c] * qd[s, c])
            slack = power_limit - value
            scan, row_fails = _visit(scan, s, c, slack, value), row_fails | (slack < 0.0)
        scan = _end_row(scan, s, row_fails)
    _store(scan, indices[POWER], values[POWER])
    for s in range(contact_feasible.shape[0]):
        if not contact_feasible[s]:
            if indices[CONTACT, FAILING] == 0:
                indices[CONTACT, FIRST_FAILING] = s
            indices[CONTACT, FAILING] += 1
    return indices, values


_START = (False, 0.0, 0.0, 0, 0, 0, 0)
"""A scan before its first slack: (found, smallest slack, checked quantity there, its sample
and column, failing samples so far, the first of them)."""


@_inline
def _visit(scan: tuple[bool, float, float, int, int, int, int], s: int, c: int, slack: float, value: float
           ) -> tuple[bool, float, float, int, int, int, int]:
    """The scan after the slack (and checked quantity) at sample s, column c, visited in numpy's
    argmin order (row-major): kept when it is the first smallest so far (``_keeps``)."""
    found, best, _, _, _, failing, first = scan
    if slack < best or _keeps(found, best, slack):  # the first test decides most slacks (a NaN never passes it)
        return True, slack, value, s, c, failing, first
    return scan


@_inline
def _end_row(scan: tuple[bool, float, float, int, int, int, int], s: int, row_fails: bool
             ) -> tuple[bool, float, float, int, int, int, int]:
    """The scan after sample s, which fails when any of its slacks is negative."""
    if not row_fails:
        return scan
    found, best, worst, best_sample, best_column, failing, first = scan
    return found, best, worst, best_sample, best_column, failing + 1, s if failing == 0 else first


@_inline
def _store(scan: tuple[bool, float, float, int, int, int, int], indices: np.ndarray, values: np.ndarray) -> None:
    """A finished scan into a check's rows: indices[SAMPLE, COLUMN] the first smallest slack,
    values[HEADROOM] it and values[WORST_VALUE] the checked quantity there, and
    indices[FAILING, FIRST_FAILING] the failing samples' number and first; all zeros without columns."""
    _, best, worst, best_sample, best_column, failing, first = scan
    indices[SAMPLE], indices[COLUMN], indices[FAILING], indices[FIRST_FAILING] = best_sample, best_column, failing, first
    values[HEADROOM], values[WORST_VALUE] = best, worst


@_compile
def objective_pass(tau: np.ndarray, qd: np.ndarray, zmp: np.ndarray, support_interval: np.ndarray,
                   power: np.ndarray, work_sums: np.ndarray, peak_torque: np.ndarray, peak_power: np.ndarray
                   ) -> float:
    """The objectives' sums and extremes (``heeltoe_optimizer.objectives``) in one pass, the
    same numbers as those numpy definitions to the bit.

    ``tau`` (N, J) N m and ``qd`` (N, >=J) with the joint rates first (rad/s); ``zmp`` (N,)
    and ``support_interval`` (N, 2) world x (m).  Fills ``power`` (N, J) = tau * qd (W)
    (``joint_power``), ``work_sums`` (3,) the sums over all of power's entries of max(p, 0),
    |p| and p (``EnergyMeasure`` order: positive, absolute, signed) in numpy's pairwise
    order (``_pairwise_sum``), and the column maxima of |tau| and |power| (``peak_abs``);
    returns the smallest support margin (m, ``support_margin``'s minimum).  A NaN wins every
    extreme, as in numpy's.
    """
    samples, joints = tau.shape
    for s in range(samples):
        for c in range(joints):
            power[s, c] = tau[s, c] * qd[s, c]
    _pairwise_sums(power.reshape(samples * joints), work_sums)
    for c in range(joints):
        peak_torque[c], peak_power[c] = abs(tau[0, c]), abs(power[0, c])
    smallest = 0.0
    for s in range(samples):
        for c in range(joints):
            peak_torque[c] = _maximum(peak_torque[c], abs(tau[s, c]))
            peak_power[c] = _maximum(peak_power[c], abs(power[s, c]))
        low = _minimum(support_interval[s, 0], support_interval[s, 1])
        high = _maximum(support_interval[s, 0], support_interval[s, 1])
        margin = _minimum(zmp[s] - low, high - zmp[s])
        smallest = margin if s == 0 else _minimum(smallest, margin)
    return smallest


@_compile
def _pairwise_sums(values: np.ndarray, sums: np.ndarray) -> None:
    """sums[0:3] = the sums of max(p, 0) (as ``np.maximum(p, 0.0)``), |p| and p over ``values``
    (1-D), each added as numpy's pairwise summation adds a contiguous float64 array
    (``pairwise_sum`` of its loops_utils): a block of more than 128 terms is split in two
    halves, the first a multiple of 8 long, each summed so, and the two sums added; a smaller
    block is ``_block_sums``.  The halves are walked with an explicit stack (numba's cache
    does not take recursive functions)."""
    depth = 64
    starts, counts = np.empty(depth, dtype=np.int64), np.empty(depth, dtype=np.int64)
    stages, partial = np.zeros(depth, dtype=np.int64), np.empty((depth, 3))
    lanes = np.empty((3, 8))  # every block's partial sums in turn
    starts[0], counts[0], stages[0], top, done = 0, values.shape[0], 0, 0, 0
    while top >= 0:
        start, count = starts[top], counts[top]
        if count <= 128:
            _block_sums(values, start, count, partial[done], lanes)
            done += 1
            top -= 1
            continue
        if stages[top] == 2:  # both halves summed: add them
            for measure in range(3):
                partial[done - 2, measure] += partial[done - 1, measure]
            done -= 1
            top -= 1
            continue
        half = count // 2
        half -= half % 8
        stages[top] += 1
        first = stages[top] == 1
        top += 1
        starts[top], counts[top], stages[top] = (start, half, 0) if first else (start + half, count - half, 0)
    for measure in range(3):
        sums[measure] = 0.0 + partial[0, measure]


@_compile
def _block_sums(values: np.ndarray, start: int, count: int, sums: np.ndarray, lanes: np.ndarray) -> None:
    """numpy's pairwise sums (``_pairwise_sums``' three) of values[start:start + count],
    count <= 128, into sums[0:3]: fewer than 8 terms in turn; else per sum 8 interleaved
    partial sums combined as a tree, then the remainder in turn."""
    if count < 8:
        positive, absolute, signed = 0.0, 0.0, 0.0
        for i in range(start, start + count):
            value = values[i]
            positive += _positive_part(value)
            absolute += abs(value)
            signed += value
        sums[0], sums[1], sums[2] = positive, absolute, signed
        return
    for lane in range(8):
        value = values[start + lane]
        lanes[0, lane] = _positive_part(value)
        lanes[1, lane], lanes[2, lane] = abs(value), value
    end = start + count - count % 8
    for i in range(start + 8, end, 8):
        for lane in range(8):
            value = values[i + lane]
            lanes[0, lane] += _positive_part(value)
            lanes[1, lane] += abs(value)
            lanes[2, lane] += value
    for measure in range(3):
        r = lanes[measure]
        sums[measure] = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for i in range(end, start + count):
        value = values[i]
        sums[0] += _positive_part(value)
        sums[1] += abs(value)
        sums[2] += value
