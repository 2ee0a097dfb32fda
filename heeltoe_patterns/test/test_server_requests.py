"""The pattern server's request path in-process (no DDS): the stale-request decision and the
reuse of answers while the store is unchanged, with the store changed by another process."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import rclpy
from rclpy.parameter import Parameter

from heeltoe_msgs.srv import GetPattern
from heeltoe_patterns.pattern_store import PatternMetrics, PatternStore, Provenance, WalkingPattern
from heeltoe_patterns.ros.pattern_server_node import DROP, REFUSE, SERVE, PatternServerNode, stale_request_decision
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model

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
def server(tmp_path):
    store_path = tmp_path / "patterns.sqlite3"
    with PatternStore(store_path, MODEL.fingerprint) as store:
        store.put(pattern(0.2, 100.0))
        store.put(pattern(0.3, 130.0))
    context = rclpy.Context()
    rclpy.init(context=context)
    node = PatternServerNode(context=context, parameter_overrides=[
        Parameter("store_path", value=str(store_path)), Parameter("controller_output", value="none")])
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
