"""Symbolic equations of motion of the planar 7-link biped (Eq. 9-11), by Lagrange or Kane.

Everything is symbolic in the robot's parameters (``parameters.parameter_names``), so one
derivation serves any URDF.  Frames follow REP 103: each link frame is rotated about +y
by its absolute pitch, the trunk frame sits at the hip joint ``(hip_x, hip_z)``.

The results are expressed in plain symbols ``q0..q8`` (coordinates, Eq. 8 order),
``v0..v8`` (their rates) and ``a0..a8`` (accelerations) for code generation.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
from sympy.physics import mechanics as me

from heeltoe_planner.robot_model import SIDES
from heeltoe_ros.choices import parse_choice

from .parameters import CONTACT_POINTS, JOINT_ORIGINS, LINK_NAMES, Method, parameter_names

N_COORDINATES = 9


@dataclass(frozen=True)
class PlainSymbols:
    """The plain symbols the generated code reads: coordinates, rates, accelerations, parameters."""

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdd: tuple[sp.Symbol, ...]
    parameters: dict[str, sp.Symbol]


def plain_symbols() -> PlainSymbols:
    """Symbols named as in the generated code."""
    return PlainSymbols(
        q=sp.symbols(f"q0:{N_COORDINATES}"),
        qd=sp.symbols(f"v0:{N_COORDINATES}"),
        qdd=sp.symbols(f"a0:{N_COORDINATES}"),
        parameters={name: sp.Symbol(name) for name in parameter_names()},
    )


@dataclass(frozen=True)
class MechanicalModel:
    """The sympy.physics.mechanics description: frames, bodies and gravity loads."""

    world: me.ReferenceFrame
    q: list[sp.Function]
    bodies: list[me.RigidBody]
    loads: list[tuple[me.Point, me.Vector]]
    foot_frames: dict[str, me.ReferenceFrame]
    foot_points: dict[tuple[str, str], me.Point]
    origin: me.Point


def build_mechanical_model(symbols: PlainSymbols) -> MechanicalModel:
    """Frames, points and rigid bodies of the trunk and both 3-link legs (Eq. 8 coordinates)."""
    p = symbols.parameters
    q = list(me.dynamicsymbols(f"q0:{N_COORDINATES}"))
    world = me.ReferenceFrame("N")
    origin = me.Point("O")
    origin.set_vel(world, 0)

    def in_frame(frame: me.ReferenceFrame, x: sp.Expr, z: sp.Expr) -> me.Vector:
        return x * frame.x + z * frame.z

    def located(name: str, position: me.Vector) -> me.Point:
        position = position.express(world)
        point = origin.locatenew(name, position)
        point.set_vel(world, position.dt(world))
        return point

    def body(link: str, frame: me.ReferenceFrame, joint_position: me.Vector) -> me.RigidBody:
        com = located(f"G_{link}", joint_position + in_frame(frame, p[f"cx_{link}"], p[f"cz_{link}"]))
        inertia = me.inertia(frame, 0, p[f"I_{link}"], 0)
        return me.RigidBody(f"B_{link}", com, frame, p[f"m_{link}"], (inertia, com))

    # Each link frame is oriented from the world by its absolute pitch (Eq. 7), which keeps
    # every direction cosine a single cos/sin of a sum and the expressions small.
    trunk = world.orientnew("trunk", "Axis", (q[8], world.y))
    hip_position = q[6] * world.x + q[7] * world.z
    bodies = [body("trunk", trunk, hip_position)]
    foot_frames: dict[str, me.ReferenceFrame] = {}
    foot_points: dict[tuple[str, str], me.Point] = {}
    for index, side in enumerate(SIDES):
        parent_frame, joint_position, pitch = trunk, hip_position, q[8]
        for joint_index, (joint, link) in enumerate(zip(JOINT_ORIGINS, ("thigh", "shank", "foot"))):
            joint_position = joint_position + in_frame(parent_frame, p[f"{side}_{joint}_x"], p[f"{side}_{joint}_z"])
            pitch = pitch + q[3 * index + joint_index]
            frame = world.orientnew(f"{side}_{link}", "Axis", (pitch, world.y))
            bodies.append(body(f"{side}_{link}", frame, joint_position))
            parent_frame = frame
        foot_frames[side] = parent_frame
        for point in CONTACT_POINTS:
            foot_points[(side, point)] = located(
                f"{side}_{point}", joint_position + in_frame(parent_frame, p[f"{side}_{point}_x"], p[f"{side}_{point}_z"])
            )
    loads = [(b.masscenter, -b.mass * p["g"] * world.z) for b in bodies]
    assert [b.name for b in bodies] == [f"B_{link}" for link in LINK_NAMES]
    return MechanicalModel(world, q, bodies, loads, foot_frames, foot_points, origin)


@dataclass(frozen=True)
class EquationsOfMotion:
    """M(q) (9x9) and the bias C(q, qd) + G(q) (9x1) in plain symbols: M qdd + C + G = Q."""

    mass_matrix: sp.Matrix
    bias: sp.Matrix
    gravity: sp.Matrix


def _to_plain(expression: sp.Matrix, mechanical: MechanicalModel, symbols: PlainSymbols) -> sp.Matrix:
    t = me.dynamicsymbols._t
    replacements = {}
    for qi, s, v, a in zip(mechanical.q, symbols.q, symbols.qd, symbols.qdd):
        replacements[qi.diff(t, 2)] = a
        replacements[qi.diff(t)] = v
        replacements[qi] = s
    return me.msubs(expression, replacements)


def derive_equations(method: Method, symbols: PlainSymbols | None = None) -> EquationsOfMotion:
    """Equations of motion by ``method``, gravity as an applied load."""
    method = parse_choice(Method, method, "method")
    symbols = symbols or plain_symbols()
    mechanical = build_mechanical_model(symbols)
    if method == Method.LAGRANGE:
        lagrangian = me.Lagrangian(mechanical.world, *mechanical.bodies)
        equations = me.LagrangesMethod(lagrangian, mechanical.q, forcelist=mechanical.loads, frame=mechanical.world)
        equations.form_lagranges_equations()
        mass_matrix, forcing = equations.mass_matrix, equations.forcing
    else:
        t = me.dynamicsymbols._t
        speeds = list(me.dynamicsymbols(f"u0:{N_COORDINATES}"))
        kinematic = [qi.diff(t) - ui for qi, ui in zip(mechanical.q, speeds)]
        equations = me.KanesMethod(mechanical.world, q_ind=mechanical.q, u_ind=speeds, kd_eqs=kinematic)
        equations.kanes_equations(mechanical.bodies, mechanical.loads)
        to_rates = {ui: qi.diff(t) for qi, ui in zip(mechanical.q, speeds)}
        mass_matrix = me.msubs(equations.mass_matrix, to_rates)
        forcing = me.msubs(equations.forcing, to_rates)
    mass_matrix = _to_plain(mass_matrix, mechanical, symbols)
    bias = -_to_plain(forcing, mechanical, symbols)
    gravity = bias.subs({v: 0 for v in symbols.qd})
    return EquationsOfMotion(mass_matrix=mass_matrix, bias=bias, gravity=gravity)


@dataclass(frozen=True)
class Kinematics:
    """Foot points and link CoMs in plain symbols (world x, z in m; pitches in rad).

    ``points[(side, name)]`` is the 2x1 position of a foot point, ``foot_pitch[side]``
    the foot's absolute pitch, ``link_com[link]`` and ``link_pitch[link]`` per link.
    """

    points: dict[tuple[str, str], sp.Matrix]
    foot_pitch: dict[str, sp.Expr]
    link_com: dict[str, sp.Matrix]
    link_pitch: dict[str, sp.Expr]


def derive_kinematics(symbols: PlainSymbols | None = None) -> Kinematics:
    """Positions of the foot points and link CoMs, and the absolute pitches (Eq. 7)."""
    symbols = symbols or plain_symbols()
    mechanical = build_mechanical_model(symbols)
    world, origin = mechanical.world, mechanical.origin

    def xz(point: me.Point) -> sp.Matrix:
        position = point.pos_from(origin)
        return _to_plain(sp.Matrix([position.dot(world.x), position.dot(world.z)]), mechanical, symbols)

    def pitch(frame: me.ReferenceFrame) -> sp.Expr:
        rate = frame.ang_vel_in(world).dot(world.y)
        plain_rate = _to_plain(sp.Matrix([rate]), mechanical, symbols)[0]
        return sum(plain_rate.coeff(v) * s for v, s in zip(symbols.qd, symbols.q))

    return Kinematics(
        points={key: xz(point) for key, point in mechanical.foot_points.items()},
        foot_pitch={side: pitch(frame) for side, frame in mechanical.foot_frames.items()},
        link_com={link: xz(b.masscenter) for link, b in zip(LINK_NAMES, mechanical.bodies)},
        link_pitch={link: pitch(b.frame) for link, b in zip(LINK_NAMES, mechanical.bodies)},
    )
