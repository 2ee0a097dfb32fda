"""visualization_msgs markers of a walk for RViz or Foxglove: stick figure, ZMP, support.

Everything is in the ``world`` frame (x forward, z up, the sagittal plane y = 0 of the
planar model), so a viewer needs no TF tree: the legs' joints (hip, knee, ankle, heel,
toe) as one line strip per leg, the reaction ZMP as a sphere on the ground and the
support interval as a line on the ground.  Lengths in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from heeltoe_planner.kinematics import forward_kinematics
from heeltoe_planner.robot_model import RobotModel
from heeltoe_planner.ros.messages import WORLD_FRAME

NAMESPACE = "heeltoe_walk"
LEG_COLOURS = (ColorRGBA(r=0.85, g=0.2, b=0.2, a=1.0), ColorRGBA(r=0.2, g=0.35, b=0.85, a=1.0))
"""Right leg red, left leg blue."""
ZMP_COLOUR = ColorRGBA(r=0.1, g=0.7, b=0.1, a=1.0)
SUPPORT_COLOUR = ColorRGBA(r=0.95, g=0.65, b=0.1, a=1.0)
LINE_WIDTH = 0.015
ZMP_DIAMETER = 0.03


@dataclass(frozen=True)
class WalkGeometry:
    """Per-sample world points of a walk: leg chains (N, 2 legs, 5 points, 2 [x, z]), ZMP x (N,),
    support interval (N, 2)."""

    legs: np.ndarray
    zmp: np.ndarray
    support: np.ndarray

    @classmethod
    def of(cls, q: np.ndarray, model: RobotModel, zmp: np.ndarray, support: np.ndarray) -> WalkGeometry:
        chains = [np.stack([leg.hip, leg.knee, leg.ankle, leg.heel, leg.toe], axis=1)
                  for leg in forward_kinematics(q, model)]
        return cls(np.stack(chains, axis=1), np.asarray(zmp, float), np.asarray(support, float))


def _point(x: float, z: float) -> Point:
    return Point(x=float(x), y=0.0, z=float(z))


def walk_markers(geometry: WalkGeometry, sample: int, stamp: Time) -> MarkerArray:
    """The markers of one sample; ids are fixed, so each array replaces the previous one."""
    markers = []
    for index, colour in enumerate(LEG_COLOURS):
        leg = Marker(ns=NAMESPACE, id=index, type=Marker.LINE_STRIP, action=Marker.ADD, color=colour)
        leg.points = [_point(x, z) for x, z in geometry.legs[sample, index]]
        leg.scale.x = LINE_WIDTH
        markers.append(leg)
    zmp = Marker(ns=NAMESPACE, id=2, type=Marker.SPHERE, action=Marker.ADD, color=ZMP_COLOUR)
    zmp.pose.position = _point(geometry.zmp[sample], 0.0)
    zmp.pose.orientation.w = 1.0
    zmp.scale.x = zmp.scale.y = zmp.scale.z = ZMP_DIAMETER
    markers.append(zmp)
    support = Marker(ns=NAMESPACE, id=3, type=Marker.LINE_LIST, action=Marker.ADD, color=SUPPORT_COLOUR)
    support.points = [_point(x, 0.0) for x in geometry.support[sample]]
    support.scale.x = 2 * LINE_WIDTH
    markers.append(support)
    for marker in markers:
        marker.header.frame_id, marker.header.stamp = WORLD_FRAME, stamp
        if marker.type != Marker.SPHERE:
            marker.pose.orientation.w = 1.0
    return MarkerArray(markers=markers)
