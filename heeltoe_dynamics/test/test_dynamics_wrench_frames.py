"""The one sole <-> world wrench rotation: against a rotation matrix built independently
(scipy's Rotation about +y by the foot pitch), and its inverse."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from heeltoe_dynamics.dynamics import wrench_in_sole_frame, wrench_in_world_frame


def test_sole_frame_components_are_the_projections_on_the_pitched_sole_axes():
    rng = np.random.default_rng(3)
    wrench = rng.normal(0.0, 300.0, (50, 3))  # (Fx, Fz, My) with world axes
    pitch = rng.uniform(-0.6, 0.6, 50)
    sole = wrench_in_sole_frame(wrench, pitch)
    for k in range(50):
        sole_to_world = Rotation.from_rotvec([0.0, pitch[k], 0.0]).as_matrix()
        force = sole_to_world.T @ np.array([wrench[k, 0], 0.0, wrench[k, 1]])
        torque = sole_to_world.T @ np.array([0.0, wrench[k, 2], 0.0])
        np.testing.assert_allclose(sole[k], [force[0], force[2], torque[1]], rtol=0, atol=1e-9)
        assert abs(force[1]) < 1e-12 and abs(torque[0]) + abs(torque[2]) < 1e-12  # stays in the x-z plane


def test_world_frame_undoes_sole_frame_for_every_sample_and_side():
    rng = np.random.default_rng(4)
    wrench = rng.normal(0.0, 300.0, (20, 2, 3))
    pitch = rng.uniform(-1.0, 1.0, (20, 2))
    np.testing.assert_allclose(wrench_in_world_frame(wrench_in_sole_frame(wrench, pitch), pitch), wrench,
                               rtol=0, atol=1e-9)
    one = wrench_in_sole_frame(wrench[3, 1], float(pitch[3, 1]))  # a single wrench and a scalar pitch
    np.testing.assert_allclose(one, wrench_in_sole_frame(wrench, pitch)[3, 1], rtol=0, atol=0)
