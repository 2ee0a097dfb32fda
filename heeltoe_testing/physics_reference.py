"""The physics replay computed the straightforward way, as a reference (tests and benchmark only).

heeltoe_dynamics.physics_replay.replay runs the whole walk in one ``mujoco.rollout`` call,
with the joint PD inside MuJoCo's actuators and the ground wrench read by a contact
sensor.  ``stepped_replay`` computes the same simulation by other means: a Python loop
of ``mj_step`` at the replay's timestep, the PD law evaluated in Python on torque-only
actuators (the same MJCF with zero actuator gains: force = ctrl), and the ground wrench
from the constraint force on the planar base's three coordinates, the generalised force
all contacts exert there.  For contact points on the floor that force gives the wrench's
moment about the world y axis, sum(x F_z - z F_x) = o_x F_z - o_z F_x - M_y, from the base
origin o and the hinge moment M_y.  This is the replay as first written, before the
rollout; the benchmark times it as the old implementation.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from heeltoe_dynamics.dynamics import SampledStates
from heeltoe_dynamics.physics_replay import DEFAULT_TIMESTEP, ReplayGains, mjcf_from_model
from heeltoe_planner.robot_model import JOINT_NAMES


@dataclass(frozen=True)
class SteppedReplay:
    """The simulated walk: ``q, qd (N, 9)`` at the plan's samples (Eq. 8 order), and per
    MuJoCo step k the ground wrench the step applied, ``vertical_force (M,)`` (N) and
    ``moment (M,)`` (N m, sum of x F_z - z F_x over the contacts), M = (N - 1) substeps."""

    q: np.ndarray
    qd: np.ndarray
    vertical_force: np.ndarray
    moment: np.ndarray
    substeps: int


def stepped_replay(walk: SampledStates, tau: np.ndarray, gains: ReplayGains | None = None,
                   timestep: float = DEFAULT_TIMESTEP) -> SteppedReplay:
    """Simulate ``walk`` with feedforward ``tau (N, 6)`` step by step to its end (no fall check)."""
    gains = ReplayGains() if gains is None else gains
    torque_only = ReplayGains(kp=0.0, kd=0.0)
    physics = mujoco.MjModel.from_xml_string(mjcf_from_model(walk.model, timestep, gains=torque_only))
    data = mujoco.MjData(physics)
    names = (*JOINT_NAMES, "hip_x", "hip_z", "trunk_pitch")
    joint_ids = [mujoco.mj_name2id(physics, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]
    qpos = np.array([physics.jnt_qposadr[j] for j in joint_ids])
    qvel = np.array([physics.jnt_dofadr[j] for j in joint_ids])
    joints = len(JOINT_NAMES)
    planned_q, planned_qd = np.asarray(walk.q, dtype=float), np.asarray(walk.qd, dtype=float)
    tau = np.asarray(tau, dtype=float)
    time = np.asarray(walk.time, dtype=float)
    substeps = max(round(float(time[1] - time[0]) / timestep), 1)
    count = time.shape[0]
    steps = (count - 1) * substeps
    data.qpos[qpos] = planned_q[0]
    data.qvel[qvel] = planned_qd[0]
    q, qd = np.empty((count, 9)), np.empty((count, 9))
    vertical_force, moment = np.empty(steps), np.empty(steps)
    for step in range(steps):
        sample, within = divmod(step, substeps)
        if within == 0:
            q[sample], qd[sample] = data.qpos[qpos], data.qvel[qvel]
        # The references between two samples, linearly interpolated.
        blend = within / substeps
        following = min(sample + 1, count - 1)
        q_ref = (1.0 - blend) * planned_q[sample, :joints] + blend * planned_q[following, :joints]
        qd_ref = (1.0 - blend) * planned_qd[sample, :joints] + blend * planned_qd[following, :joints]
        feedforward = (1.0 - blend) * tau[sample] + blend * tau[following]
        data.ctrl[:] = (feedforward + gains.kp * (q_ref - data.qpos[qpos[:joints]])
                        + gains.kd * (qd_ref - data.qvel[qvel[:joints]]))
        origin_x, origin_z = data.qpos[qpos[6]], data.qpos[qpos[7]]
        mujoco.mj_step(physics, data)
        # mj_step leaves the constraint force it computed for the state it started from.
        force_x, force_z, hinge_moment = data.qfrc_constraint[qvel[joints:]]
        vertical_force[step] = force_z
        moment[step] = origin_x * force_z - origin_z * force_x - hinge_moment
    q[-1], qd[-1] = data.qpos[qpos], data.qvel[qvel]
    return SteppedReplay(q, qd, vertical_force, moment, substeps)
