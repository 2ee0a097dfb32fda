"""The MuJoCo replay (one rollout, PD in the actuators, a contact sensor as force plate)
against the same simulation computed step by step in Python (heeltoe_testing.physics_reference:
PD law in Python on torque-only actuators, ground wrench from the constraint force on the
base coordinates).

Both integrate the same model with the same control law, so they agree to rounding: the
tolerances below are about 1000 times the largest differences measured (q 1.7e-13, qd 7.6e-13,
relative vertical force 5e-14, CoP 4e-14 m).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_dynamics.parameters import GRAVITY
from heeltoe_dynamics.physics_replay import (
    DEFAULT_TIMESTEP,
    FORCE_PLATE_CUTOFF,
    LOADED_FRACTION,
    PhysicsCheckLimits,
    replay,
)
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.walk import WalkParameters, plan_walk
from heeltoe_testing.physics_reference import SteppedReplay, stepped_replay

MODEL = load_robot_model()
WEIGHT = MODEL.total_mass * GRAVITY


@pytest.fixture(scope="module")
def table3_walk():
    walk = plan_walk(GaitParameters.table3(MODEL), MODEL, WalkParameters(cycles=1))
    return walk, compute_dynamics(walk, split="constrained")


def reference_force_plate(reference: SteppedReplay) -> tuple[np.ndarray, np.ndarray]:
    """Filtered CoP and vertical force at the samples, by the force plate's stated definition:
    each step's reading is that of the instant it ends in (the first instant holds the first
    reading and has no CoP), 2nd-order Butterworth at FORCE_PLATE_CUTOFF run forwards and
    backwards from steady state, CoP only where the load exceeds LOADED_FRACTION of the weight."""
    sos = butter(2, FORCE_PLATE_CUTOFF, fs=1.0 / DEFAULT_TIMESTEP, output="sos")
    fz, moment = (sosfiltfilt(sos, np.r_[reading[0], reading], padtype=None)[::reference.substeps]
                  for reading in (reference.vertical_force, reference.moment))
    cop = np.where(fz > LOADED_FRACTION * WEIGHT, moment / fz, np.nan)
    cop[0] = np.nan
    return cop, fz


def test_rollout_replay_agrees_with_the_step_by_step_reference(table3_walk):
    walk, dynamics = table3_walk
    replayed = replay(walk, dynamics.tau, dynamics.zmp_kinematic)
    reference = stepped_replay(walk, dynamics.tau)
    assert not replayed.verdict.fell and replayed.time.shape == walk.time.shape
    np.testing.assert_allclose(replayed.q, reference.q, rtol=0, atol=2e-10)
    np.testing.assert_allclose(replayed.qd, reference.qd, rtol=0, atol=1e-9)
    cop, vertical = reference_force_plate(reference)
    np.testing.assert_allclose(replayed.vertical_force, vertical, rtol=1e-10)
    loaded = np.isfinite(cop)
    assert loaded.sum() == walk.time.shape[0] - 1  # a walk from standing to standing is always loaded
    np.testing.assert_array_equal(np.isfinite(replayed.cop), loaded)
    np.testing.assert_allclose(replayed.cop[loaded], cop[loaded], rtol=0, atol=1e-10)
    # The verdict's figures, from the reference's samples by their definitions.
    verdict = replayed.verdict
    assert verdict.drift == pytest.approx(reference.q[-1, 6] - walk.q[-1, 6], abs=2e-10)
    assert verdict.max_trunk_pitch == pytest.approx(np.abs(reference.q[:, 8]).max(), abs=2e-10)
    error = cop[loaded] - dynamics.zmp_kinematic[loaded]
    assert verdict.cop_zmp_rms == pytest.approx(np.sqrt(np.mean(error ** 2)), abs=1e-10)


def test_a_fall_is_found_after_the_rollout_at_the_first_fallen_sample(table3_walk):
    """Without feedforward the walk falls; the replay simulates on to the end and its verdict
    ends at the first sample the reference's states meet the fall criterion."""
    walk, dynamics = table3_walk
    no_feedforward = np.zeros_like(dynamics.tau)
    replayed = replay(walk, no_feedforward, dynamics.zmp_kinematic)
    reference = stepped_replay(walk, no_feedforward)
    limits = PhysicsCheckLimits()
    fallen = (reference.q[:, 7] < walk.q[:, 7] - limits.fall_height) | (np.abs(reference.q[:, 8]) > limits.fall_pitch)
    first = int(np.argmax(fallen))
    assert fallen.any() and 0 < first < walk.time.shape[0] - 1
    verdict = replayed.verdict
    assert verdict.fell and verdict.fall_time == walk.time[first] and verdict.reason.startswith("fell at")
    assert replayed.time.shape[0] == first + 1 and verdict.simulated_time == pytest.approx(walk.time[first])
    np.testing.assert_allclose(replayed.q, reference.q[: first + 1], rtol=0, atol=2e-10)
