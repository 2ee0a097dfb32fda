"""Walking-pattern parameters of Table 3 (Sadedel et al.), in SI units, and their checks.

Naming follows Section 2.1 of the paper, not Table 3's descriptions:

- ``q_fb`` is the pitch of the REAR foot at the end of double support, when it rolls
  on its toe with the heel raised.  Section 2.1 calls this motion heel-off ("if the
  heel-off motion is omitted, then q_fb = 0").
- ``q_ff`` is the toe-up pitch magnitude of the FRONT foot at heel strike, after which
  it rolls on its heel.  Section 2.1 calls this motion toe-off ("if the toe-off motion
  is omitted, then q_ff = 0").

Table 3 labels q_ff "heel-off angle" and q_fb "toe-off angle", the other way round; this
module follows Section 2.1's mapping throughout.

Foot pitches follow REP 103 (positive lowers the toe), so the planned foot pitch is
``+q_fb`` at T_d and ``-q_ff`` at T_c; both fields are non-negative magnitudes.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

from heeltoe_planner.errors import GaitParameterError
from heeltoe_planner.robot_model import RobotModel, load_robot_model

_DEFAULT_STEP_LENGTH = 0.4
_DEFAULT_LEG_LENGTH = load_robot_model().right.length
"""L_an + L_sh + L_th of the shipped SURENA III model (m); Table 3 scales hip heights by it."""


@dataclass(frozen=True)
class GaitParameters:
    """One walking pattern (Table 3). Lengths in m, times as ratios, angles in rad.

    Every timing field is a ratio: ``double_support_ratio`` = T_d/T_c,
    ``swing_mid_ratio`` = T_sm/T_s, ``heel_roll_ratio`` = T_dm1/T_d (the front foot rolls
    on its heel during [T_c, T_c + T_dm1]) and ``toe_roll_start_ratio`` = T_dm2/T_d (the
    rear foot rolls on its toe during [T_dm2, T_d]).  The two rolls are independent: with
    T_dm2 < T_dm1 they overlap, the double support of Table 4 with the rear foot on its toe
    and the front foot on its heel.
    """

    speed: float = 1.0 / 3.6
    """Mean forward walking speed V (m/s)."""
    step_length: float = _DEFAULT_STEP_LENGTH
    """D_c: distance between successive footholds (m); one stride is 2*D_c."""
    q_ff: float = math.radians(10.0)
    """Toe-up pitch magnitude of the front foot at heel strike T_c (rad, >= 0)."""
    q_fm: float = 0.0
    """Swing foot pitch at T_d + T_sm (rad, REP 103 sign)."""
    q_fb: float = math.radians(10.0)
    """Pitch of the rear foot at T_d, rolling on its toe (rad, >= 0)."""
    x_ed: float = 0.15 * _DEFAULT_STEP_LENGTH
    """Hip ahead of the support ankle at the end of single support (m)."""
    x_sd: float = 0.1 * _DEFAULT_STEP_LENGTH
    """Hip behind the support ankle at the start of single support (m)."""
    hip_height_min: float = 0.87 * _DEFAULT_LEG_LENGTH
    """Z_h-min: hip height at the middle of double support (m)."""
    hip_height_max: float = 0.9 * _DEFAULT_LEG_LENGTH
    """Z_h-max: hip height at the middle of single support (m)."""
    double_support_ratio: float = 0.4
    """T_d / T_c."""
    swing_mid_ratio: float = 0.4
    """T_sm / T_s."""
    heel_roll_ratio: float = 0.3
    """T_dm1 / T_d; 0 only without toe-off (q_ff = 0)."""
    toe_roll_start_ratio: float = 0.7
    """T_dm2 / T_d; 1 only without heel-off (q_fb = 0)."""
    swing_height: float = 0.1
    """z_am: swing ankle height above L_an at T_d + T_sm (m)."""
    swing_mid_x_ratio: float = 0.5
    """x_am / D_c: swing ankle x at T_d + T_sm, from the rear foothold (printed 1/2)."""
    sample_rate: float = 200.0
    """Samples per second of a planned cycle (Hz)."""

    @property
    def step_period(self) -> float:
        """T_c = D_c / V (s)."""
        return self.step_length / self.speed

    @property
    def cycle_period(self) -> float:
        """2*T_c: one full gait cycle, both steps (s)."""
        return 2.0 * self.step_period

    @property
    def double_support_time(self) -> float:
        """T_d (s)."""
        return self.double_support_ratio * self.step_period

    @property
    def single_support_time(self) -> float:
        """T_s = T_c - T_d (s)."""
        return self.step_period - self.double_support_time

    @property
    def swing_mid_time(self) -> float:
        """T_sm (s), counted from T_d."""
        return self.swing_mid_ratio * self.single_support_time

    @property
    def heel_roll_time(self) -> float:
        """T_dm1 (s), counted from heel strike."""
        return self.heel_roll_ratio * self.double_support_time

    @property
    def toe_roll_start_time(self) -> float:
        """T_dm2 (s), counted from the start of double support."""
        return self.toe_roll_start_ratio * self.double_support_time

    @property
    def swing_mid_x(self) -> float:
        """x_am (m)."""
        return self.swing_mid_x_ratio * self.step_length

    @property
    def sample_count(self) -> int:
        """N = 2 round(T_c*sample_rate) samples per planned cycle: both steps get the same
        number, so that the left step is sampled at the right step's instants delayed by T_c
        (the times (2 T_c / N) k put sample k + N/2 one step after sample k)."""
        return 2 * round(self.step_period * self.sample_rate)

    @classmethod
    def table3(
        cls, model: RobotModel, speed: float = 1.0 / 3.6, step_length: float = _DEFAULT_STEP_LENGTH
    ) -> GaitParameters:
        """Table 3's pattern for a given model, speed (m/s) and step length (m).

        x_ed, x_sd scale with the step length and the hip heights with the model's
        shorter leg, as Table 3 defines them.
        """
        leg_length = min(leg.length for leg in model.legs)
        return cls(
            speed=speed,
            step_length=step_length,
            x_ed=0.15 * step_length,
            x_sd=0.1 * step_length,
            hip_height_min=0.87 * leg_length,
            hip_height_max=0.9 * leg_length,
        )


_FIELD_NAMES = tuple(field.name for field in dataclasses.fields(GaitParameters))
"""GaitParameters' field names, in order (``validate`` checks each)."""

OPTIMISATION_PARAMETERS: tuple[str, ...] = (
    "step_length",
    "x_ed",
    "x_sd",
    "hip_height_min",
    "hip_height_max",
    "q_fb",
    "q_ff",
    "q_fm",
)
"""The 8 optimisation variables of Table 5, in its order (SI units)."""


def gait_parameters_of(parameters: Mapping[str, float]) -> GaitParameters:
    """The GaitParameters of a stored pattern's ``parameters`` (names -> SI values); fields left
    out keep their defaults.  GaitParameterError names an unknown field."""
    names = {field.name for field in dataclasses.fields(GaitParameters)}
    for name in parameters:
        if name not in names:
            raise GaitParameterError(name, "is not a GaitParameters field")
    return GaitParameters(**{name: float(value) for name, value in parameters.items()})


class GaitVariant(Enum):
    """The four gaits of Section 2.1 (heel-off = rear foot rolls on its toe, q_fb;
    toe-off = front foot lands on its heel, q_ff; see the module docstring)."""

    FULL = "full"
    NO_HEEL_OFF = "no-heel-off"
    NO_TOE_OFF = "no-toe-off"
    NEITHER = "neither"


def variant(params: GaitParameters, which: GaitVariant | str) -> GaitParameters:
    """``params`` with heel-off and/or toe-off removed as Section 2.1 describes.

    Section 2.1 prints "no heel-off: q_fb = 0 and T_dm2 = 0".  With T_dm2 = 0 the rear
    foot's rolling interval [T_dm2, T_d] would span all of double support with
    q_f(0) = q_f(T_d) = 0 and a C2 curve in between, i.e. a foot standing on the ground
    yet rotating.  The rolling interval must vanish instead: T_dm2 = T_d
    (``toe_roll_start_ratio`` = 1), the rear foot flat during all of double support.
    Likewise no toe-off means q_ff = 0 and T_dm1 = 0 (``heel_roll_ratio`` = 0): the
    front foot lands flat.  ``FULL`` returns ``params`` unchanged.
    """
    which = GaitVariant(which)
    changes: dict[str, float] = {}
    if which in (GaitVariant.NO_HEEL_OFF, GaitVariant.NEITHER):
        changes.update(q_fb=0.0, toe_roll_start_ratio=1.0)
    if which in (GaitVariant.NO_TOE_OFF, GaitVariant.NEITHER):
        changes.update(q_ff=0.0, heel_roll_ratio=0.0)
    return dataclasses.replace(params, **changes)


_MAX_FOOT_PITCH = math.pi / 2.0
_MIN_SAMPLES = 8
MIN_PHASE_DURATION = 1e-3
"""s: the shortest phase of a cycle (double support, swing halves, rolls) that is planned.

A ratio of 1e-300 passes every range check yet gives a phase of 1e-300 s, whose
splines divide by it; a millisecond is below any servo period, so no real gait is refused.
"""

MIN_STEP_PERIOD = 0.1
"""s: the shortest step T_c = D_c / V planned, ten steps a second (people manage about three)."""

_BLAMED_SAMPLE_RATE = 200.0
"""Hz: the usual rate; a cycle too long even at it blames the speed, else the sample rate."""


def without_zero_rolls(params: GaitParameters) -> GaitParameters:
    """``params`` with a roll whose angle is exactly 0 left out, as ``variant`` leaves it out.

    q_fb = 0 means no heel-off and q_ff = 0 no toe-off; their rolling intervals go too,
    so a search that reaches an angle bound of 0 plans the reduced gait of Section 2.1.
    """
    if params.q_fb == 0.0:
        params = variant(params, GaitVariant.NO_HEEL_OFF)
    if params.q_ff == 0.0:
        params = variant(params, GaitVariant.NO_TOE_OFF)
    return params


def validate(params: GaitParameters, model: RobotModel) -> None:
    """Raise GaitParameterError naming the first field that makes ``params`` unplannable.

    This checks ranges, the order of each foot's phases and a necessary reach condition at
    the double-support knots (the two feet's rolls may overlap in either order); the full reach check over the cycle is the inverse
    kinematics' (InverseKinematicsError).
    """
    for name in _FIELD_NAMES:
        value = getattr(params, name)
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise GaitParameterError(name, f"must be a finite number, is {value!r}")
    for name in ("speed", "step_length", "sample_rate", "swing_height"):
        if getattr(params, name) <= 0.0:
            raise GaitParameterError(name, f"must be positive, is {getattr(params, name)!r}")
    for name in ("q_ff", "q_fb"):
        value = getattr(params, name)
        if not 0.0 <= value < _MAX_FOOT_PITCH:
            raise GaitParameterError(name, f"is a pitch magnitude in [0, pi/2) rad, is {value!r}")
    if not abs(params.q_fm) < _MAX_FOOT_PITCH:
        raise GaitParameterError("q_fm", f"must lie in (-pi/2, pi/2) rad, is {params.q_fm!r}")
    for name in ("double_support_ratio", "swing_mid_ratio"):
        value = getattr(params, name)
        if not 0.0 < value < 1.0:
            raise GaitParameterError(name, f"must lie in (0, 1), is {value!r}")
    if not 0.0 <= params.heel_roll_ratio < 1.0:
        raise GaitParameterError("heel_roll_ratio", f"must lie in [0, 1), is {params.heel_roll_ratio!r}")
    if (params.heel_roll_ratio == 0.0) != (params.q_ff == 0.0):
        raise GaitParameterError(
            "heel_roll_ratio",
            "is 0 exactly when q_ff is 0 (a foot landing on its heel must roll onto the sole; "
            "a foot landing flat cannot roll)",
        )
    if not 0.0 < params.toe_roll_start_ratio <= 1.0:
        raise GaitParameterError(
            "toe_roll_start_ratio", f"must lie in (0, 1], is {params.toe_roll_start_ratio!r}"
        )
    if (params.toe_roll_start_ratio == 1.0) != (params.q_fb == 0.0):
        raise GaitParameterError(
            "toe_roll_start_ratio",
            "is 1 exactly when q_fb is 0 (a rear foot rolling on its toe must reach q_fb > 0; "
            "without heel-off it stays flat)",
        )
    if params.hip_height_min <= 0.0:
        raise GaitParameterError("hip_height_min", f"must be positive, is {params.hip_height_min!r}")
    if params.hip_height_min > params.hip_height_max:
        raise GaitParameterError("hip_height_min", "must not exceed hip_height_max")
    for leg, side in zip(model.legs, ("right", "left")):
        highest = leg.length - leg.hip[1]
        if params.hip_height_max > highest:
            raise GaitParameterError(
                "hip_height_max",
                f"{params.hip_height_max!r} m puts the {side} hip joint above the leg length {leg.length!r} m",
            )
    if not params.x_ed + params.x_sd < params.step_length:
        raise GaitParameterError(
            "x_ed", "x_ed + x_sd must be less than step_length so that the hip moves forward"
        )
    if not math.isfinite(params.cycle_period * params.sample_rate):
        raise GaitParameterError("speed", f"{params.speed!r} m/s gives a cycle period 2*D_c/V that is not finite")
    if not params.step_period >= MIN_STEP_PERIOD:
        raise GaitParameterError("speed", f"{params.speed!r} m/s with step_length {params.step_length!r} m gives a "
                                          f"step period of {params.step_period:.3g} s, shorter than {MIN_STEP_PERIOD} s")
    _check_phase_durations(params)
    if params.sample_count < _MIN_SAMPLES:
        raise GaitParameterError(
            "sample_rate", f"gives {params.sample_count} samples per cycle, fewer than {_MIN_SAMPLES}"
        )
    rolled_ankle_x = _rolled_ankle_x(params, model)
    _check_swing_mid_x(params, rolled_ankle_x)
    _check_reach(params, model, rolled_ankle_x)


def planned_samples(params: GaitParameters) -> float:
    """2*D_c/V * sample_rate, the samples of one planned cycle, as a float (inf if it overflows).

    Safe to call on unvalidated parameters: nothing is allocated and nothing raises.
    """
    try:
        return abs(2.0 * params.step_length / params.speed * params.sample_rate)
    except (ZeroDivisionError, OverflowError, TypeError):
        return math.inf


def check_sample_budget(params: GaitParameters, max_samples: float) -> None:
    """Raise GaitParameterError if one cycle of ``params`` would hold more than ``max_samples``.

    Checked before ``validate`` and before any array exists, so a request for a billion
    samples costs microseconds.  The speed is blamed when the cycle is too long even at
    200 Hz (a very slow walk), else the sample rate.  Non-finite or non-positive fields
    pass here and are refused by ``validate``.
    """
    fields = (params.speed, params.step_length, params.sample_rate)
    if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0 for v in fields):
        return
    samples = planned_samples(params)
    if samples <= max_samples:
        return
    at_usual_rate = planned_samples(dataclasses.replace(params, sample_rate=_BLAMED_SAMPLE_RATE))
    field = "speed" if at_usual_rate > max_samples else "sample_rate"
    raise GaitParameterError(
        field, f"speed {params.speed:.6g} m/s, step_length {params.step_length:.6g} m and sample_rate "
               f"{params.sample_rate:.6g} Hz give {samples:.6g} samples per cycle (2*D_c/V*rate), "
               f"more than the limit of {max_samples:.0f}")


def _check_phase_durations(params: GaitParameters) -> None:
    """Every phase the ratios cut out of the cycle lasts at least MIN_PHASE_DURATION (s)."""
    single = params.single_support_time
    phases = [
        ("double_support_ratio", params.double_support_time),
        ("double_support_ratio", single),
        ("swing_mid_ratio", params.swing_mid_time),
        ("swing_mid_ratio", single - params.swing_mid_time),
    ]
    if params.heel_roll_ratio > 0.0:
        phases += [("heel_roll_ratio", params.heel_roll_time),
                   ("heel_roll_ratio", params.double_support_time - params.heel_roll_time)]
    if params.toe_roll_start_ratio < 1.0:
        phases += [("toe_roll_start_ratio", params.toe_roll_start_time),
                   ("toe_roll_start_ratio", params.double_support_time - params.toe_roll_start_time)]
    for field, duration in phases:
        if not duration >= MIN_PHASE_DURATION:
            raise GaitParameterError(
                field, f"{getattr(params, field)!r} gives a phase of {duration:.3g} s, shorter than "
                       f"{MIN_PHASE_DURATION} s")


def _rolled_ankle_x(params: GaitParameters, model: RobotModel) -> tuple[float, float]:
    """Right ankle x at lift-off T_d (on the toe) and at heel strike T_c (m)."""
    leg = model.right
    lift_off = leg.toe_length * (1.0 - math.cos(params.q_fb)) + leg.ankle_height * math.sin(params.q_fb)
    strike = (
        2.0 * params.step_length
        + leg.heel_length * (math.cos(params.q_ff) - 1.0)
        - leg.ankle_height * math.sin(params.q_ff)
    )
    return lift_off, strike


def _check_swing_mid_x(params: GaitParameters, rolled_ankle_x: tuple[float, float]) -> None:
    """x_am lies between the ankle x at lift-off and at heel strike (``_rolled_ankle_x``)."""
    lift_off, strike = rolled_ankle_x
    if not lift_off < params.swing_mid_x < strike:
        raise GaitParameterError(
            "swing_mid_x_ratio",
            f"x_am = {params.swing_mid_x!r} m must lie between the lift-off ankle x {lift_off:.6g} m "
            f"and the heel-strike ankle x {strike:.6g} m",
        )


def _check_reach(params: GaitParameters, model: RobotModel, rolled_ankle_x: tuple[float, float]) -> None:
    """Necessary reach condition: even at the lowest hip, the legs must span the double support.

    At t = 0 the front (left) foot strikes at x ~ D_c with the hip at x_ed; at t = T_d the
    rear (right) foot leaves on its toe near x = 0 with the hip at D_c - x_sd
    (``rolled_ankle_x``: ``_rolled_ankle_x``).
    """
    lift_off, strike = rolled_ankle_x
    for leg in model.legs:
        reach = leg.thigh_length + leg.shank_length
        strike_z = leg.heel_length * math.sin(params.q_ff) + leg.ankle_height * math.cos(params.q_ff)
        lift_z = leg.toe_length * math.sin(params.q_fb) + leg.ankle_height * math.cos(params.q_fb)
        cases = (
            (strike - params.step_length - params.x_ed, strike_z),
            (lift_off - (params.step_length - params.x_sd), lift_z),
        )
        for dx, ankle_z in cases:
            distance = math.hypot(dx - leg.hip[0], params.hip_height_min + leg.hip[1] - ankle_z)
            if distance > reach:
                raise GaitParameterError(
                    "step_length",
                    f"the legs cannot reach: hip-ankle distance {distance:.6g} m exceeds {reach:.6g} m "
                    "even at the lowest hip",
                )
