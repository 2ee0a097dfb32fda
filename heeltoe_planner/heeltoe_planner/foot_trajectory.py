"""Foot trajectories of Section 2.1: pitch q_f (Eq. 1) and ankle x, z (Eq. 2-3).

Times are those of the right foot, which starts the cycle flat at x = 0 as the rear
foot of a double support: flat on [0, T_dm2], rolling on its toe on [T_dm2, T_d],
swinging on [T_d, T_c], rolling on its heel on [T_c, T_c + T_dm1] and flat at
x = 2*D_c on [T_c + T_dm1, 2*T_c].  The left foot is the same motion delayed by T_c and
shifted forward by D_c (``sample_kernels.foot_clock``).  While the foot rolls, its ankle follows from q_f by rigid
rotation about the fixed contact edge, so the contact point neither slides nor sinks.

The paper fixes the knots and asks for "appropriate spline curves" with continuous speed
and acceleration, leaving the kind of curve open; ``FootInterpolation`` selects it (the
default is the planner's original choice), every option C2 through the same knots.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import Leg
from heeltoe_planner.sample_kernels import rolling_ankle
from heeltoe_planner.splines import (
    PiecewisePolynomial,
    SystemSolver,
    clamped_spline,
    concatenate,
    constant,
    evaluate_curves,
    quintic_hermite,
    shape_preserving_rates,
    solve_system,
)

PHASE_ORDER = np.array(
    [FootPhase.FLAT, FootPhase.TOE, FootPhase.SWING, FootPhase.HEEL, FootPhase.FLAT], dtype=np.int8
)
"""The FootPhase of each phase of ``FootTrajectory.phase_starts``."""
SWING_PHASE, FIRST_HEEL_PHASE = 2, 3
"""The swing's phase; the phases from FIRST_HEEL_PHASE on pivot on the heel, the earlier on the toe."""


@dataclass(frozen=True, eq=False)
class FootMotion:
    """``state`` (3, 3, N): [position, velocity, acceleration] x [ankle x, ankle z, foot
    pitch] in world (m, rad, per s, per s^2); ``phase`` (N,) int8 FootPhase."""

    state: np.ndarray
    phase: np.ndarray


class PitchInterpolation(Enum):
    """How the foot pitch q_f passes its knots (T_dm2, T_d, T_d + T_sm, T_c, T_c + T_dm1)."""

    CLAMPED = "clamped"
    """One C2 spline, cubic inside, quartic end pieces, rate and acceleration 0 at both ends (default)."""
    REST_QUINTIC = "rest-quintic"
    """A quintic per interval with rate and acceleration 0 at every knot: each knot pitch is a
    pose the foot passes at rest, and q_f moves monotonically (10s^3 - 15s^4 + 6s^5) between knots."""
    SHAPE_PRESERVING = "shape-preserving"
    """A quintic per interval with PCHIP (Fritsch-Butland) knot rates and zero knot
    accelerations: rate 0 at local extremes such as q_fb and -q_ff, the harmonic mean of the
    chord slopes where the knots run monotonically (e.g. through q_fm in swing)."""


class SwingInterpolation(Enum):
    """How the swing ankle (x, z) passes lift-off, the mid-swing knot (x_am, L_an + z_am) and heel strike."""

    CLAMPED = "clamped"
    """One C2 spline (quartic halves) matching the rolling foot's rate and acceleration at both ends (default)."""
    APEX_QUINTIC = "apex-quintic"
    """A quintic per half with the same ends; at the mid knot the ankle moves at the mean swing
    speed in x, with zero vertical rate (z_am read as the top of the swing) and zero acceleration."""


@dataclass(frozen=True)
class FootInterpolation:
    """The curves between the paper's foot knots; the default is the planner's original one."""

    pitch: PitchInterpolation = PitchInterpolation.CLAMPED
    swing: SwingInterpolation = SwingInterpolation.CLAMPED


def _pitch_curve(knots: list[float], values: list[float], kind: PitchInterpolation, solver: SystemSolver
                 ) -> PiecewisePolynomial:
    """q_f (rad) through ``values`` at ``knots`` (s), at rest (rate, acceleration 0) at both ends
    (a clamped spline's system solved by ``solver``)."""
    if kind is PitchInterpolation.CLAMPED:
        return clamped_spline(knots, values, (0.0, 0.0), (0.0, 0.0), solver)
    rates = np.zeros(len(knots)) if kind is PitchInterpolation.REST_QUINTIC else shape_preserving_rates(knots, values)
    return quintic_hermite(knots, np.array(values), rates, np.zeros(len(knots)))


def _swing_curve(
    knots: list[float], lift_off: tuple[float, ...], mid: tuple[float, float],
    strike: tuple[float, ...], kind: SwingInterpolation, solver: SystemSolver,
) -> PiecewisePolynomial:
    """Swing ankle (x, z) over ``knots`` = [T_d, T_d + T_sm, T_c] (s), joining the rolling
    states ``lift_off`` and ``strike`` (x, z, x', z', x'', z'') to C2 (a clamped spline's
    system solved by ``solver``)."""
    if kind is SwingInterpolation.CLAMPED:
        return clamped_spline(knots, np.array([lift_off[:2], mid, strike[:2]], dtype=float), lift_off[2:], strike[2:],
                              solver)
    mean_speed = (float(strike[0]) - float(lift_off[0])) / (knots[2] - knots[0])
    values = np.array([lift_off[:2], mid, strike[:2]], dtype=float)
    rates = np.array([lift_off[2:4], (mean_speed, 0.0), strike[2:4]], dtype=float)
    accelerations = np.array([lift_off[4:], (0.0, 0.0), strike[4:]], dtype=float)
    return quintic_hermite(knots, values, rates, accelerations)


def _rolling_ankle(contact: tuple[float, float], offset: tuple[float, float], pitch: float, rate: float,
                  acceleration: float) -> tuple[float, ...]:
    """Ankle (x, z, x', z', x'', z'') of a foot pivoting on the ground point ``contact`` (m)
    at foot pitch ``pitch`` (rad) and its rate and acceleration (see ``rolling_ankle``)."""
    return tuple(float(value) for value in rolling_ankle(*contact, *offset, pitch, rate, acceleration))


def foot_knots(params: GaitParameters) -> tuple[list[float], list[float], list[float], list[float]]:
    """The right foot's knots (s): where its phases of ``PHASE_ORDER`` start; the rolling pitch's
    knots T_dm2, T_d, T_d + T_sm, T_c, T_c + T_dm1 and values 0, q_fb, q_fm, -q_ff, 0 (rad), a knot
    that does not come after the one before (a roll left out) dropped; the swing's knots T_d,
    T_d + T_sm, T_c.  The pitch is 0 before the first rolling knot and after the last."""
    step = params.step_period
    double = params.double_support_time
    toe_roll_start = params.toe_roll_start_time
    heel_roll_end = step + params.heel_roll_time
    swing_mid = double + params.swing_mid_time
    knots = [toe_roll_start, double, swing_mid, step, heel_roll_end]
    values = [0.0, params.q_fb, params.q_fm, -params.q_ff, 0.0]
    keep = [0] + [i for i in range(1, 5) if knots[i] > knots[i - 1]]
    return ([0.0, toe_roll_start, double, step, heel_roll_end], [knots[i] for i in keep], [values[i] for i in keep],
            [double, swing_mid, step])


def foot_contacts(params: GaitParameters, leg: Leg) -> tuple[tuple[float, float], tuple[float, float]]:
    """The ground points (x, z) (m) the foot pivots on: its toe while flat at ankle x = 0 and
    rolling off, its heel at heel strike (the ankle at x = 2*D_c once flat)."""
    return (leg.toe[0], 0.0), (2.0 * params.step_length + leg.heel[0], 0.0)


class FootTrajectory:
    """One foot's continuous motion over the right foot's cycle [0, 2*T_c) (see ``sample_kernels.foot_clock``);
    ``solver`` solves the clamped splines' linear systems (``splines.SystemSolver``)."""

    def __init__(self, params: GaitParameters, leg: Leg, interpolation: FootInterpolation = FootInterpolation(),
                 solver: SystemSolver = solve_system) -> None:
        phase_starts, pitch_knots, pitch_values, swing_knots = foot_knots(params)
        self.phase_starts = np.array(phase_starts)
        rolling_pitch = _pitch_curve(pitch_knots, pitch_values, interpolation.pitch, solver)
        self.pitch: PiecewisePolynomial = concatenate(
            [constant(0.0, pitch_knots[0], 0.0), rolling_pitch, constant(pitch_knots[-1], params.cycle_period, 0.0)]
        )
        """q_f over [0, 2*T_c] (rad): Eq. 1 with q_f(T_d) = +q_fb, q_f(T_c) = -q_ff."""
        self.toe_contact, self.heel_contact = foot_contacts(params, leg)
        """Toe point on the ground while the foot is flat at ankle x = 0, then rolls; heel point at
        heel strike, the ankle at x = 2*D_c once flat (m)."""

        double, step = swing_knots[0], swing_knots[-1]
        lift_off = _rolling_ankle(self.toe_contact, leg.toe, *self.pitch.derivatives_at(double)[:, 0])
        strike = _rolling_ankle(self.heel_contact, leg.heel, *self.pitch.derivatives_at(step)[:, 0])
        mid_values = (params.swing_mid_x, leg.ankle_height + params.swing_height)
        self.swing = _swing_curve(swing_knots, lift_off, mid_values, strike, interpolation.swing,
                                  solver)
        """Swing ankle (x, z) over [T_d, T_c] (m), matching the rolling motion to C2 at both ends."""
        self.pivots = np.array([[*self.toe_contact, *leg.toe], [*self.heel_contact, *leg.heel]])
        """Toe and heel pivots (2, 4): ground contact x, z and its foot-frame offset x, z (m)."""

    def evaluate(self, local: np.ndarray, x_offset: np.ndarray) -> FootMotion:
        """Ankle pose, its derivatives and phase at cycle times ``local`` (s, any order; see
        ``sample_kernels.foot_clock``), shifted forward by ``x_offset`` (m)."""
        return evaluate_feet([self], [np.asarray(local, dtype=float)], [x_offset])


def evaluate_feet(feet: Sequence[FootTrajectory], local: Sequence[np.ndarray],
                  x_offset: Sequence[np.ndarray]) -> FootMotion:
    """Each foot trajectory at its own float cycle times ``local`` and shifts ``x_offset``, in
    one numpy pass: as ``FootTrajectory.evaluate`` gives each, the samples one after another."""
    phases = [np.searchsorted(foot.phase_starts, at, side="right") - 1 for foot, at in zip(feet, local)]
    pivots = [foot.pivots[(phase >= FIRST_HEEL_PHASE).astype(np.intp)] for foot, phase in zip(feet, phases)]
    if len(feet) > 1:
        phases, pivots, x_offset = [np.concatenate(phases)], [np.concatenate(pivots)], [np.concatenate(x_offset)]
    phase = phases[0]
    pitch = evaluate_curves([foot.pitch for foot in feet], local)[:, 0]
    rolling = np.array(rolling_ankle(*pivots[0].T, *pitch)).reshape(3, 2, -1)  # pivots (N, 4)
    state = np.empty((3, 3, phase.shape[0]))
    state[:, :2] = np.where(phase == SWING_PHASE, evaluate_curves([foot.swing for foot in feet], local), rolling)
    state[:, 2] = pitch
    state[0, 0] += x_offset[0]
    return FootMotion(state=state, phase=PHASE_ORDER[phase])
