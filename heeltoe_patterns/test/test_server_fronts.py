"""The pattern server answers from stored Pareto fronts over real DDS: least energy above a margin,
largest margin below an energy, fronts listed; checked against a direct SQL scan of the store."""

from __future__ import annotations

import dataclasses
import json
import sqlite3
import sys
from pathlib import Path

import pytest

from heeltoe_msgs.srv import GetPattern, ListPatterns
from heeltoe_patterns.pattern_store import FRONT_OBJECTIVE, PatternStore

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from test_server_node import MODEL, SERVICES, walking_pattern

KMH = 1.0 / 3.6
REFERENCE = {"energy_per_metre": 300.0, "stability_margin_mm": 0.0}
FRONTS = {  # (energy J/m, margin mm, realisable) per member, two runs at 1 km/h and one at 1.5 km/h
    (KMH, 0): [(84.0, -140.0, True), (97.0, 18.0, True), (103.0, 20.0, True), (121.0, 44.0, True)],
    (KMH, 1): [(99.0, 21.5, True), (98.0, 30.0, False), (160.0, 90.0, True)],
    (1.5 * KMH, 0): [(60.0, 120.0, True)],
}


PHYSICS_PASSED = {"passed": True, "reason": ""}
"""A passed MuJoCo verdict: these synthetic patterns stand for checked ones (the check itself is tested
in test_walk_physics), so the server's default gating serves them."""


CHECKED_SPEED = 1.25 * KMH
CHECKED_FRONT = [  # (energy J/m, margin mm, MuJoCo verdict): failed, never checked, passed; all realisable
    (90.0, 30.0, {"passed": False, "reason": "fell at t = 1.00 s"}),
    (100.0, 40.0, None),
    (120.0, 50.0, PHYSICS_PASSED),
]


def front_member(speed: float, energy: float, margin: float, realisable: bool, physics=PHYSICS_PASSED):
    """A realisable member, or one the optimiser's constraints allowed that failed a realisability check."""
    pattern = walking_pattern("min_energy", speed)
    checks = pattern.metrics.checks if realisable else ({**pattern.metrics.checks[1], "passed": False},)
    metrics = dataclasses.replace(pattern.metrics, energy_per_metre=energy, stability_margin_mm=margin,
                                  realisable=realisable, checks=checks, physics=physics)
    return dataclasses.replace(pattern, objective=FRONT_OBJECTIVE, metrics=metrics)


@pytest.fixture(scope="module")
def front_store(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("fronts") / "patterns.sqlite3"
    with PatternStore(path, MODEL.fingerprint) as store:
        plain = walking_pattern("min_energy", KMH)
        store.put(dataclasses.replace(plain, metrics=dataclasses.replace(plain.metrics, physics=PHYSICS_PASSED)))
        for (speed, seed), members in FRONTS.items():
            store.put_front([front_member(speed, *m) for m in members], seed=seed, hypervolume=float(seed),
                            reference=REFERENCE, settings={})
        store.put_front([front_member(CHECKED_SPEED, energy, margin, True, physics)
                         for energy, margin, physics in CHECKED_FRONT], seed=0, hypervolume=0.0,
                        reference=REFERENCE, settings={})
    return path


@pytest.fixture
def server(shared_node, front_store):
    """One server for the module: every test here only reads."""
    return shared_node("heeltoe_patterns", "pattern_server_node", services=SERVICES,
                      parameters={"store_path": str(front_store), "controller_output": "none"})


def scan(path: Path, speed: float, realisable_only: bool = True) -> list[tuple[int, float, float]]:
    """(id, energy J/m, margin mm) of every (realisable) front member at ``speed``: plain SQL, no heeltoe code."""
    conn = sqlite3.connect(path)
    try:
        rows = conn.execute("SELECT id, metrics_json FROM patterns WHERE front_id IS NOT NULL AND speed = ?",
                            (speed,)).fetchall()
    finally:
        conn.close()
    members = [(pid, json.loads(m)) for pid, m in rows]
    return [(pid, m["energy_per_metre"], m["stability_margin_mm"]) for pid, m in members
            if m["feasible"] and (m["realisable"] or not realisable_only)]


def test_least_energy_with_margin_of_20_mm_at_1_kmh(server, call_service, front_store):
    response = call_service(GetPattern, "/get_pattern",
                            GetPattern.Request(speed=KMH, selection="least_energy", min_margin=0.020))
    assert response.success, response.message
    served = response.pattern.metrics
    allowed = [(energy, pid) for pid, energy, margin in scan(front_store, KMH) if margin >= 20.0]
    least_energy, least_id = min(allowed)
    assert served.stability_margin >= 0.020
    assert served.energy_per_metre == least_energy == 99.0
    with PatternStore(front_store, MODEL.fingerprint, create=False) as store:
        assert store.get_by_id(least_id).front_id == response.front_id != 0
    assert len(response.pattern.joint_trajectory.points) > 0
    unrealisable_too = call_service(GetPattern, "/get_pattern", GetPattern.Request(
        speed=KMH, selection="least_energy", min_margin=0.020, allow_unrealisable=True))
    assert unrealisable_too.success, unrealisable_too.message
    allowed = [energy for _, energy, margin in scan(front_store, KMH, realisable_only=False) if margin >= 20.0]
    assert unrealisable_too.pattern.metrics.energy_per_metre == min(allowed) == 98.0


def test_largest_margin_within_an_energy(server, call_service, front_store):
    response = call_service(GetPattern, "/get_pattern",
                            GetPattern.Request(speed=KMH, selection="largest_margin", max_energy=105.0))
    assert response.success, response.message
    allowed = [margin for _, energy, margin in scan(front_store, KMH) if energy <= 105.0]
    assert 1000.0 * response.pattern.metrics.stability_margin == pytest.approx(max(allowed)) == 21.5
    assert response.pattern.metrics.energy_per_metre <= 105.0


@pytest.mark.parametrize("request_fields, reason", [
    ({"speed": KMH, "selection": "least_energy", "min_margin": 0.5}, "no realisable front member"),
    ({"speed": 2 * KMH, "selection": "least_energy"}, "no Pareto front stored at"),
    ({"speed": KMH, "selection": "cheapest"}, "unknown selection"),
    ({"speed": KMH, "selection": "largest_margin", "max_energy": float("nan")}, "max_energy must be a finite"),
])
def test_unanswerable_selections_are_refused_with_the_reason(server, call_service, request_fields, reason):
    response = call_service(GetPattern, "/get_pattern", GetPattern.Request(**request_fields))
    assert not response.success and reason in response.message
    assert call_service(GetPattern, "/get_pattern", GetPattern.Request(speed=KMH, objective="min_energy")).success


def test_list_patterns_lists_fronts_and_members(server, call_service):
    response = call_service(ListPatterns, "/list_patterns", ListPatterns.Request(objective="pareto"))
    assert response.success, response.message
    assert [(f.speed, f.seed, f.member_count) for f in response.fronts] == sorted(
        [(speed, seed, len(members)) for (speed, seed), members in FRONTS.items()]
        + [(CHECKED_SPEED, 0, len(CHECKED_FRONT))])
    assert sorted((p.front_id, p.front_member) for p in response.patterns) == sorted(
        (front.id, index) for front in response.fronts for index in range(front.member_count))
    assert all(p.objective == "pareto" for p in response.patterns)


def test_a_selection_skips_members_that_did_not_pass_the_physics_check(server, call_service):
    ask = dict(speed=CHECKED_SPEED, selection="least_energy", min_margin=0.020)
    response = call_service(GetPattern, "/get_pattern", GetPattern.Request(**ask))
    assert response.success, response.message
    assert response.pattern.metrics.energy_per_metre == 120.0  # the failed (90) and the unchecked (100) skipped
    anyway = call_service(GetPattern, "/get_pattern", GetPattern.Request(**ask, allow_unverified=True))
    assert anyway.success and anyway.pattern.metrics.energy_per_metre == 90.0
    # Only the failed and the unchecked member cost at most 110 J/m: refused, naming each one's reason.
    refused = call_service(GetPattern, "/get_pattern", GetPattern.Request(
        speed=CHECKED_SPEED, selection="largest_margin", max_energy=110.0))
    assert not refused.success
    assert "no physics-checked" in refused.message and "2 qualify otherwise" in refused.message
    assert "member 0 of front" in refused.message and "fell at t = 1.00 s" in refused.message
    assert "member 1 of front" in refused.message and "never checked" in refused.message


def test_list_patterns_gives_each_patterns_physics_verdict(server, call_service, front_store):
    response = call_service(ListPatterns, "/list_patterns", ListPatterns.Request(objective="pareto"))
    assert response.success, response.message
    conn = sqlite3.connect(front_store)
    try:
        stored = {pid: json.loads(metrics).get("physics") for pid, metrics in
                  conn.execute("SELECT id, metrics_json FROM patterns WHERE front_id IS NOT NULL")}
    finally:
        conn.close()
    for summary in response.patterns:
        physics = stored[summary.id]
        assert summary.physics_checked == (physics is not None)
        assert summary.physics_passed == bool(physics and physics["passed"])
        assert summary.physics_reason == ("never checked" if physics is None else physics["reason"])
    assert sorted(p.physics_reason for p in response.patterns if p.speed == CHECKED_SPEED) == [
        "", "fell at t = 1.00 s", "never checked"]
