"""The robot's numbers as one flat vector, in the order the generated dynamics code expects.

The symbolic derivation (``derivation.py``) is written once in terms of these names; the
numbers of any URDF that ``load_robot_model`` accepts are packed here at run time, so the
generated code never depends on a particular robot.
"""

from __future__ import annotations

import numpy as np

from heeltoe_planner.robot_model import SIDES, RobotModel
from heeltoe_ros.choices import Choice


class Method(Choice):
    """How the equations of motion are derived (``derivation``); both give the same dynamics."""

    LAGRANGE = "lagrange"
    """sympy.physics.mechanics' LagrangesMethod."""
    KANE = "kane"
    """sympy.physics.mechanics' KanesMethod."""


METHODS: tuple[Method, ...] = tuple(Method)
"""Every derivation method, in its order of definition."""

GRAVITY = 9.81
"""Gravitational acceleration (m/s^2), along -z."""

LINK_NAMES: tuple[str, ...] = (
    "trunk",
    "right_thigh",
    "right_shank",
    "right_foot",
    "left_thigh",
    "left_shank",
    "left_foot",
)
"""The seven rigid bodies, in the order of every per-link array (N, 7, ...)."""

CONTACT_POINTS: tuple[str, ...] = ("sole", "heel", "toe")
"""Foot points with kinematics: the sole point below the ankle, the heel edge, the toe edge."""

JOINT_ORIGINS: tuple[str, ...] = ("hip", "knee", "ankle")

LINK_FIELDS: tuple[str, ...] = ("m", "cx", "cz", "I")
"""Per link: mass (kg), CoM x and z in the link frame (m), centroidal I_yy (kg m^2)."""


def parameter_names() -> tuple[str, ...]:
    """Names of the entries of ``parameter_vector``; valid Python identifiers."""
    names = [f"{field}_{link}" for link in LINK_NAMES for field in LINK_FIELDS]
    for side in SIDES:
        for point in JOINT_ORIGINS + CONTACT_POINTS:
            names += [f"{side}_{point}_x", f"{side}_{point}_z"]
    names.append("g")
    return tuple(names)


def parameter_vector(model: RobotModel, gravity: float = GRAVITY) -> np.ndarray:
    """The model's masses, CoMs, inertias, joint origins and foot points (SI), then g."""
    inertials = [model.trunk]
    for leg in model.legs:
        inertials += [leg.thigh, leg.shank, leg.foot]
    values: list[float] = []
    for link in inertials:
        values += [link.mass, link.com[0], link.com[1], link.inertia_yy]
    for leg in model.legs:
        for point in (leg.hip, leg.knee, leg.ankle, leg.sole, leg.heel, leg.toe):
            values += [point[0], point[1]]
    values.append(gravity)
    return np.asarray(values, dtype=float)
