"""Physics-engine check of a complete walk: replay it in MuJoCo and judge what happens.

The MuJoCo model is generated from the same ``RobotModel`` (read from the URDF) that the
planner and the dynamics use; there is no second robot description.  It is planar: the
trunk carries slide-x, slide-z and hinge-y joints (``hip_x``, ``hip_z``,
``trunk_pitch`` of Eq. 8, world frame, the hinge at the hip joint), each leg three
hinges about +y with the URDF's masses, centres of mass and I_yy (I_xx = I_zz = I_yy, as
the URDF states them), and each foot two small contact spheres whose lowest points are
its heel and toe points, on a ground plane z = 0.  Only feet touch the ground.

Each joint is driven by the pattern's own torque as feedforward plus a joint PD on the
planned angles and rates (``ReplayGains``).  The gains are low: without the feedforward,
PD alone lets the robot fall (see ``ReplayGains``), so a pattern
passes only if its own dynamics are right and its ZMP stays in the support.

The PD lives in MuJoCo's actuators (general actuators, force = ctrl - kp q - kd qd, so
the open-loop control ctrl = tau_ff + kp q_ref + kd qd_ref gives exactly the PD law), and
the whole walk is one ``mujoco.rollout`` call: the simulation runs in C, without a Python
step loop.  The force plate is a MuJoCo contact sensor reducing all the robot's contacts
with the floor to their net wrench.  The replay runs to the end of the walk; what happens
after the first fallen sample is not judged.

Recorded against the plan: fell or not (and when), forward drift of the hip at the end,
trunk pitch, each foot's pitch while it should stand flat (tipping), and the centre of
pressure of the measured ground forces, low-pass filtered as a force plate's signal is,
against the planned ZMP.  ``PhysicsCheckLimits`` turns these into a verdict.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np

from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import JOINT_NAMES, SIDES, LinkInertial, RobotModel

from .contacts import DEFAULT_FRICTION_COEFFICIENT
from .dynamics import SampledStates
from .parameters import GRAVITY

DEFAULT_TIMESTEP = 5e-4
"""MuJoCo step (s): 10 steps per 200 Hz pattern sample; stable with the contact stiffness below."""
CONTACT_RADIUS = 0.005
"""Radius of the heel and toe contact spheres (m): small against the 0.262 m foot, so a
rolling foot pivots within 5 mm of its planned edge."""
CONTACT_TIME_CONSTANT = 0.005
"""MuJoCo contact solref time constant (s): a stiff floor (a few mm of penetration under
the robot's weight) that a 0.5 ms step still resolves (needs >= 2 steps)."""
FORCE_PLATE_CUTOFF = 20.0
"""Low-pass cutoff of the measured ground forces (Hz), 2nd-order Butterworth, zero phase:
the usual force-plate filtering of gait analysis (10-20 Hz) at its upper end, so the CoP
keeps the step-to-step dynamics and loses the contact solver's chatter."""
FORCE_PLATE_SENSOR = "force_plate"
"""Name of the MuJoCo contact sensor that reads the net wrench of the floor on the robot:
force (N), torque (N m) about the force-weighted centroid of the contacts, that centroid
(m), all in the world frame."""
LOADED_FRACTION = 0.2
"""CoP compared with the ZMP only where the filtered vertical force exceeds this share of
the robot's weight (a CoP of an almost unloaded robot is noise)."""


@dataclass(frozen=True)
class ReplayGains:
    """Joint PD gains of the replay: tau = tau_ff + kp (q_ref - q) + kd (qd_ref - qd).

    kp 600 N m/rad: the stance knee and ankle of the Table 3 gait need 60-80 N m against
    gravity, so PD alone leaves them about 0.1 rad off; without the feedforward the Table 3
    walk falls at 3.6 s (tested), while with the pattern's feedforward the PD only corrects
    small errors.  kd 30 N m s/rad (kd/kp = 50 ms) damps the heel-strike transients.
    Measured (3-cycle walks, kd = kp / 20), on both sides: with feedforward, heel strikes
    excite tracking errors that grow step by step when kp is too low: the Table 3 walk at
    1 km/h fails at 240; of the 12 realisable optima of docs/reproduction/realisable (0.5-1.75
    km/h) 3 fail at 400 (CoP-ZMP RMS 41-139 mm, errors growing over the cycles) and all pass
    at 600, as do small-GA optima at 1 km/h that failed at 400; without feedforward, kp 600 falls, while from
    kp 1000 PD alone keeps the Table 3 walk standing (it then fails on drift and CoP only).
    600 is the middle of that window.
    """

    kp: float = 600.0
    """N m/rad"""
    kd: float = 30.0
    """N m s/rad"""


@dataclass(frozen=True)
class PhysicsCheckLimits:
    """When a replay passes (SI units; reasons in each field's docstring)."""

    max_drift: float = 0.10
    """|hip x at the end - planned| (m): a quarter of Table 3's 0.4 m step."""
    max_trunk_pitch: float = math.radians(10.0)
    """|trunk pitch| (rad): the plan keeps the trunk upright; 10 deg is a stumble."""
    max_foot_tipping: float = math.radians(5.0)
    """|foot pitch| while the plan has the foot flat (rad): 5 deg lifts an edge of the
    0.262 m foot by ~20 mm, a foot that has tipped rather than settled."""
    max_cop_zmp_rms: float = 0.04
    """RMS of filtered CoP - planned ZMP (m) over loaded samples: 40 mm, a sixth of the foot."""
    fall_height: float = 0.2
    """The robot has fallen once the hip is this far below its planned height (m)..."""
    fall_pitch: float = math.radians(45.0)
    """...or the trunk pitches beyond this (rad)."""


@dataclass(frozen=True)
class PhysicsVerdict:
    """Result of a physics replay (SI units: m, rad, s)."""

    passed: bool
    reason: str
    """'' when passed, else every failed criterion with its figure, the worst first."""
    fell: bool
    fall_time: float | None
    drift: float
    """Hip x at the end of the replay minus the planned hip x then (m)."""
    max_trunk_pitch: float
    max_foot_tipping: tuple[float, float]
    """Right, left: largest |foot pitch| while planned FLAT (rad)."""
    cop_zmp_rms: float
    cop_zmp_max: float
    simulated_time: float
    gains: ReplayGains = field(default_factory=ReplayGains)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready figures (degrees are not used: rad, m, s)."""
        return asdict(self)

    def summary(self) -> str:
        """One human-readable line, degrees and mm at this edge."""
        head = "PASSED" if self.passed else f"FAILED ({self.reason})"
        return (
            f"{head}: drift {1000 * self.drift:+.1f} mm, max trunk pitch {math.degrees(self.max_trunk_pitch):.2f} deg, "
            f"foot tipping R {math.degrees(self.max_foot_tipping[0]):.2f} / L {math.degrees(self.max_foot_tipping[1]):.2f} deg, "
            f"CoP-ZMP RMS {1000 * self.cop_zmp_rms:.1f} mm (max {1000 * self.cop_zmp_max:.1f} mm), "
            f"simulated {self.simulated_time:.2f} s" + (f", fell at {self.fall_time:.2f} s" if self.fell else "")
        )


@dataclass(frozen=True, eq=False)
class PhysicsReplay:
    """The simulated walk at the plan's sample times: ``q, qd (N, 9)`` Eq. 8 order,
    ``cop (N,)`` filtered CoP x (m; NaN where unloaded), ``vertical_force (N,)`` filtered
    total Fz (N), ``planned_zmp (N,)``, and the ``verdict``."""

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    cop: np.ndarray
    vertical_force: np.ndarray
    planned_zmp: np.ndarray
    verdict: PhysicsVerdict


def _inertial_xml(link: LinkInertial) -> str:
    inertia = link.inertia_yy
    return (
        f'<inertial pos="{link.com[0]!r} 0 {link.com[1]!r}" mass="{link.mass!r}" '
        f'diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>'
    )


def mjcf_from_model(model: RobotModel, timestep: float = DEFAULT_TIMESTEP,
                    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
                    gains: ReplayGains | None = None) -> str:
    """The planar MuJoCo model (MJCF text) of ``model`` (see the module docstring).

    Each joint's actuator applies ctrl - kp q - kd qd (N m; ``gains``, default ReplayGains()),
    the force plate sensor ``FORCE_PLATE_SENSOR`` reads the net ground wrench on the robot.
    """
    gains = ReplayGains() if gains is None else gains

    def hinge(name: str) -> str:
        return f'<joint name="{name}" type="hinge" axis="0 1 0"/>'

    legs = []
    for side, leg in zip(SIDES, model.legs):
        spheres = "".join(
            f'<geom name="{side}_{point}" type="sphere" size="{CONTACT_RADIUS!r}" '
            f'pos="{getattr(leg, point)[0]!r} 0 {getattr(leg, point)[1] + CONTACT_RADIUS!r}" '
            f'contype="1" conaffinity="0" condim="3" friction="{friction_coefficient!r} 0 0"/>'
            for point in ("heel", "toe")
        )
        legs.append(
            f'<body name="{side}_thigh" pos="{leg.hip[0]!r} 0 {leg.hip[1]!r}">{hinge(f"{side}_hip_pitch")}'
            f"{_inertial_xml(leg.thigh)}"
            f'<body name="{side}_shank" pos="{leg.knee[0]!r} 0 {leg.knee[1]!r}">{hinge(f"{side}_knee_pitch")}'
            f"{_inertial_xml(leg.shank)}"
            f'<body name="{side}_foot" pos="{leg.ankle[0]!r} 0 {leg.ankle[1]!r}">{hinge(f"{side}_ankle_pitch")}'
            f"{_inertial_xml(leg.foot)}{spheres}</body></body></body>"
        )
    actuators = "".join(
        f'<general name="{name}" joint="{name}" gear="1" gainprm="1" biastype="affine" '
        f'biasprm="0 {-gains.kp!r} {-gains.kd!r}"/>'
        for name in JOINT_NAMES
    )
    force_plate = (f'<contact name="{FORCE_PLATE_SENSOR}" geom1="floor" subtree2="trunk" '
                   'data="force torque pos" reduce="netforce"/>')
    return (
        f'<mujoco model="{model.name}_planar">'
        '<compiler angle="radian" inertiafromgeom="false"/>'
        f'<option timestep="{timestep!r}" gravity="0 0 {-GRAVITY!r}" integrator="Euler"/>'
        "<worldbody>"
        f'<geom name="floor" type="plane" size="100 1 0.1" contype="0" conaffinity="1" '
        f'friction="{friction_coefficient!r} 0 0" solref="{CONTACT_TIME_CONSTANT!r} 1"/>'
        '<body name="trunk" pos="0 0 0">'
        '<joint name="hip_x" type="slide" axis="1 0 0"/>'
        '<joint name="hip_z" type="slide" axis="0 0 1"/>'
        '<joint name="trunk_pitch" type="hinge" axis="0 1 0"/>'
        f"{_inertial_xml(model.trunk)}{''.join(legs)}</body>"
        f"</worldbody><actuator>{actuators}</actuator><sensor>{force_plate}</sensor></mujoco>"
    )


class _Coordinates:
    """Index maps between Eq. 8's q (joints, then hip_x, hip_z, trunk_pitch) and MuJoCo's
    qpos/qvel, and into a rollout's state vector (mjSTATE_FULLPHYSICS: time, qpos, qvel, ...)."""

    def __init__(self, physics: mujoco.MjModel) -> None:
        names = (*JOINT_NAMES, "hip_x", "hip_z", "trunk_pitch")
        joints = [mujoco.mj_name2id(physics, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]
        self.qpos = np.array([physics.jnt_qposadr[j] for j in joints])
        self.qvel = np.array([physics.jnt_dofadr[j] for j in joints])
        before_qpos = mujoco.mj_stateSize(physics, mujoco.mjtState.mjSTATE_TIME)
        before_qvel = mujoco.mj_stateSize(physics, mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS)
        self.state_qpos = before_qpos + self.qpos
        self.state_qvel = before_qvel + self.qvel
        sensor = mujoco.mj_name2id(physics, mujoco.mjtObj.mjOBJ_SENSOR, FORCE_PLATE_SENSOR)
        self.force_plate = slice(physics.sensor_adr[sensor], physics.sensor_adr[sensor] + physics.sensor_dim[sensor])


STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
"""What a rollout's state vector holds (the state MuJoCo needs to continue a simulation)."""


def replay(
    walk: SampledStates,
    tau: np.ndarray,
    planned_zmp: np.ndarray,
    gains: ReplayGains | None = None,
    limits: PhysicsCheckLimits | None = None,
    timestep: float = DEFAULT_TIMESTEP,
    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
) -> PhysicsReplay:
    """Replay ``walk`` (uniform ``time``, ``q, qd (N, 9)``, ``phase``) in MuJoCo with
    feedforward ``tau (N, 6)`` (N m; zeros to test PD alone) and judge it against
    ``planned_zmp (N,)`` (world x, m).

    The walk is simulated to its end in one ``mujoco.rollout`` call; the replay and its
    verdict end at the first sample at which the robot has fallen (``PhysicsCheckLimits``).
    A state MuJoCo finds unstable is a fall: MuJoCo then resets the simulation to the zero
    pose (hip on the floor), and the rollout holds that state to the end.
    """
    gains = ReplayGains() if gains is None else gains
    limits = PhysicsCheckLimits() if limits is None else limits
    physics = mujoco.MjModel.from_xml_string(mjcf_from_model(walk.model, timestep, friction_coefficient, gains))
    data = mujoco.MjData(physics)
    index = _Coordinates(physics)
    time = np.asarray(walk.time, dtype=float)
    planned_q, planned_qd = np.asarray(walk.q, dtype=float), np.asarray(walk.qd, dtype=float)
    planned_zmp = np.asarray(planned_zmp, dtype=float)
    dt = float(time[1] - time[0])
    substeps = max(round(dt / timestep), 1)
    count = time.shape[0]
    steps = (count - 1) * substeps + 1
    joints = len(JOINT_NAMES)
    # References at every step, linearly interpolated between the pattern's samples, as the
    # actuators' open-loop control: ctrl - kp q - kd qd = tau_ff + kp (q_ref - q) + kd (qd_ref - qd).
    fine = np.arange(steps) / substeps
    q_ref, qd_ref, feedforward = (
        _interpolate(fine, array) for array in (planned_q[:, :joints], planned_qd[:, :joints], np.asarray(tau, float))
    )
    control = feedforward + gains.kp * q_ref + gains.kd * qd_ref
    data.qpos[index.qpos] = planned_q[0]
    data.qvel[index.qvel] = planned_qd[0]
    initial = np.empty(mujoco.mj_stateSize(physics, STATE))
    mujoco.mj_getState(physics, data, initial, STATE)
    # Step k applies control[k] to state k and ends in state k + 1; its sensors read the
    # ground wrench the floor applied during it.
    states, sensors = mujoco.rollout.rollout(physics, data, initial, control[None, :-1])
    states, sensors = np.vstack([initial, states[0]]), sensors[0]

    at_samples = states[::substeps]
    simulated_q, simulated_qd = at_samples[:, index.state_qpos], at_samples[:, index.state_qvel]
    fallen = _fallen(simulated_q, planned_q, limits)
    fall_sample = int(np.argmax(fallen)) if fallen.any() else None
    fall_time = None if fall_sample is None else float(time[fall_sample])
    recorded = slice(0, count if fall_sample is None else fall_sample + 1)
    readings = max((recorded.stop - 1) * substeps, 1)
    cop, vertical = _force_plate(sensors[:readings, index.force_plate], 1.0 / timestep,
                                 substeps, walk.model.total_mass * GRAVITY)
    verdict = _judge(
        time[recorded], simulated_q[recorded], planned_q[recorded], np.asarray(walk.phase)[recorded], cop,
        planned_zmp[recorded], fall_time, limits, gains,
    )
    return PhysicsReplay(time[recorded], simulated_q[recorded], simulated_qd[recorded], cop, vertical,
                         planned_zmp[recorded], verdict)


def _fallen(q: np.ndarray, planned: np.ndarray, limits: PhysicsCheckLimits) -> np.ndarray:
    """Per sample of ``q, planned (N, 9)``: has the robot fallen (hip too low, trunk pitched over, or not finite)?"""
    with np.errstate(invalid="ignore"):
        fallen: np.ndarray = (q[:, 7] < planned[:, 7] - limits.fall_height) | (np.abs(q[:, 8]) > limits.fall_pitch) \
            | ~np.all(np.isfinite(q), axis=1)
    return fallen


def _interpolate(fine: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """``samples (N, k)`` linearly interpolated at fractional sample indices ``fine (M,)``: (M, k)."""
    low = np.minimum(np.floor(fine).astype(int), samples.shape[0] - 1)
    high = np.minimum(low + 1, samples.shape[0] - 1)
    blend = (fine - low)[:, None]
    interpolated: np.ndarray = (1.0 - blend) * samples[low] + blend * samples[high]
    return interpolated


def _force_plate(wrench: np.ndarray, rate: float, substeps: int, weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Filtered CoP x (m; NaN where the load is under LOADED_FRACTION of ``weight``) and
    vertical force (N) at every ``substeps``-th step (the pattern's samples).

    What a force plate under both feet measures is the total ground wrench on the robot.
    ``wrench (M, 9)`` is the force plate sensor's reading of each step (force F, torque T
    about the point p, and p, world frame), taken at the step's end as the reading of that
    instant: M steps give M + 1 instants, the first without a reading (its CoP is NaN; the
    filter holds the first reading there).  The wrench's moment about the world y axis is
    p_z F_x - p_x F_z + T_y, and the CoP on the floor z = 0 is the x whose own moment -x F_z
    equals it.

    The zero-phase filter starts and ends in its steady state for the first and last
    reading (no padding): the first reading is the floor's first contact with the standing
    robot, before its compliance has taken the weight, and scipy's default odd-extension
    padding would mirror that into a CoP swing of tens of mm over the first 10 ms.
    """
    wrench = np.vstack([wrench[:1], wrench])
    force, torque, point = wrench[:, 0:3], wrench[:, 3:6], wrench[:, 6:9]
    fz = force[:, 2]
    moment = point[:, 0] * fz - point[:, 2] * force[:, 0] - torque[:, 1]
    from scipy.signal import butter, sosfiltfilt  # here, not at module level: importing it costs seconds

    sos = butter(2, FORCE_PLATE_CUTOFF, fs=rate, output="sos")
    fz, moment = sosfiltfilt(sos, fz, padtype=None), sosfiltfilt(sos, moment, padtype=None)
    fz, moment = fz[::substeps], moment[::substeps]
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = np.where(fz > LOADED_FRACTION * weight, moment / fz, np.nan)
    cop[0] = np.nan
    return cop, fz


def _judge(time: np.ndarray, q: np.ndarray, planned: np.ndarray, phase: np.ndarray, cop: np.ndarray,
           zmp: np.ndarray, fall_time: float | None, limits: PhysicsCheckLimits, gains: ReplayGains) -> PhysicsVerdict:
    valid = np.all(np.isfinite(q), axis=1)
    q, planned, phase, cop, zmp = q[valid], planned[valid], phase[valid], cop[valid], zmp[valid]
    drift = float(q[-1, 6] - planned[-1, 6])
    trunk = float(np.max(np.abs(q[:, 8])))
    tipping = []
    for side in range(2):
        columns = slice(3 * side, 3 * side + 3)
        foot_pitch = q[:, 8] + q[:, columns].sum(axis=1)
        flat = phase[:, side] == FootPhase.FLAT
        tipping.append(float(np.max(np.abs(foot_pitch[flat]))) if flat.any() else 0.0)
    error = cop - zmp
    loaded = np.isfinite(error)
    rms = float(np.sqrt(np.mean(error[loaded] ** 2))) if loaded.any() else math.inf
    worst = float(np.max(np.abs(error[loaded]))) if loaded.any() else math.inf
    failures: list[tuple[float, str]] = []
    if fall_time is not None:
        failures.append((math.inf, f"fell at t = {fall_time:.2f} s"))
    checks = (
        (abs(drift), limits.max_drift, f"forward drift {1000 * drift:+.0f} mm > {1000 * limits.max_drift:.0f} mm"),
        (trunk, limits.max_trunk_pitch,
         f"trunk pitch {math.degrees(trunk):.1f} deg > {math.degrees(limits.max_trunk_pitch):.1f} deg"),
        *(
            (tip, limits.max_foot_tipping,
             f"{side} foot tipped {math.degrees(tip):.1f} deg while planned flat "
             f"(> {math.degrees(limits.max_foot_tipping):.1f} deg)")
            for side, tip in zip(SIDES, tipping)
        ),
        (rms, limits.max_cop_zmp_rms,
         f"CoP-ZMP RMS {1000 * rms:.0f} mm > {1000 * limits.max_cop_zmp_rms:.0f} mm"),
    )
    failures += [(value / bound, text) for value, bound, text in checks if not value <= bound]
    failures.sort(key=lambda item: -item[0])
    return PhysicsVerdict(
        passed=not failures,
        reason="; ".join(text for _, text in failures),
        fell=fall_time is not None,
        fall_time=fall_time,
        drift=drift,
        max_trunk_pitch=trunk,
        max_foot_tipping=(tipping[0], tipping[1]),
        cop_zmp_rms=rms,
        cop_zmp_max=worst,
        simulated_time=float(time[valid][-1] - time[0]),
        gains=gains,
    )
