"""heeltoe_msgs/DynamicsResult's one converter each way: a result read back from its message is
the computed arrays exactly, and a message that does not fit its cycle is refused naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_dynamics.ros.result_message import DynamicsMessageError, arrays_from_message, result_to_message
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import load_robot_model

CYCLE = plan_cycle(GaitParameters(sample_rate=50.0), load_robot_model())


@pytest.mark.parametrize("split", ["pseudoinverse", "constrained"])
def test_a_result_reads_back_from_its_message_exactly(split):
    result = compute_dynamics(CYCLE, split=split)
    read = arrays_from_message(result_to_message(result), CYCLE.time.shape[0])
    for name in ("time", "tau", "wrench", "zmp_kinematic", "zmp_reaction", "support_interval", "foot_point_height",
                 "feasible"):
        sent, received = getattr(result, name), getattr(read, name)
        assert sent.shape == received.shape and sent.dtype == received.dtype, name
        np.testing.assert_array_equal(received, sent, err_msg=name)
    assert read.infeasibility_reasons == tuple(sorted(set(result.reason.tolist()) - {""}))
    assert read.split == split


def test_the_message_carries_the_foot_heights_the_checks_read():
    """foot_point_height is each foot's sole, heel and toe height: zero for a flat foot's points."""
    result = compute_dynamics(CYCLE)
    read = arrays_from_message(result_to_message(result), CYCLE.time.shape[0])
    flat = CYCLE.phase[:, 0] == FootPhase.FLAT
    np.testing.assert_allclose(read.foot_point_height[flat, 0, :], 0.0, atol=1e-12)


MISFITS = {
    "short effort": (lambda m: setattr(m, "effort", m.effort[:-1]), "effort has"),
    "no foot heights": (lambda m: setattr(m, "foot_point_height", []), "foot_point_height has 0 values"),
    "long feasible": (lambda m: setattr(m, "feasible", [*m.feasible, True]), "feasible has"),
    "unknown split": (lambda m: setattr(m, "double_support_split", "magic"), "is not a split"),
    "joints reordered": (lambda m: setattr(m, "joint_names", list(m.joint_names)[::-1]), "joint_names"),
}


@pytest.mark.parametrize("change, reason", MISFITS.values(), ids=MISFITS.keys())
def test_a_message_that_does_not_fit_its_cycle_is_refused_naming_the_field(change, reason):
    message = result_to_message(compute_dynamics(CYCLE))
    change(message)
    with pytest.raises(DynamicsMessageError, match=reason):
        arrays_from_message(message, CYCLE.time.shape[0])
