"""The realisability checks' per-sample arithmetic in one compiled pass over the samples.

``check_pass`` computes, for each bound check of ``heeltoe_optimizer.realisability``, what
its verdict and text need: the first smallest slack (numpy's ``argmin`` order: row-major,
the first NaN wins), the value at that sample, and how many samples fail and the first of
them; and for the contact check the count and first infeasible sample.  It forms each slack
with the same floating-point operations as the numpy definition (``np.minimum`` and
``np.maximum`` propagate NaN), so verdicts, amounts and texts are bit-identical to it, without
one temporary array.  It compiles on first use, which ``GaitFitness.warm_up`` (one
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
    without columns, e.g. no velocity limits given, reports zeros).
    """
    samples = q.shape[0]
    indices = np.zeros((len(CHECKS), 4), dtype=np.int64)
    values = np.zeros((len(CHECKS), 2))
    for check in range(len(CHECKS)):
        if check == CONTACT:
            for s in range(contact_feasible.shape[0]):
                if not contact_feasible[s]:
                    if indices[check, FAILING] == 0:
                        indices[check, FIRST_FAILING] = s
                    indices[check, FAILING] += 1
            continue
        columns = (1 if check == ZMP else lower.shape[0] if check == POSITION else velocity_joints.shape[0]
                   if check == VELOCITY else effort_joints.shape[0] if check == EFFORT else knees.shape[0]
                   if check == KNEE else foot_point_height.shape[1] * foot_points.shape[0] if check == FOOT
                   else tau.shape[1])
        found, best, worst, best_sample, best_column, failing, first = False, 0.0, 0.0, 0, 0, 0, 0
        for s in range(samples):
            row_fails = False
            for c in range(columns):
                if check == ZMP:
                    low = _minimum(support_interval[s, 0], support_interval[s, 1])
                    high = _maximum(support_interval[s, 0], support_interval[s, 1])
                    value = _minimum(zmp[s] - low, high - zmp[s])
                    if not np.isfinite(value):
                        value = no_support_margin
                    slack = value - zmp_margin
                elif check == POSITION:
                    value = q[s, c]
                    slack = _minimum(value - lower[c], upper[c] - value)
                elif check == VELOCITY:
                    value = qd[s, velocity_joints[c]]
                    slack = velocity[velocity_joints[c]] - abs(value)
                elif check == EFFORT:
                    value = tau[s, effort_joints[c]]
                    slack = effort[effort_joints[c]] - abs(value)
                elif check == KNEE:
                    value = q[s, knees[c]]
                    slack = value - knee_min_angle
                elif check == FOOT:
                    side, point = divmod(c, foot_points.shape[0])
                    value = foot_point_height[s, side, foot_points[point]]
                    slack = value + ground_tolerance
                else:
                    value = abs(tau[s, c] * qd[s, c])
                    slack = power_limit - value
                if _keeps(found, best, slack):
                    found, best, worst, best_sample, best_column = True, slack, value, s, c
                row_fails |= slack < 0.0
            if row_fails:
                if failing == 0:
                    first = s
                failing += 1
        indices[check, SAMPLE], indices[check, COLUMN] = best_sample, best_column
        indices[check, FAILING], indices[check, FIRST_FAILING] = failing, first
        values[check, HEADROOM], values[check, WORST_VALUE] = best, worst
    return indices, values

