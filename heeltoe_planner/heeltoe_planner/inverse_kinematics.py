"""Inverse kinematics of the planar legs (Eq. 6-7) with analytic rates, both legs at once
(the per-sample maths is ``sample_kernels.leg_joints``).

A link with pitch ``phi`` whose child joint sits at (px, pz) in its frame points from its
joint to the child along u(phi + delta), u(a) = (-sin a, -cos a), with the constant
offset delta = atan2(-px, -pz) (0 when the child is straight below).  The hip-ankle
distance fixes the knee bend; the knee is put ahead of the hip-ankle line (q_k > 0).
Rates and accelerations come from the 2x2 velocity Jacobian of the thigh-shank chain,
solved exactly, never from finite differences.  The trunk is upright (pitch 0).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from heeltoe_planner.errors import InverseKinematicsError
from heeltoe_planner.robot_model import SIDES, Leg
from heeltoe_planner.sample_kernels import leg_joints

DEFAULT_MIN_KNEE_ANGLE = 1e-3
"""Smallest knee angle (rad) the planner accepts; at 0 the leg is singular."""


def offset_angle(child: tuple[float, float]) -> float:
    """delta = atan2(-px, -pz) of a link whose child joint sits at (px, pz) in its frame (rad)."""
    return math.atan2(-child[0], -child[1])


@dataclass(frozen=True, eq=False)
class LegJoints:
    """``motion`` (3, 3, 2, N): [angle, rate, acceleration] x [hip, knee, ankle] x
    [right, left] (rad, per s, per s^2); ``knee`` (2, 2, N): world [x, z] x leg (m)."""

    motion: np.ndarray
    knee: np.ndarray


@functools.lru_cache(maxsize=8)
def leg_constants(legs: tuple[Leg, ...]) -> np.ndarray:
    """Per leg (legs, 4): thigh and shank length (m) and offset angle (rad), read-only."""
    constants = np.array([[leg.thigh_length, leg.shank_length, offset_angle(leg.knee), offset_angle(leg.ankle)]
                          for leg in legs])
    constants.flags.writeable = False
    return constants


def solve_legs(
    legs: Sequence[Leg],
    times: np.ndarray,
    hip: np.ndarray,
    ankle: np.ndarray,
    min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE,
) -> LegJoints:
    """Joint motion putting each leg's ankle joint on ``ankle`` from its hip joint ``hip``
    (``sample_kernels.leg_joints`` on all samples of both legs at once).

    ``hip`` (3, 2, 2 or 1, N): [position, velocity, acceleration] x world [x, z] x leg
    of each hip joint; ``ankle`` (3, 3, 2, N): the same for [x, z, foot pitch] of each
    ankle.  Raises InverseKinematicsError for the earliest of ``times`` (s) at which a leg
    is out of reach or would have q_k < min_knee_angle.
    """
    joints, shortfalls = leg_motion(legs, hip, ankle, min_knee_angle)
    raise_first_failure(times, **shortfalls)
    return joints


def leg_motion(legs: Sequence[Leg], hip: np.ndarray, ankle: np.ndarray,
               min_knee_angle: float = DEFAULT_MIN_KNEE_ANGLE) -> tuple[LegJoints, dict[str, np.ndarray]]:
    """``solve_legs`` without the check: the joint motion and, by failure kind ("overreach",
    "underreach", "knee_straight"), the shortfall (legs, N), positive where a leg fails."""
    thigh, shank, thigh_offset, shank_offset = leg_constants(tuple(legs)).T[:, :, None]  # each (legs, 1)
    relative = (ankle[:, :2] - hip).reshape(6, *ankle.shape[2:])
    with np.errstate(divide="ignore", invalid="ignore"):  # a straight leg fails its check, its rates unused
        joints = leg_joints(hip[0, 0], hip[0, 1], tuple(relative), tuple(ankle[:, 2]), thigh, shank, thigh_offset,
                            shank_offset, min_knee_angle)
    overreach, underreach, knee_straight = joints[11:]
    return (LegJoints(np.array(joints[:9]).reshape(3, 3, *ankle.shape[2:]), np.array(joints[9:11])),
            {"overreach": overreach, "underreach": underreach, "knee_straight": knee_straight})


def raise_first_failure(times: np.ndarray, **amounts: np.ndarray) -> None:
    """Raise for the earliest sample, over both legs (right first), where any amount is positive."""
    failing = {kind: amount > 0.0 for kind, amount in amounts.items()}
    any_failure = np.logical_or.reduce(list(failing.values()))
    if not any_failure.any():
        return
    sample = int(np.flatnonzero(any_failure.any(axis=0))[0])
    side = int(np.flatnonzero(any_failure[:, sample])[0])
    kind = next(kind for kind, mask in failing.items() if mask[side, sample])
    raise InverseKinematicsError(SIDES[side], sample, float(times[sample]), kind, float(amounts[kind][side, sample]))
