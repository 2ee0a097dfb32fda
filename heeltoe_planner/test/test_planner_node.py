"""The planner node over real DDS: plans, the latched topic, and every bad-input class."""

import dataclasses
import math

import numpy as np
import pytest

from heeltoe_msgs.msg import GaitPattern
from heeltoe_msgs.srv import PlanGait, PlanGaits
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model
from heeltoe_planner.ros.messages import (
    motion_from_message,
    motion_from_sampled_message,
    parameters_to_message,
    seconds_from_duration,
)
from heeltoe_ros.node_parameters import yaml_defaults
from heeltoe_ros.qos import LATEST_PLAN_QOS

SERVICES = ["/plan_gait", "/plan_gaits"]


@pytest.fixture
def planner(start_node):
    """A planner of the test's own: it is stopped, or its start-up plan is what is checked."""
    return start_node("heeltoe_planner", "planner_node", services=SERVICES)


@pytest.fixture
def shared_planner(shared_node):
    """A planner the tests that only send requests share (a refused request changes nothing)."""
    return shared_node("heeltoe_planner", "planner_node", services=SERVICES)


def test_yaml_defaults_are_table_3():
    model = load_robot_model()
    defaults = yaml_defaults("heeltoe_planner", "planner.yaml")
    table3 = GaitParameters.table3(model, speed=1 / 3.6, step_length=0.4)
    for field in dataclasses.fields(GaitParameters):
        assert defaults[f"default_gait.{field.name}"] == pytest.approx(getattr(table3, field.name), rel=1e-12), field.name
    assert table3.q_ff == pytest.approx(math.radians(10)) and table3.x_ed == pytest.approx(0.15 * 0.4)


def test_plan_matches_the_library_and_is_a_valid_trajectory(shared_planner, call_service):
    params = GaitParameters(speed=1.5 / 3.6)
    response = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(params)))
    assert response.success, response.message
    trajectory = response.pattern.joint_trajectory
    assert list(trajectory.joint_names) == list(JOINT_NAMES)
    times = np.array([seconds_from_duration(p.time_from_start) for p in trajectory.points])
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    for point in trajectory.points:
        assert len(point.positions) == len(point.velocities) == len(point.accelerations) == 6
    expected = plan_cycle(params, load_robot_model())
    motion = motion_from_message(response.pattern)
    np.testing.assert_array_equal(motion.q, expected.q)
    np.testing.assert_array_equal(motion.qdd, expected.qdd)
    np.testing.assert_array_equal(motion.phase, expected.phase)
    np.testing.assert_allclose(motion.time, expected.time, atol=5e-10)
    assert response.pattern.robot_model_fingerprint == load_robot_model().fingerprint


def test_late_subscriber_receives_the_latest_plan(planner, ros_node, spin_until):
    received = []
    subscription = ros_node.create_subscription(GaitPattern, "/planned_gait", received.append, LATEST_PLAN_QOS)
    spin_until(lambda: received, 10)
    ros_node.destroy_subscription(subscription)
    assert received, "the default plan published at start-up did not reach a late subscriber"
    assert received[0].parameters.speed == pytest.approx(1 / 3.6)


BAD_REQUESTS = [
    ({"speed": 0.0}, "speed"),
    ({"speed": -0.3}, "speed"),
    ({"speed": math.nan}, "speed"),
    ({"step_length": math.inf}, "step_length"),
    ({"q_fb": math.nan}, "q_fb"),
    ({"step_length": 1.5, "x_ed": 0.225, "x_sd": 0.15}, "step_length"),
    ({"hip_height_max": 0.9}, "hip_height_max"),
    ({"hip_height_min": 0.73, "hip_height_max": 0.71}, "hip_height_min"),
    ({"double_support_ratio": 1.2}, "double_support_ratio"),
    ({"heel_roll_ratio": 0.0}, "heel_roll_ratio"),
    ({"sample_rate": 0.0}, "sample_rate"),
]


@pytest.mark.parametrize("change, field", BAD_REQUESTS, ids=[f for _, f in BAD_REQUESTS])
def test_bad_request_names_the_field_and_the_node_keeps_serving(shared_planner, call_service, change, field):
    message = parameters_to_message(GaitParameters())
    for name, value in change.items():
        setattr(message, name, value)
    response = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=message))
    assert not response.success
    assert response.field == field, response.message
    assert field in response.message
    assert (response.failure_kind, response.failure_amount) == ("invalid_parameters", 1.0)
    good = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(GaitParameters())))
    assert good.success and shared_planner.process.poll() is None


def test_batch_plans_each_entry_on_its_own(shared_planner, call_service):
    good = parameters_to_message(GaitParameters())
    bad = parameters_to_message(GaitParameters())
    bad.speed = -1.0
    response = call_service(PlanGaits, "/plan_gaits", PlanGaits.Request(parameters=[good, bad, good]))
    assert response.success
    assert list(response.planned) == [True, False, True]
    assert "speed" in response.messages[1] and response.messages[0] == ""
    assert list(response.failure_kinds) == ["", "invalid_parameters", ""]
    expected = plan_cycle(GaitParameters(), load_robot_model())
    motion = motion_from_sampled_message(response.cycles[0])
    np.testing.assert_array_equal(motion.q, expected.q)
    np.testing.assert_array_equal(motion.qdd, expected.qdd)
    np.testing.assert_array_equal(motion.time, expected.time)
    assert len(response.cycles[1].time) == 0


def test_a_batch_answers_each_entry_as_plan_gait_answers_it_alone(shared_planner, call_service):
    """plan_gaits plans its batch in one numpy pass (heeltoe_planner.gait.plan_cycles); each
    entry's answer is plan_gait's for that gait: the same samples to the last bit, or the same
    refusal (too many samples, invalid parameters, a leg out of reach)."""
    from heeltoe_planner.gait_parameters import variant

    gaits = [GaitParameters(), GaitParameters(sample_rate=8000.0),  # 23,040 samples: over max_samples_per_cycle
             GaitParameters(speed=1.5 / 3.6), GaitParameters(speed=-1.0),
             variant(GaitParameters(), "no-heel-off"), GaitParameters(sample_rate=333.0)]
    batch = call_service(PlanGaits, "/plan_gaits", PlanGaits.Request(parameters=[parameters_to_message(g)
                                                                                 for g in gaits]), timeout=30)
    assert batch.success, batch.message
    assert list(batch.planned) == [True, False, True, False, False, True]
    for index, gait in enumerate(gaits):
        alone = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(gait)))
        assert batch.planned[index] == alone.success
        assert (batch.messages[index], batch.failure_kinds[index], batch.failure_amounts[index]) == (
            alone.message, alone.failure_kind, alone.failure_amount)
        if alone.success:
            packed, trajectory = motion_from_sampled_message(batch.cycles[index]), motion_from_message(alone.pattern)
            for name in ("q", "qd", "qdd", "phase"):
                np.testing.assert_array_equal(getattr(packed, name), getattr(trajectory, name), err_msg=name)


def test_a_batch_whose_one_pass_fails_is_planned_gait_by_gait(ros_node, monkeypatch):
    """Should the batch's numpy pass fail unexpectedly (here: out of memory), every gait is
    planned alone and the batch is answered as a whole, each entry with its own outcome."""
    from heeltoe_planner.ros import planner_node

    def failing_pass(*_arguments, **_keywords):
        raise MemoryError

    node = planner_node.PlannerNode("batch_fallback_planner")
    try:
        gaits = [GaitParameters(), GaitParameters(speed=-1.0)]
        expected = [node.plan(gait) for gait in gaits]
        monkeypatch.setattr(planner_node, "plan_cycles", failing_pass)
        outcomes = node.plan_batch(gaits)
    finally:
        node.destroy_node()
    assert [outcome.message for outcome in outcomes] == [outcome.message for outcome in expected]
    assert outcomes[0].cycle is not None and outcomes[0].cycle.q.tobytes() == expected[0].cycle.q.tobytes()
    assert outcomes[1].cycle is None and outcomes[1].field == "speed"


def test_node_stops_cleanly_on_sigint(planner):
    assert planner.stop() == 0, planner.log()


def test_unreachable_gait_reports_the_inverse_kinematics_amount(shared_planner, call_service):
    from heeltoe_planner.errors import InverseKinematicsError
    from heeltoe_planner.gait_parameters import variant

    params = variant(GaitParameters(), "no-heel-off")  # a flat rear foot cannot reach Table 3's hips
    with pytest.raises(InverseKinematicsError) as expected:
        plan_cycle(params, load_robot_model())
    response = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(params)))
    assert not response.success and response.field == ""
    assert response.failure_kind == expected.value.kind
    assert response.failure_amount == expected.value.amount
    assert response.message == str(expected.value)


MEMORY_LIMIT = 3 * 2**30
"""bytes of address space a node gets in the hostile-request tests: a request that once took
2-5 GB now fails fast there instead of swapping the machine (an idle node maps about 1.3 GB)."""

OVERSIZED_OR_DEGENERATE = [
    ({"sample_rate": 1e6}, "sample_rate", "samples per cycle"),  # was an uncaught MemoryError
    ({"sample_rate": 1e5}, "sample_rate", "samples per cycle"),  # blocked the planner for 42 s
    ({"speed": 1e-3}, "speed", "samples per cycle"),  # took the planner past 2 GB
    ({"speed": 50.0}, "speed", "step period"),
    ({"speed": 1e300}, "speed", "step period"),
    ({"speed": 5e-324}, "speed", "samples per cycle"),  # 2*D_c/V overflows to inf
    ({"double_support_ratio": 5e-324}, "double_support_ratio", "phase"),  # was internal_error
    ({"swing_mid_ratio": 1e-300}, "swing_mid_ratio", "phase"),
    ({"heel_roll_ratio": 5e-324}, "heel_roll_ratio", "phase"),
    ({"toe_roll_start_ratio": 1.0 - 1e-12}, "toe_roll_start_ratio", "phase"),
]


@pytest.fixture
def capped_planner(shared_node):
    """Shared by the tests below: each ends by checking that the node still plans a good gait."""
    return shared_node("heeltoe_planner", "planner_node", services=SERVICES, memory_limit=MEMORY_LIMIT)


@pytest.mark.parametrize("change, field, reason", OVERSIZED_OR_DEGENERATE,
                         ids=[f"{next(iter(c))}={next(iter(c.values()))!r}" for c, _, _ in OVERSIZED_OR_DEGENERATE])
def test_oversized_or_degenerate_gait_is_refused_naming_the_field(capped_planner, call_service, change, field,
                                                                   reason):
    message = parameters_to_message(GaitParameters())
    for name, value in change.items():
        setattr(message, name, value)
    response = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=message))
    assert not response.success and response.field == field, response.message
    assert reason in response.message and response.failure_kind == "invalid_parameters"
    good = call_service(PlanGait, "/plan_gait", PlanGait.Request(parameters=parameters_to_message(GaitParameters())))
    assert good.success and capped_planner.running


def test_oversized_batches_are_refused_whole_before_planning(capped_planner, call_service):
    good = parameters_to_message(GaitParameters())
    many = call_service(PlanGaits, "/plan_gaits", PlanGaits.Request(parameters=[good] * 10_000), timeout=30)
    assert not many.success and "max_gaits_per_batch" in many.message and len(many.cycles) == 0
    fine = parameters_to_message(GaitParameters(sample_rate=6000.0))  # 17,280 samples: within one cycle's bound
    heavy = call_service(PlanGaits, "/plan_gaits", PlanGaits.Request(parameters=[fine] * 100), timeout=30)
    assert not heavy.success and "max_samples_per_batch" in heavy.message
    batch = call_service(PlanGaits, "/plan_gaits", PlanGaits.Request(parameters=[good] * 3), timeout=30)
    assert batch.success and list(batch.planned) == [True] * 3 and capped_planner.running
