"""The planar robot model, read from a URDF: the one loader every heeltoe package uses.

Frames follow REP 103 (x forward, z up, pitch about +y; a positive pitch lowers
the toe).  Every point below is an (x, z) pair in metres, expressed in the frame
of the link it belongs to, which sits at the joint carrying that link.  In the
zero pose all links hang straight down from the hip.

The generalised coordinates of the paper (Eq. 8) are, in this order,
``JOINT_NAMES`` followed by ``BASE_COORDINATES``.
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

SIDES: tuple[str, str] = ("right", "left")
"""Leg order used everywhere: right leg first, as in Eq. 8."""

JOINT_NAMES: tuple[str, ...] = (
    "right_hip_pitch",
    "right_knee_pitch",
    "right_ankle_pitch",
    "left_hip_pitch",
    "left_knee_pitch",
    "left_ankle_pitch",
)
"""The six actuated joints, in the order of Eq. 8 and of every joint array."""

BASE_COORDINATES: tuple[str, ...] = ("hip_x", "hip_z", "trunk_pitch")
"""The floating-base coordinates that complete Eq. 8's nine (m, m, rad)."""

DEFAULT_URDF_NAME = "surena3_planar.urdf"


class RobotModelError(ValueError):
    """The URDF does not describe a planar biped heeltoe can model."""


Point2 = tuple[float, float]


@dataclass(frozen=True)
class LinkInertial:
    """Mass (kg), CoM (x, z) in the link frame (m) and centroidal I_yy (kg m^2)."""

    mass: float
    com: Point2
    inertia_yy: float


@dataclass(frozen=True)
class JointLimits:
    """One joint's URDF <limit>: position bounds (rad) and, where given, the velocity (rad/s)
    and effort (N m) magnitudes; None where the URDF gives no such limit."""

    name: str
    lower: float
    upper: float
    velocity: float | None
    effort: float | None


@dataclass(frozen=True)
class Leg:
    """One leg: its three links and where its joints and foot points sit.

    ``hip`` is in the trunk frame, ``knee`` in the thigh frame, ``ankle`` in the
    shank frame, and ``sole`` (the point below the ankle), ``toe`` and ``heel``
    in the foot frame.
    """

    thigh: LinkInertial
    shank: LinkInertial
    foot: LinkInertial
    hip: Point2
    knee: Point2
    ankle: Point2
    sole: Point2
    toe: Point2
    heel: Point2

    @property
    def thigh_length(self) -> float:
        """L_th: hip to knee distance (m)."""
        return math.hypot(*self.knee)

    @property
    def shank_length(self) -> float:
        """L_sh: knee to ankle distance (m)."""
        return math.hypot(*self.ankle)

    @property
    def ankle_height(self) -> float:
        """L_an: height of the ankle above the flat sole (m)."""
        return -self.sole[1]

    @property
    def toe_length(self) -> float:
        """L_af: toe edge ahead of the ankle (m)."""
        return self.toe[0] - self.sole[0]

    @property
    def heel_length(self) -> float:
        """L_ab: heel edge behind the ankle (m)."""
        return self.sole[0] - self.heel[0]

    @property
    def length(self) -> float:
        """L_an + L_sh + L_th: hip height of the straight leg standing flat (m)."""
        return self.ankle_height + self.shank_length + self.thigh_length


@dataclass(frozen=True)
class RobotModel:
    """A planar biped: a trunk carrying two 3-joint legs."""

    name: str
    trunk: LinkInertial
    trunk_length: float
    legs: tuple[Leg, Leg]
    urdf_text: str
    joint_limits: tuple[JointLimits, ...] = ()
    """The six actuated joints' limits, in JOINT_NAMES order (not part of ``fingerprint``:
    limits decide which motions are allowed, not the physics of a motion)."""

    @property
    def right(self) -> Leg:
        return self.legs[0]

    @property
    def left(self) -> Leg:
        return self.legs[1]

    @property
    def total_mass(self) -> float:
        """Sum of all link masses (kg)."""
        return self.trunk.mass + sum(
            link.mass for leg in self.legs for link in (leg.thigh, leg.shank, leg.foot)
        )

    @property
    def fingerprint(self) -> str:
        """SHA-256 of the model's numbers: equal for equal physics, whatever the file's layout."""
        numbers = [self.trunk_length, *_inertial_numbers(self.trunk)]
        for leg in self.legs:
            for link in (leg.thigh, leg.shank, leg.foot):
                numbers += _inertial_numbers(link)
            for point in (leg.hip, leg.knee, leg.ankle, leg.sole, leg.toe, leg.heel):
                numbers += point
        text = ",".join(repr(float(n)) for n in numbers)
        return hashlib.sha256(text.encode()).hexdigest()


def _inertial_numbers(link: LinkInertial) -> list[float]:
    return [link.mass, *link.com, link.inertia_yy]


def default_urdf_path() -> Path:
    """Path of the SURENA III planar URDF shipped with heeltoe_planner."""
    return Path(str(resources.files("heeltoe_planner") / "urdf" / DEFAULT_URDF_NAME))


def load_robot_model(urdf_path: str | Path | None = None) -> RobotModel:
    """Read a planar biped from a URDF file (default: the shipped SURENA III model)."""
    path = Path(urdf_path) if urdf_path is not None else default_urdf_path()
    try:
        text = path.read_text()
    except OSError as error:
        raise RobotModelError(f"cannot read URDF {path}: {error.strerror}") from error
    return parse_robot_model(text)


def parse_robot_model(urdf_text: str) -> RobotModel:
    """Build a RobotModel from URDF text.

    The URDF must have a root link carrying ``{side}_hip_pitch``,
    ``{side}_knee_pitch`` and ``{side}_ankle_pitch`` revolute joints about +y for
    both sides, and fixed frames ``{side}_sole``, ``{side}_toe`` and
    ``{side}_heel`` on each foot.  Offsets along y are ignored (planar model);
    any rotation in a joint origin is rejected.
    """
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError as error:
        raise RobotModelError(f"URDF is not valid XML: {error}") from error
    links = {link.get("name"): link for link in root.iter("link")}
    joints = {joint.get("name"): joint for joint in root.iter("joint")}

    def joint(name: str, expected_type: str) -> ET.Element:
        element = joints.get(name)
        if element is None:
            raise RobotModelError(f"URDF has no joint '{name}'")
        if element.get("type") != expected_type:
            raise RobotModelError(f"joint '{name}' must be {expected_type}, is {element.get('type')}")
        if expected_type == "revolute":
            axis = _floats(element.find("axis"), "xyz", "1 0 0")
            if axis != (0.0, 1.0, 0.0):
                raise RobotModelError(f"joint '{name}' must turn about +y (axis 0 1 0), has {axis}")
        return element

    def child(element: ET.Element) -> str:
        return _attribute(element, "child", "link", f"joint '{element.get('name')}'")

    def parent(element: ET.Element) -> str:
        return _attribute(element, "parent", "link", f"joint '{element.get('name')}'")

    def inertial(link_name: str) -> LinkInertial:
        if link_name not in links:
            raise RobotModelError(f"URDF has no link '{link_name}'")
        element = links[link_name].find("inertial")
        if element is None:
            raise RobotModelError(f"link '{link_name}' has no <inertial>")
        where = f"inertial of '{link_name}'"
        origin = _origin(element.find("origin"), where)
        try:
            mass = float(_attribute(element, "mass", "value", where))
            iyy = float(_attribute(element, "inertia", "iyy", where))
        except ValueError as error:
            raise RobotModelError(f"{where}: {error}") from error
        if mass <= 0.0 or iyy < 0.0:
            raise RobotModelError(f"link '{link_name}' has mass {mass} kg and I_yy {iyy} kg m^2")
        return LinkInertial(mass=mass, com=origin, inertia_yy=iyy)

    hips = [joint(f"{side}_hip_pitch", "revolute") for side in SIDES]
    trunk_name = parent(hips[0])
    if parent(hips[1]) != trunk_name:
        raise RobotModelError("both hip joints must hang from the same trunk link")

    legs = []
    for side, hip in zip(SIDES, hips):
        knee = joint(f"{side}_knee_pitch", "revolute")
        ankle = joint(f"{side}_ankle_pitch", "revolute")
        if parent(knee) != child(hip) or parent(ankle) != child(knee):
            raise RobotModelError(f"the {side} leg's joints must form the chain hip -> knee -> ankle")
        foot_name = child(ankle)
        foot_points = {}
        for point in ("sole", "toe", "heel"):
            fixed = joint(f"{side}_{point}_joint", "fixed")
            if parent(fixed) != foot_name:
                raise RobotModelError(f"frame '{side}_{point}' must be fixed to the foot '{foot_name}'")
            foot_points[point] = _origin(fixed.find("origin"), fixed.get("name"))
        legs.append(
            Leg(
                thigh=inertial(child(hip)),
                shank=inertial(child(knee)),
                foot=inertial(foot_name),
                hip=_origin(hip.find("origin"), hip.get("name")),
                knee=_origin(knee.find("origin"), knee.get("name")),
                ankle=_origin(ankle.find("origin"), ankle.get("name")),
                **foot_points,
            )
        )
    for leg, side in zip(legs, SIDES):
        if not (leg.toe[0] > leg.sole[0] > leg.heel[0] and leg.toe[1] == leg.sole[1] == leg.heel[1]):
            raise RobotModelError(f"the {side} foot's heel, sole and toe must lie on one flat sole, heel behind toe")
        if leg.ankle_height <= 0.0:
            raise RobotModelError(f"the {side} sole must lie below the ankle")

    limits = tuple(_joint_limits(joints[name]) for name in JOINT_NAMES)
    top = joints.get("trunk_top_joint")
    trunk_length = _origin(top.find("origin"), "trunk_top_joint")[1] if top is not None else 0.0
    return RobotModel(
        name=root.get("name", ""),
        trunk=inertial(trunk_name),
        trunk_length=trunk_length,
        legs=(legs[0], legs[1]),
        urdf_text=urdf_text,
        joint_limits=limits,
    )


def _joint_limits(element: ET.Element) -> JointLimits:
    """A revolute joint's <limit>: lower and upper are required, velocity and effort optional.

    URDF gives revolute joints lower = upper = 0 when the attributes are left out; heeltoe
    refuses that instead of reading it as a locked joint.
    """
    name = element.get("name", "")
    limit = element.find("limit")
    if limit is None:
        raise RobotModelError(f"joint '{name}' has no <limit>: a revolute joint needs position limits")
    values = {}
    for attribute in ("lower", "upper", "velocity", "effort"):
        text = limit.get(attribute)
        try:
            values[attribute] = None if text is None else float(text)
        except ValueError:
            raise RobotModelError(f"joint '{name}': <limit {attribute}='{text}'> is not a number") from None
    lower, upper = values["lower"], values["upper"]
    if lower is None or upper is None or not lower < upper:
        raise RobotModelError(f"joint '{name}' needs <limit lower=... upper=...> with lower < upper (rad)")
    for attribute in ("velocity", "effort"):
        bound = values[attribute]
        if bound is not None and not bound > 0.0:
            raise RobotModelError(f"joint '{name}': <limit {attribute}> must be positive, is {bound}")
    return JointLimits(name, lower, upper, values["velocity"], values["effort"])


def _attribute(element: ET.Element, tag: str, attribute: str, where: str) -> str:
    """The ``attribute`` of ``element``'s child ``tag``; RobotModelError if either is missing."""
    child = element.find(tag)
    value = None if child is None else child.get(attribute)
    if value is None:
        raise RobotModelError(f"{where}: missing <{tag} {attribute}=...>")
    return value


def _floats(element: ET.Element | None, attribute: str, default: str) -> tuple[float, ...]:
    text = default if element is None else element.get(attribute, default)
    try:
        return tuple(float(value) for value in text.split())
    except ValueError as error:
        tag = "default" if element is None else element.tag  # only a file's own text can fail
        raise RobotModelError(f"<{tag} {attribute}='{text}'> is not a list of numbers") from error


def _origin(element: ET.Element | None, where: str | None) -> Point2:
    """(x, z) of a URDF <origin>; rotations are not part of the planar model."""
    if _floats(element, "rpy", "0 0 0") != (0.0, 0.0, 0.0):
        raise RobotModelError(f"{where}: rotated origins are not supported (rpy must be 0 0 0)")
    x, _, z = _floats(element, "xyz", "0 0 0")
    return (x, z)
