"""Gaits built to break one realisability check each, and stored patterns of them (shared by
the library, store, optimiser-node and server tests)."""

from __future__ import annotations

import math

from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
from heeltoe_optimizer.genetic import GAConfig
from heeltoe_optimizer.optimum_pattern import walking_pattern
from heeltoe_optimizer.search_space import TABLE3_GENOME, decode
from heeltoe_patterns.pattern_store import Objective, WalkingPattern
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import RobotModel

KMH = 1.0 / 3.6  # m/s
DEG = math.radians
PAPER_MIN_ENERGY_1KMH = (0.4385433173358214, 0.4299991901572765, 0.2730007903239063, 0.8929785452149247,
                         0.916425103055611, 0.1571709511230241, 0.07424114417220623, 0.18735935689330152)
"""docs/reproduction/sweep.json: the paper setting's min-energy optimum at 1 km/h."""
ANKLE_BEYOND_LIMIT = (0.4, 0.15, 0.1, 0.87, 0.9, DEG(10), DEG(10), DEG(-15))
"""Table 3's gait with the swing foot pitched 15 deg toe-up at mid swing: the ankle passes -65 deg."""
PULLING = (0.2, 0.15, 0.1, 0.80, 0.98, DEG(10), DEG(10), 0.0)
"""Short steps with the hip bobbing 0.18 leg lengths: at 1.5 km/h the body falls faster than g."""

CASES: dict[str, tuple[tuple[float, ...], float, str]] = {
    "realisable": (TABLE3_GENOME, KMH, ""),
    "ankle": (ANKLE_BEYOND_LIMIT, KMH, "joint_position"),
    "pulling": (PULLING, 1.5 * KMH, "contact_forces"),
    "zmp": (PAPER_MIN_ENERGY_1KMH, 0.5 * KMH, "zmp_margin"),
}
"""name -> (genome, speed m/s, the kind of check it is built to fail; "" for Table 3's gait).
The pulling gait fails the ZMP margin too (a ZMP of a body that must be pulled lies anywhere)."""
EXPECTED_TEXT = {"ankle": "ankle_pitch", "pulling": "Fz < 0", "zmp": "< required 10.0 mm"}
"""A phrase each refusal's reason must contain."""
DIPS_BETWEEN_SAMPLES = GaitParameters(
    speed=0.203608366147506, step_length=0.21678778731793194, q_ff=0.15205545997909845, q_fm=-0.09076050450787398,
    q_fb=0.28200152326583927, x_ed=0.044963652591204155, x_sd=0.0518545685463561,
    hip_height_min=0.7605924711175766, hip_height_max=0.760809971107562)
"""A random plannable Table 5 gait (0.73 km/h, 200 Hz), found by search: at its own samples its
cycle keeps a 12.0 mm ZMP margin and its complete walk 11.3 mm, both above the 10 mm required;
between the samples the ZMP comes to 9.7 mm of the support's edge, and MuJoCo carries the walk."""


def case_parameters(name: str, model: RobotModel) -> GaitParameters:
    genome, speed, _ = CASES[name]
    return decode(genome, speed, model)


def case_pattern(name: str, model: RobotModel, objective: str) -> WalkingPattern:
    """The case's gait as the optimiser stores it (realisable settings, constrained split)."""
    settings = EvaluationSettings(objective=Objective(objective))
    params = case_parameters(name, model)
    return walking_pattern(params, evaluate_gait(params, model, settings), model, settings, GAConfig(), 1)
