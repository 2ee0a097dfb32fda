"""Numeric rigid-body dynamics and kinematics of the planar biped, vectorised over samples.

Every function takes coordinates in Eq. 8 order as (N, 9) arrays (a single (9,) state is
accepted and returns arrays with a leading axis of 1) and evaluates the generated code of
``codegen`` with the robot's numbers.  World frame REP 103 (x forward, z up), SI units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, cast

import numpy as np

from heeltoe_planner.robot_model import RobotModel
from heeltoe_ros.choices import parse_choice

from .codegen import load_generated
from .model_cache import per_model
from .parameters import Method, parameter_vector

_parameters = per_model(parameter_vector)
"""The model's parameter vector, built once per model (the generated kernels only read it)."""


class _GeneratedDynamics(Protocol):
    """What ``codegen`` generates for one derivation method: (N, 9) coordinates and the
    parameter vector in, (N, 9, 9) or (N, 9) float arrays out."""

    def mass_matrix(self, q: np.ndarray, p: np.ndarray) -> np.ndarray: ...
    def bias_forces(self, q: np.ndarray, qd: np.ndarray, p: np.ndarray) -> np.ndarray: ...
    def gravity_forces(self, q: np.ndarray, p: np.ndarray) -> np.ndarray: ...
    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, p: np.ndarray) -> np.ndarray: ...


def _dynamics(method: Method) -> _GeneratedDynamics:
    method = parse_choice(Method, method, "method")
    # A module made at run time: mypy cannot see its functions, the Protocol names them.
    return cast(_GeneratedDynamics, load_generated(f"dynamics_{method}"))


def _samples(array: np.ndarray) -> np.ndarray:
    array = np.asarray(array, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 9:
        raise ValueError(f"expected (N, 9) coordinates, got shape {array.shape}")
    return array


def mass_matrix(model: RobotModel, q: np.ndarray, method: Method = Method.LAGRANGE) -> np.ndarray:
    """M(q): (N, 9, 9) generalised inertia (kg, kg m, kg m^2)."""
    return _dynamics(method).mass_matrix(_samples(q), _parameters(model))


def bias_forces(model: RobotModel, q: np.ndarray, qd: np.ndarray, method: Method = Method.LAGRANGE) -> np.ndarray:
    """C(q, qd) + G(q): (N, 9) Coriolis, centrifugal and gravity terms (N, N m)."""
    return _dynamics(method).bias_forces(_samples(q), _samples(qd), _parameters(model))


def gravity_forces(model: RobotModel, q: np.ndarray, method: Method = Method.LAGRANGE) -> np.ndarray:
    """G(q): (N, 9) generalised gravity forces (N, N m)."""
    return _dynamics(method).gravity_forces(_samples(q), _parameters(model))


def coriolis_forces(model: RobotModel, q: np.ndarray, qd: np.ndarray, method: Method = Method.LAGRANGE) -> np.ndarray:
    """C(q, qd): (N, 9) Coriolis and centrifugal terms (N, N m)."""
    coriolis: np.ndarray = bias_forces(model, q, qd, method) - gravity_forces(model, q, method)
    return coriolis


def inverse_dynamics(
    model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, method: Method = Method.LAGRANGE
) -> np.ndarray:
    """M(q) qdd + C(q, qd) + G(q): (N, 9) generalised forces Q of Eq. 9 (N, N m)."""
    return _dynamics(method).inverse_dynamics(_samples(q), _samples(qd), _samples(qdd), _parameters(model))


@dataclass(frozen=True)
class ContactKinematics:
    """Foot points (sole, heel, toe; see ``parameters.CONTACT_POINTS``) per side (right, left).

    position (N, 2, 3, 2) world x, z (m); jacobian (N, 2, 3, 2, 9) d position / d q;
    jdot_qd (N, 2, 3, 2) the velocity-product acceleration Jdot qd (m/s^2), None from
    ``motion_terms`` (the dynamics does not need it); pitch (N, 2) foot pitch (rad) and
    pitch_jacobian (N, 2, 9).
    """

    position: np.ndarray
    jacobian: np.ndarray
    jdot_qd: np.ndarray | None
    pitch: np.ndarray
    pitch_jacobian: np.ndarray


def contact_kinematics(model: RobotModel, q: np.ndarray, qd: np.ndarray) -> ContactKinematics:
    """Positions, Jacobians and Jdot qd of each foot's sole, heel and toe points, and the foot pitches."""
    generated = load_generated("kinematics")
    return ContactKinematics(*generated.contact_kinematics(_samples(q), _samples(qd), _parameters(model)))


@dataclass(frozen=True)
class LinkKinematics:
    """Per link (``parameters.LINK_NAMES``): CoM (N, 7, 2) and its acceleration (N, 7, 2) in
    world x, z (m, m/s^2); absolute pitch (N, 7) (rad) and pitch acceleration (N, 7) (rad/s^2)."""

    com: np.ndarray
    com_acceleration: np.ndarray
    pitch: np.ndarray
    pitch_acceleration: np.ndarray


def link_kinematics(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> LinkKinematics:
    """Link CoM positions and accelerations and link pitch accelerations (for Eq. 15)."""
    generated = load_generated("kinematics")
    return LinkKinematics(
        *generated.link_kinematics(_samples(q), _samples(qd), _samples(qdd), _parameters(model))
    )


def motion_terms(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                 method: Method = Method.LAGRANGE) -> tuple[ContactKinematics, LinkKinematics, np.ndarray]:
    """``contact_kinematics`` (without jdot_qd), ``link_kinematics`` and ``inverse_dynamics`` of
    the same samples in one generated pass (``codegen.EVALUATION_PARTS``): the same numbers,
    the angles' sines and cosines computed once for all three."""
    method = parse_choice(Method, method, "method")
    generated = load_generated(f"evaluation_{method}")
    (position, jacobian, pitch, pitch_jacobian, com, com_acceleration, link_pitch, pitch_acceleration,
     forces) = generated.motion_terms(_samples(q), _samples(qd), _samples(qdd), _parameters(model))
    return (ContactKinematics(position, jacobian, None, pitch, pitch_jacobian),
            LinkKinematics(com, com_acceleration, link_pitch, pitch_acceleration), forces)
