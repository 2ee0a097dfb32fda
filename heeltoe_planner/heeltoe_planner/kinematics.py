"""Planar rotations and forward kinematics of the biped from its robot model.

World frame REP 103 (x forward, z up); a pitch ``a`` about +y maps a link-frame vector
(px, pz) to (px*cos a + pz*sin a, -px*sin a + pz*cos a).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from heeltoe_planner import sample_kernels
from heeltoe_planner.robot_model import Leg, Point2, RobotModel

HIP_X, HIP_Z, TRUNK_PITCH = 6, 7, 8
"""Columns of the base coordinates in the 9-vector q of Eq. 8."""


def rotate(pitch: np.ndarray, point: Point2) -> tuple[np.ndarray, np.ndarray]:
    """World (x, z) of the link-frame vector ``point`` (m) on a link at ``pitch`` (rad)."""
    cosine, sine = np.cos(pitch), np.sin(pitch)
    return point[0] * cosine + point[1] * sine, -point[0] * sine + point[1] * cosine


def rotate_derivative(pitch: np.ndarray, point: Point2) -> tuple[np.ndarray, np.ndarray]:
    """d/d(pitch) of ``rotate(pitch, point)`` (m/rad); the second derivative is -rotate."""
    return rotate_with_derivative(pitch, point)[1]


def rotate_with_derivative(
    pitch: np.ndarray | float, point: Sequence[np.ndarray | float]
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``rotate`` and ``rotate_derivative`` together, sharing one cos and sin
    (``sample_kernels.rotated_with_derivative``)."""
    x, z, turned_x, turned_z = sample_kernels.rotated_with_derivative(point[0], point[1], pitch)
    return (x, z), (turned_x, turned_z)


@dataclass(frozen=True, eq=False)
class LegPoints:
    """World (x, z) of one leg's joints and foot points, each an (N, 2) array (m or m/s)."""

    hip: np.ndarray
    knee: np.ndarray
    ankle: np.ndarray
    sole: np.ndarray
    toe: np.ndarray
    heel: np.ndarray


def _link_pitches(q: np.ndarray, side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Absolute pitches of trunk, thigh, shank and foot of one leg (Eq. 7), per row of q."""
    trunk = q[:, TRUNK_PITCH]
    thigh = trunk + q[:, 3 * side]
    shank = thigh + q[:, 3 * side + 1]
    foot = shank + q[:, 3 * side + 2]
    return trunk, thigh, shank, foot


def _leg_offsets(leg: Leg) -> tuple[Point2, ...]:
    return (leg.hip, leg.knee, leg.ankle, leg.sole, leg.toe, leg.heel)


def forward_kinematics(q: np.ndarray, model: RobotModel) -> tuple[LegPoints, LegPoints]:
    """Joint and foot-point positions (m) of (right, left) legs for coordinates q (N, 9)."""
    q = np.atleast_2d(q)
    base = q[:, [HIP_X, HIP_Z]]
    legs = []
    for side, leg in enumerate(model.legs):
        trunk, thigh, shank, foot = _link_pitches(q, side)
        hip_offset, knee_offset, ankle_offset, *foot_offsets = _leg_offsets(leg)
        hip = base + np.column_stack(rotate(trunk, hip_offset))
        knee = hip + np.column_stack(rotate(thigh, knee_offset))
        ankle = knee + np.column_stack(rotate(shank, ankle_offset))
        sole, toe, heel = (ankle + np.column_stack(rotate(foot, offset)) for offset in foot_offsets)
        legs.append(LegPoints(hip, knee, ankle, sole, toe, heel))
    return legs[0], legs[1]


def point_velocities(q: np.ndarray, qd: np.ndarray, model: RobotModel) -> tuple[LegPoints, LegPoints]:
    """World velocities (m/s) of the points of ``forward_kinematics`` for rates qd (N, 9)."""
    q, qd = np.atleast_2d(q), np.atleast_2d(qd)
    base_velocity = qd[:, [HIP_X, HIP_Z]]
    legs = []
    for side, leg in enumerate(model.legs):
        pitches = _link_pitches(q, side)
        rates = _link_pitches(qd, side)
        hip_offset, knee_offset, ankle_offset, *foot_offsets = _leg_offsets(leg)

        def moving(index: int, offset: Point2, pitches: tuple[np.ndarray, ...] = pitches,
                   rates: tuple[np.ndarray, ...] = rates) -> np.ndarray:
            velocity: np.ndarray = rates[index][:, None] * np.column_stack(rotate_derivative(pitches[index], offset))
            return velocity

        hip = base_velocity + moving(0, hip_offset)
        knee = hip + moving(1, knee_offset)
        ankle = knee + moving(2, ankle_offset)
        sole, toe, heel = (ankle + moving(3, offset) for offset in foot_offsets)
        legs.append(LegPoints(hip, knee, ankle, sole, toe, heel))
    return legs[0], legs[1]
