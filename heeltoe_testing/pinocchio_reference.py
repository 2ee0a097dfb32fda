"""Pinocchio as an independent Newton-Euler reference (tests and benchmark only).

The robot's URDF gets the planar base prepended as an explicit chain of three single
joints (prismatic x, prismatic z, revolute y), not a composite joint, whose Jacobian time
variation pin 4.1.0 gets wrong.  Pinocchio orders its coordinates base first; ``index``
maps ours (Eq. 8) onto its.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from heeltoe_dynamics.parameters import GRAVITY
from heeltoe_planner.robot_model import JOINT_NAMES, RobotModel

BASE_JOINTS: tuple[str, ...] = ("base_x", "base_z", "base_pitch")


def planar_base_urdf(urdf_text: str, root_link: str = "trunk") -> str:
    """The URDF with base_origin -> base_x -> base_z -> base_pitch -> ``root_link`` prepended."""
    robot = ET.fromstring(urdf_text)
    for name in ("base_origin", "base_x_link", "base_z_link"):
        ET.SubElement(robot, "link", name=name)
    chain = [
        ("base_x", "prismatic", "base_origin", "base_x_link", "1 0 0"),
        ("base_z", "prismatic", "base_x_link", "base_z_link", "0 0 1"),
        ("base_pitch", "revolute", "base_z_link", root_link, "0 1 0"),
    ]
    for name, kind, parent, child, axis in chain:
        joint = ET.SubElement(robot, "joint", name=name, type=kind)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(joint, "axis", xyz=axis)
        ET.SubElement(joint, "limit", lower="-10", upper="10", effort="1000", velocity="100")
    return ET.tostring(robot, encoding="unicode")


class PinocchioReference:
    """A Pinocchio model of ``model`` with the planar base; ``index[i]`` is our coordinate i's slot."""

    def __init__(self, model: RobotModel, gravity: float = GRAVITY) -> None:
        import pinocchio

        self.pinocchio = pinocchio
        self.model = pinocchio.buildModelFromXML(planar_base_urdf(model.urdf_text))
        self.model.gravity.linear = np.array([0.0, 0.0, -gravity])
        self.data = self.model.createData()
        names = (*JOINT_NAMES, *BASE_JOINTS)
        self.index = np.array([self.model.joints[self.model.getJointId(name)].idx_q for name in names])
        if self.model.nq != 9 or sorted(self.index) != list(range(9)):
            raise ValueError("the URDF is not the planar 9-coordinate biped")

    def to_pinocchio(self, ours: np.ndarray) -> np.ndarray:
        """A (..., 9) array in Eq. 8 order, reordered for Pinocchio."""
        return np.ascontiguousarray(np.asarray(ours)[..., np.argsort(self.index)])

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """(N, 9) generalised forces in Eq. 8 order, one pinocchio.rnea call per sample."""
        q, qd, qdd = (self.to_pinocchio(array) for array in (q, qd, qdd))
        rnea, model, data = self.pinocchio.rnea, self.model, self.data
        result = np.empty_like(q)
        for k in range(q.shape[0]):
            result[k] = rnea(model, data, q[k], qd[k], qdd[k])
        return result[:, self.index]
