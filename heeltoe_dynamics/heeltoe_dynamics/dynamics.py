"""Joint torques, ground reactions and both ZMPs of a sampled walking cycle (Section 3).

``compute_dynamics`` takes a planned ``GaitCycle`` (or anything with its ``time, q, qd,
qdd, phase, model`` fields); ``compute_dynamics_from_arrays`` takes the arrays themselves,
e.g. a trajectory received by a ROS node.  World frame REP 103, SI units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numba
import numpy as np

from heeltoe_planner.gait import MIRRORED_JOINTS
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import RobotModel
from heeltoe_ros.choices import parse_choice

from .contacts import DEFAULT_FRICTION_COEFFICIENT, Split, solution_with_mirrored_step, solve_contacts
from .model_cache import legs_alike, per_model
from .parameters import CONTACT_POINTS, GRAVITY, LINK_NAMES, Method
from .rigid_body import ContactKinematics, LinkKinematics, link_kinematics, motion_terms

_SOLE, _HEEL, _TOE = (CONTACT_POINTS.index(name) for name in ("sole", "heel", "toe"))
_SWING, _FLAT, _HEEL_EDGE = int(FootPhase.SWING), int(FootPhase.FLAT), int(FootPhase.HEEL)


class SampledStates(Protocol):
    """Samples of a planned motion, read-only: ``time (N,)`` s, ``q, qd (N, 9)`` (Eq. 8's
    coordinates: joints, hip_x, hip_z, trunk_pitch; rad, m and per s), ``phase (N, 2)``
    FootPhase per side, and the robot they were planned for."""

    @property
    def time(self) -> np.ndarray: ...
    @property
    def q(self) -> np.ndarray: ...
    @property
    def qd(self) -> np.ndarray: ...
    @property
    def phase(self) -> np.ndarray: ...
    @property
    def model(self) -> RobotModel: ...


class SampledMotion(SampledStates, Protocol):
    """What the dynamics reads from a planned cycle (heeltoe_planner.gait.GaitCycle): the
    states and ``qdd (N, 9)`` per s^2."""

    @property
    def qdd(self) -> np.ndarray: ...


@dataclass(frozen=True)
class DynamicsResult:
    """Inverse dynamics of N samples.

    tau (N, 6) joint torques in JOINT_NAMES order (N m); wrench (N, 2, 3) per side (0 right,
    1 left) the ground reaction (Fx, Fz, My) about the sole point below the ankle, world
    axes (N, N m; an edge contact's My is its force's moment about the sole point; zeros in
    swing); zmp_kinematic (N,) Eq. 15 and zmp_reaction (N,) from the reactions at their
    actual contact points (world x, m); support_interval (N, 2) [min, max] world x of the
    contact points or soles in contact (m); foot_point_height (N, 2, 3) per side the world z
    (m) of its CONTACT_POINTS (sole, heel, toe); phase (N, 2) FootPhase; feasible (N,) and
    reason (N,) ("" when feasible); the split, friction coefficient and derivation method used.
    """

    time: np.ndarray
    tau: np.ndarray
    wrench: np.ndarray
    zmp_kinematic: np.ndarray
    zmp_reaction: np.ndarray
    support_interval: np.ndarray
    foot_point_height: np.ndarray
    phase: np.ndarray
    feasible: np.ndarray
    reason: np.ndarray
    split: Split
    friction_coefficient: float
    method: Method


def compute_dynamics(
    cycle: SampledMotion,
    split: Split = Split.PSEUDOINVERSE,
    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
    method: Method = Method.LAGRANGE,
    with_reaction_zmp: bool = True,
    mirror_steps: bool = False,
) -> DynamicsResult:
    """Torques, ground reactions and ZMPs of a planned cycle (see ``DynamicsResult``);
    ``with_reaction_zmp`` False leaves ``zmp_reaction`` uncomputed (NaN), for a caller that does
    not read it.  ``mirror_steps``: see ``compute_dynamics_from_arrays``."""
    return compute_dynamics_from_arrays(
        cycle.time, cycle.q, cycle.qd, cycle.qdd, cycle.phase, cycle.model, split, friction_coefficient, method,
        with_reaction_zmp, mirror_steps,
    )


def compute_dynamics_from_arrays(
    time: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    phase: np.ndarray,
    model: RobotModel,
    split: Split = Split.PSEUDOINVERSE,
    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
    method: Method = Method.LAGRANGE,
    with_reaction_zmp: bool = True,
    mirror_steps: bool = False,
) -> DynamicsResult:
    """``compute_dynamics`` on plain arrays: time (N,) s, q/qd/qdd (N, 9), phase (N, 2).

    ``mirror_steps``: where the samples are a cycle's two steps, the second the first's with the
    legs swapped and the hip a step length D_c ahead (``mirrored_step_shift``; as planned on a
    robot whose legs are alike: ``heeltoe_planner.gait.with_mirrored_step``), solve the first
    N/2 samples only and mirror the second step's torques, reactions and ZMPs from theirs (the
    same physics one step later: equal to solving every sample, to rounding); other samples
    are all solved."""
    split, method = parse_choice(Split, split, "split"), parse_choice(Method, method, "method")
    q, qd, qdd = (np.asarray(array, dtype=float) for array in (q, qd, qdd))
    phase = np.asarray(phase, dtype=np.int8)
    if phase.shape != (q.shape[0], 2) or qd.shape != q.shape or qdd.shape != q.shape:
        raise ValueError(f"inconsistent shapes: q {q.shape}, qd {qd.shape}, qdd {qdd.shape}, phase {phase.shape}")
    solved = q.shape[0]
    step_shift = mirrored_step_shift(model, q, qd, qdd, phase) if mirror_steps else None
    if step_shift is not None:
        solved //= 2
    kinematics, links, generalized = motion_terms(model, q[:solved], qd[:solved], qdd[:solved], method)
    contacts = solve_contacts(model, phase[:solved], generalized, kinematics, split, friction_coefficient)
    zmp_kinematic = _zmp_of_links(model, links)
    zmp_of_reactions = (reaction_zmp(contacts.wrench, kinematics) if with_reaction_zmp else np.full(solved, np.nan))
    support = support_interval(phase[:solved], kinematics)
    foot_point_height = kinematics.position[..., 1]
    if step_shift is not None:
        contacts = solution_with_mirrored_step(contacts)
        zmp_kinematic, zmp_of_reactions, support, foot_point_height = _with_mirrored_places(
            zmp_kinematic, zmp_of_reactions, support, np.ascontiguousarray(foot_point_height), step_shift)
    return DynamicsResult(
        time=np.asarray(time, dtype=float),
        tau=contacts.tau,
        wrench=contacts.wrench,
        zmp_kinematic=zmp_kinematic,
        zmp_reaction=zmp_of_reactions,
        support_interval=support,
        foot_point_height=foot_point_height,
        phase=phase,
        feasible=contacts.feasible,
        reason=contacts.reason,
        split=split,
        friction_coefficient=friction_coefficient,
        method=method,
    )


@numba.njit(cache=True)
def _with_mirrored_places(zmp_kinematic: np.ndarray, zmp_reaction: np.ndarray, support: np.ndarray,
                          foot_point_height: np.ndarray, step_shift: float
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``compute_dynamics``' world-x results of n samples (ZMPs (n,), support (n, 2)) and the foot
    point heights (n, 2, 3) for 2n samples, sample k + n being sample k one step later: the x
    values ``step_shift`` (m) ahead, the heights with the sides swapped."""
    count = zmp_kinematic.shape[0]
    kinematic, reaction = np.empty(2 * count), np.empty(2 * count)
    interval, height = np.empty((2 * count, 2)), np.empty((2 * count, 2, 3))
    for sample in range(count):
        later = sample + count
        kinematic[sample], kinematic[later] = zmp_kinematic[sample], zmp_kinematic[sample] + step_shift
        reaction[sample], reaction[later] = zmp_reaction[sample], zmp_reaction[sample] + step_shift
        for end in range(2):
            interval[sample, end], interval[later, end] = support[sample, end], support[sample, end] + step_shift
        for side in range(2):
            for point in range(3):
                height[sample, side, point] = foot_point_height[sample, side, point]
                height[later, side, point] = foot_point_height[sample, 1 - side, point]
    return kinematic, reaction, interval, height


_MIRROR_TOLERANCE = 1e-9
"""How far (relative to 1 + |value|) a second step's coordinate may differ from its mirrored
first step's: the planner's mirror copies them exactly, a cycle computed sample by sample
agrees to rounding (~1e-13)."""


def mirrored_step_shift(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                        phase: np.ndarray) -> float | None:
    """The step length D_c (m) if samples q, qd, qdd (N, 9) and phase (N, 2) of ``model`` are a
    cycle's two steps, the second the first with the legs swapped: the legs alike, N even and
    sample k + N/2 sample k with the legs swapped (``heeltoe_planner.gait.MIRRORED_JOINTS``)
    and the hip x D_c ahead, D_c the hip x moved from sample 0 to N/2 (rates and accelerations
    unshifted, the phases' sides swapped), to ``_MIRROR_TOLERANCE``; else None."""
    count = q.shape[0]
    if count < 2 or count % 2 or not legs_alike(model):
        return None
    step_shift = float(q[count // 2, 6] - q[0, 6])
    if not _is_mirrored_step(q, qd, qdd, phase, step_shift, MIRRORED_JOINTS, _MIRROR_TOLERANCE):
        return None
    return step_shift


@numba.njit(cache=True)
def _is_mirrored_step(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, phase: np.ndarray, step_shift: float,
                      mirrored: np.ndarray, tolerance: float) -> bool:
    """Whether sample k + N/2 is sample k with the phases' sides and the coordinates as
    ``mirrored`` (``MIRRORED_JOINTS``) swapped, q's hip x (coordinate 6) ``step_shift`` ahead,
    every coordinate within ``tolerance`` (1 + |value|); NaN never matches."""
    half = q.shape[0] // 2
    for sample in range(half):
        later = sample + half
        if phase[later, 0] != phase[sample, 1] or phase[later, 1] != phase[sample, 0]:
            return False
    unshifted = np.zeros(9)
    shifted = unshifted.copy()
    shifted[6] = step_shift
    return (_is_mirrored(q, mirrored, shifted, tolerance) and _is_mirrored(qd, mirrored, unshifted, tolerance)
            and _is_mirrored(qdd, mirrored, unshifted, tolerance))


@numba.njit(cache=True)
def _is_mirrored(values: np.ndarray, mirrored: np.ndarray, shifts: np.ndarray, tolerance: float) -> bool:
    """``_is_mirrored_step`` of one array (N, 9), coordinate j of the second half being
    coordinate ``mirrored[j]`` of the first plus ``shifts[j]``."""
    half = values.shape[0] // 2
    mismatches = 0
    for sample in range(half):
        for coordinate in range(9):
            expected = values[sample, mirrored[coordinate]] + shifts[coordinate]
            mismatches += not abs(values[sample + half, coordinate] - expected) <= tolerance * (1.0 + abs(expected))
    return mismatches == 0


def kinematic_zmp(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Eq. 15: world x (m) on z = 0 where gravity and inertia of all links have no moment."""
    return _zmp_of_links(model, link_kinematics(model, q, qd, qdd))


def _zmp_of_links(model: RobotModel, links: LinkKinematics) -> np.ndarray:
    """``kinematic_zmp`` from the link kinematics of the samples."""
    mass, inertia = _link_inertia(model)
    zmp = np.empty(links.com.shape[0])
    _kinematic_zmp_kernel(links.com, links.com_acceleration, links.pitch_acceleration, mass, inertia, GRAVITY, zmp)
    return zmp


@per_model
def _link_inertia(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """Mass (kg) and pitch inertia (kg m^2) of each link, in LINK_NAMES order."""
    inertials = [model.trunk] + [link for leg in model.legs for link in (leg.thigh, leg.shank, leg.foot)]
    assert len(inertials) == len(LINK_NAMES)
    return np.array([link.mass for link in inertials]), np.array([link.inertia_yy for link in inertials])


@numba.njit(cache=True, error_model="numpy")  # no vertical force (free fall): inf or NaN, as numpy gives
def _kinematic_zmp_kernel(com: np.ndarray, com_acceleration: np.ndarray, pitch_acceleration: np.ndarray,
                          mass: np.ndarray, inertia: np.ndarray, gravity: float, zmp: np.ndarray) -> None:
    """zmp[n] = sum(x m (a_z + g) - z m a_x - I alpha) / sum(m (a_z + g)) over the links of sample n."""
    for n in range(com.shape[0]):
        moment, vertical_total = 0.0, 0.0
        for link in range(mass.shape[0]):
            vertical = mass[link] * (com_acceleration[n, link, 1] + gravity)
            moment += com[n, link, 0] * vertical - com[n, link, 1] * mass[link] * com_acceleration[n, link, 0] \
                - inertia[link] * pitch_acceleration[n, link]
            vertical_total += vertical
        zmp[n] = moment / vertical_total


def wrench_in_sole_frame(wrench: np.ndarray, foot_pitch: np.ndarray | float) -> np.ndarray:
    """Ground wrenches (..., 3) (Fx, Fz in N, My in N m about the sole point) in world axes ->
    the same wrenches in the ``{side}_sole`` frame, which is turned by the foot pitch (rad,
    broadcast against ``wrench[..., 0]``) about +y; My, along the shared y axis, is unchanged."""
    wrench = np.asarray(wrench, dtype=float)
    cosine, sine = np.cos(foot_pitch), np.sin(foot_pitch)
    fx, fz = wrench[..., 0], wrench[..., 1]
    return np.stack([fx * cosine - fz * sine, fx * sine + fz * cosine, wrench[..., 2]], axis=-1)


def wrench_in_world_frame(wrench: np.ndarray, foot_pitch: np.ndarray | float) -> np.ndarray:
    """The inverse of ``wrench_in_sole_frame``: sole-frame wrenches (..., 3) back to world axes."""
    return wrench_in_sole_frame(wrench, -np.asarray(foot_pitch, dtype=float))


def reaction_zmp(wrench: np.ndarray, kinematics: ContactKinematics) -> np.ndarray:
    """ZMP (world x, m, on z = 0) of the ground wrenches (N, 2, 3) about the sole points.

    The moment about (x, 0) vanishes: sum(Fz x_s - My - z_s Fx) / sum(Fz).  With the sole on
    the ground (z_s = 0) this is Eq. 16; on a heel or toe edge z_s > 0 and the z_s Fx term
    makes it exact (the printed form is not).  NaN where no force holds the robot up.
    """
    zmp = np.empty(wrench.shape[0])
    _reaction_zmp_kernel(np.ascontiguousarray(wrench, dtype=float), np.ascontiguousarray(kinematics.position), _SOLE,
                         zmp)
    return zmp


@numba.njit(cache=True)
def _reaction_zmp_kernel(wrench: np.ndarray, position: np.ndarray, sole: int, zmp: np.ndarray) -> None:
    for n in range(wrench.shape[0]):
        moment, total = 0.0, 0.0
        for side in range(2):
            fx, fz, my = wrench[n, side, 0], wrench[n, side, 1], wrench[n, side, 2]
            moment += fz * position[n, side, sole, 0] - my - position[n, side, sole, 1] * fx
            total += fz
        zmp[n] = moment / total if abs(total) > 0.0 else np.nan


def support_interval(phase: np.ndarray, kinematics: ContactKinematics) -> np.ndarray:
    """(N, 2) [min, max] world x (m) of the soles or edges in contact; NaN with no contact."""
    interval = np.empty((phase.shape[0], 2))
    _support_interval_kernel(np.ascontiguousarray(phase, dtype=np.int8), np.ascontiguousarray(kinematics.position),
                             _HEEL, _TOE, interval)
    return interval


@numba.njit(cache=True)
def _support_interval_kernel(phase: np.ndarray, position: np.ndarray, heel: int, toe: int,
                             interval: np.ndarray) -> None:
    for n in range(phase.shape[0]):
        low, high = np.inf, -np.inf
        for side in range(2):
            foot = phase[n, side]
            if foot == _SWING:
                continue
            heel_x, toe_x = position[n, side, heel, 0], position[n, side, toe, 0]
            if foot == _FLAT:
                low, high = min(low, heel_x, toe_x), max(high, heel_x, toe_x)
            else:
                edge = heel_x if foot == _HEEL_EDGE else toe_x
                low, high = min(low, edge), max(high, edge)
        interval[n, 0] = low if np.isfinite(low) else np.nan
        interval[n, 1] = high if np.isfinite(high) else np.nan
