"""The optimiser's service loop over real DDS: a batch pipelined in chunks scores as in one call
and as in-process evaluation, in the batch's order; a refused chunk or a malformed answer fails
the batch with the reason and leaves the evaluator usable."""

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from heeltoe_msgs.srv import ComputeDynamics
from heeltoe_optimizer.evaluation import EvaluationSettings, GaitMetrics, evaluate_gait
from heeltoe_optimizer.ros.service_loop import ServiceLoopConfig, ServiceLoopError, ServiceLoopEvaluator
from heeltoe_planner.gait_parameters import GaitParameters, variant
from heeltoe_planner.robot_model import load_robot_model

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from heeltoe_testing.realisability_cases import CASES, case_parameters

MODEL = load_robot_model()
PLANNER = ("heeltoe_planner", "planner_node")
DYNAMICS = ("heeltoe_dynamics", "dynamics_node")
SLOW = GaitParameters(speed=0.5 / 3.6)  # 1152 samples at 200 Hz
BATCH = [
    *(case_parameters(name, MODEL) for name in CASES),  # realisable, and three failing one check each
    GaitParameters(speed=-1.0),  # refused by the planner
    variant(GaitParameters(), "no-heel-off"),  # a leg out of reach
    GaitParameters(sample_rate=3.0),  # 8 samples: planned, refused by the dynamics node (minimum_samples 10)
    SLOW,
    GaitParameters(speed=1.5 / 3.6, q_fb=math.radians(14), q_ff=math.radians(6)),
    GaitParameters(),
]


@pytest.fixture
def loop_node(executor_with):
    """A node of the test's own, spun in a thread (the evaluator waits without spinning)."""
    add, thread = executor_with
    node = add("service_loop_test")
    thread.start()
    return node


def figures(metrics: GaitMetrics) -> np.ndarray:
    """Energies (J/m), margin (mm), peak torques (N m) and powers (W): NaN for an unplanned gait."""
    return np.concatenate([[metrics.energy_per_metre, metrics.energy_per_metre_absolute, metrics.net_work_per_metre,
                            metrics.stability_margin_mm], metrics.peak_torque, metrics.peak_power])


def evaluator(node, settings: EvaluationSettings, **config) -> ServiceLoopEvaluator:
    return ServiceLoopEvaluator(node, MODEL, 1 / 3.6, settings, ServiceLoopConfig(timeout=30.0, **config))


@pytest.mark.parametrize("split", ["constrained", "pseudoinverse"])
def test_a_batch_in_chunks_scores_as_in_one_call_and_as_in_process(shared_node, loop_node, split):
    shared_node(*PLANNER, services=["/plan_gaits"], parameters={"publish_default_plan": False})
    shared_node(*DYNAMICS, services=["/compute_dynamics"])
    settings = EvaluationSettings(split=split)
    chunked, whole = evaluator(loop_node, settings, chunk_size=3), evaluator(loop_node, settings, chunk_size=100)
    try:
        in_chunks, in_one_call = chunked.evaluate(BATCH), whole.evaluate(BATCH)
    finally:
        chunked.close()
        whole.close()
    assert len(in_chunks) == len(in_one_call) == len(BATCH)
    for piecewise, at_once in zip(in_chunks, in_one_call):
        # The same messages scored by the same code: equal to the last bit, NaN where unplanned.
        np.testing.assert_array_equal(figures(piecewise), figures(at_once))
        assert piecewise.reasons == at_once.reasons and piecewise.realisable == at_once.realisable
        assert piecewise.fitness(settings.objective) == at_once.fitness(settings.objective)
    assert "compute_dynamics rejected the planned gait" in in_chunks[6].reasons[0]
    for index, (gait, received) in enumerate(zip(BATCH, in_chunks)):
        if index == 6:  # in-process evaluation does not refuse a cycle that short
            continue
        expected = evaluate_gait(gait, MODEL, settings)
        # The planner node plans with numpy, in-process evaluation with the compiled planner: one
        # ulp apart in arctan2 (test_optimizer_node's agreement test), so figures agree to 1e-12.
        np.testing.assert_allclose(figures(received), figures(expected), rtol=1e-12, atol=1e-12,
                                   err_msg=f"gait {index}")
        assert received.reasons == expected.reasons, index
        assert received.realisable == expected.realisable, index


def test_a_refused_chunk_fails_the_batch_and_the_evaluator_stays_usable(start_node, loop_node):
    """Chunks of two 576-sample gaits pass a planner bounded to 2000 samples a batch, a chunk of
    two 1152-sample gaits does not: the batch fails with the planner's reason, and the evaluator
    then scores a good batch (no answer of the failed batch's calls is taken for it)."""
    start_node(*PLANNER, services=["/plan_gaits"],
               parameters={"publish_default_plan": False, "max_samples_per_batch": 2000})
    start_node(*DYNAMICS, services=["/compute_dynamics"])
    settings = EvaluationSettings()
    loop = evaluator(loop_node, settings, chunk_size=2)
    try:
        with pytest.raises(ServiceLoopError, match="max_samples_per_batch"):
            loop.evaluate([GaitParameters()] * 2 + [SLOW] * 2 + [GaitParameters()] * 4)
        good = [case_parameters("realisable", MODEL), case_parameters("ankle", MODEL), GaitParameters(speed=-1.0)]
        received = loop.evaluate(good)
    finally:
        loop.close()
    for gait, metrics in zip(good, received):
        assert metrics.reasons == evaluate_gait(gait, MODEL, settings).reasons
    assert received[0].realisable and not received[1].realisable and math.isnan(received[2].energy_per_metre)


@pytest.mark.parametrize("answer, reason", [
    (lambda response: response.results.pop(), "answered 1 results for 2 cycles"),
    (lambda response: setattr(response.results[1], "foot_point_height", []),
     "malformed answer for gait 1 of the batch: foot_point_height has 0 values"),
])
def test_a_malformed_dynamics_answer_fails_the_batch_with_the_reason(shared_node, executor_with, answer, reason):
    """A compute_dynamics stand-in that forwards to the real node and spoils its answer."""
    shared_node(*PLANNER, services=["/plan_gaits"], parameters={"publish_default_plan": False})
    shared_node(*DYNAMICS, services=["/compute_dynamics"])
    add, thread = executor_with
    node, relay = add("malformed_dynamics_client"), add("malformed_dynamics")
    from heeltoe_optimizer.ros.service_client import ServiceClient

    real = ServiceClient(relay, ComputeDynamics, "compute_dynamics")

    def spoil(request, response):
        answered = real.call(request, 30.0)
        if request.cycles:  # the handshake passes untouched
            answer(answered)
        return answered

    from rclpy.callback_groups import ReentrantCallbackGroup
    relay.create_service(ComputeDynamics, "spoiled_compute_dynamics", spoil, callback_group=ReentrantCallbackGroup())
    thread.start()
    loop = evaluator(node, EvaluationSettings(), dynamics_service="spoiled_compute_dynamics")
    try:
        with pytest.raises(ServiceLoopError, match=reason):
            loop.evaluate([GaitParameters(), dataclasses.replace(GaitParameters(), speed=1.2 / 3.6)])
    finally:
        loop.close()
        real.destroy()
