"""The per-sample maths of a planned gait, as elementwise functions of plain numbers.

Every function here takes floats or numpy arrays of one common (broadcastable) shape and
uses only arithmetic and numpy ufuncs, so the same source serves two callers: the planner
calls it on whole arrays of samples (one vectorised numpy pass), and the optimiser's
evaluation path compiles it with numba and calls it sample by sample inside one loop
(``heeltoe_dynamics.compiled_planning``).  There is one implementation of the maths and
nothing here imports numba.
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np

Value: TypeAlias = Any
"""A float, or a numpy array of samples (all arguments of one call broadcast together)."""


def polynomial_derivatives(c0: Value, c1: Value, c2: Value, c3: Value, c4: Value, c5: Value,
                           local: Value) -> tuple[Value, Value, Value]:
    """Value, first and second derivative of c0 + c1 s + ... + c5 s^5 at s = ``local`` (Horner)."""
    value, first, second = c5, 0.0 * local, 0.0 * local
    for coefficient in (c4, c3, c2, c1, c0):
        second = second * local + first
        first = first * local + value
        value = value * local + coefficient
    return value, first, 2.0 * second


def periodic_time(time: Value, start: float, period: float) -> Value:
    """``time`` (s) moved by whole periods into [start, start + period)."""
    return time - period * np.floor((time - start) / period)


def foot_clock(time: Value, side: Value, step_period: float, step_length: float) -> tuple[Value, Value]:
    """(time within the right foot's cycle [0, 2*T_c) (s), forward x offset (m)) of foot
    ``side`` (0 right, 1 left) at ``time`` (s).

    The right foot starts its cycle at t = 0 at x = 0; the left is the same motion delayed
    by T_c = ``step_period`` and shifted by D_c = ``step_length``; every cycle advances 2*D_c.
    """
    period = 2.0 * step_period
    shifted = time - side * step_period
    cycles = np.floor(shifted / period)
    return shifted - cycles * period, side * step_length + cycles * (2.0 * step_length)


def rotated_with_derivative(x: Value, z: Value, pitch: Value) -> tuple[Value, Value, Value, Value]:
    """World (x, z) of the link-frame vector (``x``, ``z``) (m) on a link at ``pitch`` (rad),
    R(pitch) (x, z) = (x cos + z sin, -x sin + z cos), then its derivative in pitch (m/rad),
    sharing one cos and sin; the second derivative is minus the first pair."""
    cosine, sine = np.cos(pitch), np.sin(pitch)
    return x * cosine + z * sine, -x * sine + z * cosine, -x * sine + z * cosine, -x * cosine - z * sine


def rolling_ankle(contact_x: Value, contact_z: Value, offset_x: Value, offset_z: Value, pitch: Value,
                  rate: Value, acceleration: Value) -> tuple[Value, Value, Value, Value, Value, Value]:
    """Ankle (x, z, x', z', x'', z'') of a foot pivoting on the ground point ``contact`` (m),
    which sits at ``offset`` (m) in the foot frame: ankle = contact - R(q_f) offset for the
    foot pitch q_f = ``pitch`` (rad) and its ``rate`` and ``acceleration``."""
    rotated_x, rotated_z, turned_x, turned_z = rotated_with_derivative(offset_x, offset_z, pitch)
    rate_squared = rate * rate
    return (contact_x - rotated_x, contact_z - rotated_z, -turned_x * rate, -turned_z * rate,
            rotated_x * rate_squared - turned_x * acceleration, rotated_z * rate_squared - turned_z * acceleration)


def leg_joints(hip_x: Value, hip_z: Value, relative: tuple[Value, Value, Value, Value, Value, Value],
               foot: tuple[Value, Value, Value], thigh: Value, shank: Value, thigh_offset: Value,
               shank_offset: Value, min_knee_angle: float) -> tuple[Value, ...]:
    """Joint motion putting a leg's ankle joint where ``relative`` says from its hip joint (Eq. 6-7).

    ``hip_x, hip_z``: world hip joint (m); ``relative``: hip joint to ankle joint (x, z,
    x', z', x'', z'') (m, s); ``foot``: foot pitch, rate, acceleration (rad, s); ``thigh``,
    ``shank`` lengths (m) and offset angles delta (rad, ``inverse_kinematics.offset_angle``).
    Returns the hip, knee and ankle angles, their rates, their accelerations (rad, s), the
    world knee x, z (m) and the shortfalls: overreach, underreach (m) and how far the knee
    angle falls below ``min_knee_angle`` (rad), each positive where the leg fails.

    A link with pitch phi points from its joint to its child along u(phi + delta),
    u(a) = (-sin a, -cos a); the hip-ankle distance fixes the knee bend, the knee goes
    ahead of the hip-ankle line (q_k > 0); rates and accelerations come from the 2x2
    velocity Jacobian of the thigh-shank chain, solved exactly.  The trunk is upright.
    """
    dx, dz, velocity_x, velocity_z, acceleration_x, acceleration_z = relative
    distance = np.hypot(dx, dz)
    cos_bend = np.minimum(np.maximum((distance * distance - thigh * thigh - shank * shank) / (2.0 * thigh * shank),
                                     -1.0), 1.0)
    sin_bend = np.sqrt(1.0 - cos_bend * cos_bend)
    bend = np.arctan2(sin_bend, cos_bend)
    # The hip-ankle line has direction u(line) = (dx, dz)/distance; the thigh turns back from
    # it by psi, with cos psi = (thigh + shank cos bend)/distance.
    sin_line, cos_line = -dx / distance, -dz / distance
    cos_psi = (thigh + shank * cos_bend) / distance
    sin_psi = shank * sin_bend / distance
    cos1 = cos_line * cos_psi + sin_line * sin_psi
    sin1 = sin_line * cos_psi - cos_line * sin_psi
    cos2 = cos1 * cos_bend - sin1 * sin_bend
    sin2 = sin1 * cos_bend + cos1 * sin_bend
    thigh_line = np.arctan2(sin1, cos1)
    # Jacobian columns thigh*u'(thigh_line), shank*u'(shank_line) with u'(a) = (-cos a, sin a).
    j11, j21 = -thigh * cos1, thigh * sin1
    j12, j22 = -shank * cos2, shank * sin2
    inverse_determinant = -1.0 / (thigh * shank * sin_bend)
    thigh_rate = (velocity_x * j22 - velocity_z * j12) * inverse_determinant
    shank_rate = (j11 * velocity_z - j21 * velocity_x) * inverse_determinant
    # d'' = J w' - thigh*u(thigh_line) w1^2 - shank*u(shank_line) w2^2.
    thigh_centripetal, shank_centripetal = thigh * thigh_rate * thigh_rate, shank * shank_rate * shank_rate
    free_x = acceleration_x - sin1 * thigh_centripetal - sin2 * shank_centripetal
    free_z = acceleration_z - cos1 * thigh_centripetal - cos2 * shank_centripetal
    thigh_acceleration = (free_x * j22 - free_z * j12) * inverse_determinant
    shank_acceleration = (j11 * free_z - j21 * free_x) * inverse_determinant
    thigh_pitch = thigh_line - thigh_offset
    shank_pitch = thigh_line + bend - shank_offset
    return (
        thigh_pitch, shank_pitch - thigh_pitch, foot[0] - shank_pitch,
        thigh_rate, shank_rate - thigh_rate, foot[1] - shank_rate,
        thigh_acceleration, shank_acceleration - thigh_acceleration, foot[2] - shank_acceleration,
        hip_x - thigh * sin1, hip_z - thigh * cos1,
        distance - (thigh + shank), np.abs(thigh - shank) - distance,
        min_knee_angle - (bend - (shank_offset - thigh_offset)),
    )
