"""The packed SampledCycle read back: the planned arrays exactly, whatever the column order, and
every malformed message refused with a reason naming what is wrong (no ROS graph needed)."""

from __future__ import annotations

import numpy as np
import pytest

from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.ros.messages import (
    COORDINATES,
    PatternMessageError,
    cycle_to_sampled_message,
    float64_field,
    motion_from_sampled_message,
)

CYCLE = plan_cycle(GaitParameters(sample_rate=50.0), load_robot_model())


def test_a_packed_cycle_reads_back_to_the_planned_arrays_bit_for_bit():
    motion = motion_from_sampled_message(cycle_to_sampled_message(CYCLE))
    for name in ("time", "q", "qd", "qdd", "phase"):
        read, planned = getattr(motion, name), getattr(CYCLE, name)
        assert read.dtype == planned.dtype and read.tobytes() == np.ascontiguousarray(planned).tobytes(), name


def test_columns_in_another_order_read_back_in_the_planner_order():
    order = [8, 3, 0, 6, 1, 7, 4, 2, 5]
    message = cycle_to_sampled_message(CYCLE)
    message.coordinate_names = [COORDINATES[column] for column in order]
    for attribute, values in (("positions", CYCLE.q), ("velocities", CYCLE.qd), ("accelerations", CYCLE.qdd)):
        setattr(message, attribute, float64_field(values[:, order]))
    motion = motion_from_sampled_message(message)
    np.testing.assert_array_equal(motion.q, CYCLE.q)
    np.testing.assert_array_equal(motion.qd, CYCLE.qd)
    np.testing.assert_array_equal(motion.qdd, CYCLE.qdd)


def _with_time(message, time):
    message.time = float64_field(time)


MALFORMED = {
    "unknown phase": (lambda m: setattr(m, "left_foot_phase", bytes([1] * (len(m.time) - 1) + [7])),
                      "left_foot_phase holds unknown phase 7"),
    "short phases": (lambda m: setattr(m, "right_foot_phase", bytes(m.right_foot_phase)[:-1]),
                     "right_foot_phase has"),
    "short positions": (lambda m: setattr(m, "positions", m.positions[:-1]), "positions:"),
    "nan velocity": (lambda m: setattr(m, "velocities", float64_field(np.where(
        np.arange(len(m.velocities)) == 40, np.nan, np.asarray(m.velocities)))), "non-finite velocities at sample 4"),
    "time backwards": (lambda m: _with_time(m, np.asarray(m.time)[::-1]), "time not strictly increasing"),
    "duplicate name": (lambda m: setattr(m, "coordinate_names", [*COORDINATES[:8], COORDINATES[0]]),
                       "duplicate joint names"),
}


@pytest.mark.parametrize("change, reason", MALFORMED.values(), ids=MALFORMED.keys())
def test_a_malformed_packed_cycle_is_refused_with_the_reason(change, reason):
    message = cycle_to_sampled_message(CYCLE)
    change(message)
    with pytest.raises(PatternMessageError, match=reason):
        motion_from_sampled_message(message)
