"""The pattern server's request path in-process: the stale-request decision and the reuse of
answers while the store is unchanged, with the store changed by another process (no DDS); the
reception times its executor notes and a Ctrl-C while the executor builds its wait set."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.parameter import Parameter

from heeltoe_msgs.srv import GetPattern
from heeltoe_patterns.pattern_store import PatternMetrics, PatternStore, Provenance, WalkingPattern
from heeltoe_patterns.ros.pattern_server_node import DROP, REFUSE, SERVE, PatternServerNode, stale_request_decision
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model
from heeltoe_ros.timed_services import SingleThreadedTimingExecutor

MODEL = load_robot_model()
PASSED_CHECKS = tuple({"kind": kind, "passed": True, "headroom": 0.01, "unit": "", "first_time": None,
                       "detail": "synthetic"} for kind in ("zmp_margin", "contact_forces", "joint_position"))


class ClientCounter:
    """count_clients for stale_request_decision that records whether it was asked."""

    def __init__(self, clients: int) -> None:
        self.clients, self.asked = clients, 0

    def __call__(self) -> int:
        self.asked += 1
        return self.clients


def test_fresh_request_with_no_client_discovered_is_served_without_asking_the_graph():
    counter = ClientCounter(0)
    assert stale_request_decision(0.2, 1.0, 5.0, "/get_pattern", counter) == (SERVE, "")
    assert counter.asked == 0


def test_request_past_its_deadline_with_no_client_left_is_dropped_unanswered():
    decision, reason = stale_request_decision(1.5, 1.0, 5.0, "/get_pattern", ClientCounter(0))
    assert decision == DROP and "no client of /get_pattern is left" in reason


def test_request_past_its_deadline_with_a_client_is_refused_with_the_reason():
    decision, reason = stale_request_decision(1.5, 1.0, 5.0, "/get_pattern", ClientCounter(1))
    assert decision == REFUSE
    assert "waited 1.50 s" in reason and "request_deadline 1 s" in reason and "overloaded" in reason


def test_request_past_abandon_after_is_dropped_even_with_a_client():
    counter = ClientCounter(3)
    decision, reason = stale_request_decision(6.0, 1.0, 5.0, "/get_pattern", counter)
    assert decision == DROP and "request_abandon_after 5 s" in reason
    assert counter.asked == 0


def test_zero_limits_mean_never():
    assert stale_request_decision(1e6, 0.0, 0.0, "/get_pattern", ClientCounter(0)) == (SERVE, "")


def pattern(speed: float, energy: float, realisable: bool = True) -> WalkingPattern:
    cycle = plan_cycle(GaitParameters(speed=speed, sample_rate=100.0), MODEL)
    peaks = dict.fromkeys(JOINT_NAMES, 1.0)
    return WalkingPattern(
        model_fingerprint=MODEL.fingerprint, objective="min_energy", speed=speed, parameters={},
        metrics=PatternMetrics(energy, 20.0, peaks, peaks, True, realisable=realisable,
                               checks=PASSED_CHECKS if realisable else (), physics={"passed": True, "reason": ""}),
        arrays={"time": cycle.time, "q": cycle.q, "qd": cycle.qd, "qdd": cycle.qdd, "phase": cycle.phase},
        joint_names=JOINT_NAMES, provenance=Provenance("test", 1, {}, "pseudoinverse"))


def in_other_process(store_path: Path, code: str) -> None:
    """Run ``code`` with ``store`` (a PatternStore on ``store_path``) and ``pattern`` in a new interpreter."""
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_server_requests import MODEL, PatternStore, pattern
        store = PatternStore({str(store_path)!r}, MODEL.fingerprint, create=False)
    """) + textwrap.dedent(code)
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)


@pytest.fixture
def server(request, tmp_path):
    """(in-process server node, its store's path); ``request.param`` (indirect parametrisation):
    more parameters."""
    store_path = tmp_path / "patterns.sqlite3"
    with PatternStore(store_path, MODEL.fingerprint) as store:
        store.put(pattern(0.2, 100.0))
        store.put(pattern(0.3, 130.0))
    context = rclpy.Context()
    rclpy.init(context=context)
    parameters = {"store_path": str(store_path), "controller_output": "none", **getattr(request, "param", {})}
    node = PatternServerNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])
    yield node, store_path
    node.destroy_node()
    rclpy.shutdown(context=context)


def ask(node: PatternServerNode, speed: float, allow_unrealisable: bool = False) -> GetPattern.Response:
    request = GetPattern.Request(speed=speed, objective="min_energy", allow_unrealisable=allow_unrealisable)
    return node.handle_get_pattern(request, GetPattern.Response())


def test_a_repeated_request_reuses_its_answer_until_another_process_changes_the_store(server):
    node, store_path = server
    first = ask(node, 0.2)
    assert first.success and first.pattern.metrics.energy_per_metre == 100.0
    assert ask(node, 0.2) is first  # reused, not looked up again
    in_other_process(store_path, "store.put(pattern(0.2, 111.0))")
    replaced = ask(node, 0.2)
    assert replaced is not first and replaced.success and replaced.pattern.metrics.energy_per_metre == 111.0
    in_other_process(store_path, "store.delete('min_energy', 0.2)")
    after_delete = ask(node, 0.2)
    assert not after_delete.success and "outside the stored min_energy range 0.3..0.3" in after_delete.message


def test_an_unrealisable_replacement_is_no_longer_served_and_realisability_is_part_of_the_key(server):
    node, store_path = server
    assert ask(node, 0.2).exact
    in_other_process(store_path, "store.put(pattern(0.2, 90.0, realisable=False))")
    refused_nearest = ask(node, 0.2)
    assert refused_nearest.success and not refused_nearest.exact and refused_nearest.pattern.parameters.speed == 0.3
    assert "not realisable" in refused_nearest.message
    asked_anyway = ask(node, 0.2, allow_unrealisable=True)
    assert asked_anyway.exact and asked_anyway.pattern.metrics.energy_per_metre == 90.0
    assert ask(node, 0.2) is refused_nearest


def test_a_row_corrupted_by_another_process_is_refused_although_its_answer_was_cached(server):
    node, store_path = server
    assert ask(node, 0.2).success
    in_other_process(store_path, """
        with store._write():
            (pid,) = store._conn.execute("SELECT id FROM patterns WHERE speed = 0.2").fetchone()
            store._conn.execute("UPDATE pattern_arrays SET data = zeroblob(length(data)) "
                                "WHERE pattern_id = ? AND name = 'q'", (pid,))
    """)
    for _ in range(2):  # refusals are not cached: each request reads and verifies again
        refused = ask(node, 0.2)
        assert not refused.success and "checksum mismatch" in refused.message


def test_a_ctrl_c_while_the_executor_adds_the_services_to_its_wait_set_stays_a_ctrl_c(server):
    """Ctrl-C raises KeyboardInterrupt at the next Python call.  rclpy's wait set (C++) must be
    given the service's own rcl handle: a Python stand-in reaches C++ through pybind11's conduit,
    which calls Python code, where the interrupt lands, is swallowed by pybind11 and becomes a
    TypeError (the server exited 1 instead of stopping; seen once in the suite).  Here the
    interrupt is raised at the first Python call inside add_service: there must be none."""
    node, _ = server
    for service in (node.get_pattern_service, node.list_patterns_service):
        wait_set = rclpy_implementation.WaitSet(0, 0, 0, 0, 1, 0, node.context.handle)
        handle = service.handle

        def ctrl_c_at_a_python_call(frame, event, arg):
            if event == "call":
                raise KeyboardInterrupt

        sys.setprofile(ctrl_c_at_a_python_call)
        try:
            wait_set.add_service(handle)
        finally:
            sys.setprofile(None)


@pytest.mark.ros  # DDS traffic between two nodes of this process
@pytest.mark.parametrize("server", [{"request_deadline": 0.2}], indirect=True)
def test_the_executor_notes_when_a_request_arrived_so_one_that_waited_is_refused(server):
    node, _ = server
    server_executor = SingleThreadedTimingExecutor(context=node.context)
    server_executor.add_node(node)
    client_node = rclpy.create_node("reception_time_client", context=node.context)
    client_executor = SingleThreadedExecutor(context=node.context)
    client_executor.add_node(client_node)
    client = client_node.create_client(GetPattern, "/get_pattern")

    def spin_both_until(condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            server_executor.spin_once(timeout_sec=0.02)
            client_executor.spin_once(timeout_sec=0.02)
        return condition()

    def ask_over_dds(wait_before_serving: float) -> GetPattern.Response:
        future = client.call_async(GetPattern.Request(speed=0.2, objective="min_energy"))
        time.sleep(wait_before_serving)  # the request waits in the server's queue, nobody spinning it
        assert spin_both_until(future.done, 20.0), "no answer"
        return future.result()

    try:
        assert spin_both_until(lambda: client.service_is_ready() and node.count_clients("/get_pattern") > 0, 20.0)
        waited = ask_over_dds(1.0)
        assert not waited.success and "the request waited" in waited.message, waited.message
        assert "request_deadline 0.2 s" in waited.message
        node.set_parameters([Parameter("request_deadline", value=30.0)])
        assert ask_over_dds(1.0).success  # the same wait within the deadline is served
    finally:
        server_executor.shutdown()
        client_executor.shutdown()
        client_node.destroy_node()
