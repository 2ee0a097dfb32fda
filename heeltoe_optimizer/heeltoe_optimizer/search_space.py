"""The GA's genome: Table 5's eight parameters, scaled so their bounds need no coupling.

Genes, in Table 5's order (``OPTIMISATION_PARAMETERS``), and the bounds chosen:

=====================  ==========  ===========  ==============================================
gene                   unit        bounds       why
=====================  ==========  ===========  ==============================================
step_length            m           0.10 - 0.60  D_c from a shuffle to ~0.74 leg lengths; longer
                                                steps cannot span double support at these hips
x_ed_ratio             x_ed / D_c  0.00 - 0.45  hip ahead of the rear ankle at the end of single
x_sd_ratio             x_sd / D_c  0.00 - 0.45  / behind the front ankle at its start (Table 3:
                                                0.15, 0.10); the sum stays below 1 so the hip
                                                always moves forward in double support
hip_height_min_ratio   Z / leg     0.80 - 0.98  hip heights as fractions of L_an + L_sh + L_th
hip_height_max_ratio   Z / leg     0.80 - 0.98  (Table 3: 0.87, 0.90): deeper crouches cost
                                                torque, 0.98 stays short of the straight leg;
                                                the genome keeps min <= max by repair
q_fb                   rad         0 - 25 deg   rear-foot toe-roll pitch (Table 3: 10 deg);
q_ff                   rad         0 - 25 deg   front-foot heel-strike pitch; human gait stays
                                                well inside 25 deg
q_fm                   rad         -15 - 15 deg swing-foot pitch at mid swing (Table 3: 0)
=====================  ==========  ===========  ==============================================

The ratios keep every point of the box plannable in its geometry (x_ed + x_sd < D_c;
Z_h-max reachable), leaving reach and the penalties to the planner and the checks.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from heeltoe_optimizer.genetic import Bounds
from heeltoe_planner.gait_parameters import OPTIMISATION_PARAMETERS, GaitParameters, without_zero_rolls
from heeltoe_planner.robot_model import RobotModel

TABLE5_BOUNDS = Bounds(
    names=(
        "step_length",
        "x_ed_ratio",
        "x_sd_ratio",
        "hip_height_min_ratio",
        "hip_height_max_ratio",
        "q_fb",
        "q_ff",
        "q_fm",
    ),
    lower=(0.10, 0.0, 0.0, 0.80, 0.80, 0.0, 0.0, math.radians(-15.0)),
    upper=(0.60, 0.45, 0.45, 0.98, 0.98, math.radians(25.0), math.radians(25.0), math.radians(15.0)),
)
"""The genome's box, in the order of ``OPTIMISATION_PARAMETERS`` (see the module docstring)."""

TABLE3_GENOME: tuple[float, ...] = (0.4, 0.15, 0.1, 0.87, 0.9, math.radians(10.0), math.radians(10.0), 0.0)
"""Table 3's gait as a genome (D_c 0.4 m, x_ed 0.15 D_c, x_sd 0.1 D_c, hips 0.87/0.90 leg,
q_fb = q_ff = 10 deg, q_fm = 0); decoded at any speed it is Table 3's gait at that speed."""
STABLE_REFERENCE_GENOME: tuple[float, ...] = (0.4088, 0.0050, 0.3957, 0.8742, 0.8973, 0.2255, 0.3287, 0.2615)
"""A long-step, toe-rolling gait with the ZMP well inside the support from 0.5 to 1.5 km/h
(margins 29, 69, 79 mm under the constrained split): the paper-setting max-stability optimum
at 1.5 km/h of docs/reproduction/sweep.json, rounded to 4 digits."""
REFERENCE_GENOMES = (TABLE3_GENOME, STABLE_REFERENCE_GENOME)
"""Known realisable starting points the GA's first generation may include: Table 3's gait is
realisable near 1 km/h (not at 1.5 km/h: its ZMP leaves the toe), the stable reference
gait across 0.5-1.5 km/h."""

_HIP_MIN, _HIP_MAX = 3, 4


def repair_hip_order(genome: list[float]) -> None:
    """Swap the two hip-height genes in place if the minimum exceeds the maximum."""
    if genome[_HIP_MIN] > genome[_HIP_MAX]:
        genome[_HIP_MIN], genome[_HIP_MAX] = genome[_HIP_MAX], genome[_HIP_MIN]


def decode(
    genome: Sequence[float], speed: float, model: RobotModel, base: GaitParameters = GaitParameters()
) -> GaitParameters:
    """The gait a genome stands for at ``speed`` (m/s); ``base`` supplies the other fields.

    A heel or toe angle of exactly 0 (the GA clips to the bounds) means that motion is
    left out, with its rolling interval removed (``gait_parameters.without_zero_rolls``).
    """
    if len(genome) != len(OPTIMISATION_PARAMETERS):
        raise ValueError(f"expected {len(OPTIMISATION_PARAMETERS)} genes, got {len(genome)}")
    step, x_ed, x_sd, hip_min, hip_max, q_fb, q_ff, q_fm = (float(g) for g in genome)
    leg_length = min(leg.length for leg in model.legs)
    params = dataclasses.replace(
        base,
        speed=float(speed),
        step_length=step,
        x_ed=x_ed * step,
        x_sd=x_sd * step,
        hip_height_min=hip_min * leg_length,
        hip_height_max=hip_max * leg_length,
        q_fb=q_fb,
        q_ff=q_ff,
        q_fm=q_fm,
    )
    return without_zero_rolls(params)


def encode(params: GaitParameters, model: RobotModel) -> tuple[float, ...]:
    """The genome ``decode`` turns back into ``params``' genes (their speed and the other fields aside)."""
    leg_length = min(leg.length for leg in model.legs)
    step = params.step_length
    return (step, params.x_ed / step, params.x_sd / step, params.hip_height_min / leg_length,
            params.hip_height_max / leg_length, params.q_fb, params.q_ff, params.q_fm)
