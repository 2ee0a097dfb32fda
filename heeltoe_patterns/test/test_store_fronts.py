"""Pareto fronts in the pattern store (schema v3): stored, listed, selected by margin or energy, migrated."""

from __future__ import annotations

import dataclasses
import json
import sqlite3
import sys
from pathlib import Path

import pytest

from heeltoe_optimizer.pareto import ReferencePoint
from heeltoe_optimizer.reproduction.pareto_study import stored_front_records
from heeltoe_optimizer.reproduction.records import PaperOptimum
from heeltoe_optimizer.reproduction.study_figures import fronts_figure
from heeltoe_patterns import pattern_store
from heeltoe_patterns.pattern_io import main, read_exported
from heeltoe_patterns.pattern_store import (
    FRONT_OBJECTIVE,
    InvalidPatternError,
    Objective,
    PatternNotFoundError,
    PatternStore,
)

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from test_store_migration import write_v1_store

from heeltoe_testing.store_support import MODEL_FINGERPRINT, assert_same_pattern, make_pattern

SPEED = 1.0 / 3.6
REFERENCE = {"energy_per_metre": 300.0, "stability_margin_mm": 0.0}


def member(seed: int, energy: float, margin: float, feasible: bool = True, speed: float = SPEED):
    pattern = make_pattern(seed, "min_energy", speed)
    metrics = dataclasses.replace(pattern.metrics, energy_per_metre=energy, stability_margin_mm=margin,
                                  feasible=feasible, reasons=() if feasible else ("contact_forces: pulls",))
    return dataclasses.replace(pattern, objective=FRONT_OBJECTIVE, metrics=metrics)


FRONT_A = [member(1, 80.0, -60.0), member(2, 95.0, 12.0), member(3, 110.0, 21.0), member(4, 150.0, 60.0)]
FRONT_B = [member(5, 99.0, 25.0), member(6, 104.0, 20.0, feasible=False), member(7, 180.0, 75.0)]


def _stored(path: Path) -> PatternStore:
    store = PatternStore(path, MODEL_FINGERPRINT)
    store.put_front(FRONT_A, seed=0, hypervolume=1.0, reference=REFERENCE, settings={"population": 8})
    store.put_front(FRONT_B, seed=1, hypervolume=2.0, reference=REFERENCE, settings={"population": 8})
    store.put(make_pattern(9, "min_energy", SPEED))
    store.put_front([member(8, 10.0, 500.0, speed=2 * SPEED)], seed=0, hypervolume=3.0, reference=REFERENCE,
                    settings={})  # another speed: never a candidate
    return store


def _scan(path: Path, speed: float) -> list[tuple[int, float, float, bool]]:
    """(id, energy, margin, feasible) of every front member at ``speed``, read with plain SQL."""
    conn = sqlite3.connect(path)
    try:
        return [(pid, e, m, bool(f)) for pid, e, m, f in conn.execute(
            "SELECT id, json_extract(metrics_json, '$.energy_per_metre'),"
            " json_extract(metrics_json, '$.stability_margin_mm'), json_extract(metrics_json, '$.feasible')"
            " FROM patterns WHERE front_id IS NOT NULL AND speed = ?", (speed,))]
    finally:
        conn.close()


@pytest.mark.parametrize("min_margin", [-100.0, 0.0, 20.0, 21.0, 59.9])
def test_least_energy_with_a_margin_is_the_least_of_a_direct_scan(tmp_path, min_margin):
    path = tmp_path / "fronts.sqlite"
    with _stored(path) as store:
        chosen = store.select_front_member(SPEED, "least_energy", min_margin_mm=min_margin)
    allowed = [(e, pid) for pid, e, m, feasible in _scan(path, SPEED) if feasible and m >= min_margin]
    assert chosen.id == min(allowed)[1]
    assert chosen.metrics.stability_margin_mm >= min_margin and chosen.objective == FRONT_OBJECTIVE
    assert chosen.front_id is not None and chosen.front_member is not None


@pytest.mark.parametrize("max_energy", [80.0, 100.0, 104.0, 1000.0])
def test_largest_margin_within_an_energy_is_the_largest_of_a_direct_scan(tmp_path, max_energy):
    path = tmp_path / "fronts.sqlite"
    with _stored(path) as store:
        chosen = store.select_front_member(SPEED, "largest_margin", max_energy=max_energy)
    allowed = [(-m, pid) for pid, e, m, feasible in _scan(path, SPEED) if feasible and e <= max_energy]
    assert chosen.id == min(allowed)[1]


def test_fronts_are_listed_with_their_members_in_order(tmp_path):
    with _stored(tmp_path / "fronts.sqlite") as store:
        fronts = store.fronts()
        assert [(f.speed, f.seed, f.member_count, f.hypervolume) for f in fronts] == [
            (SPEED, 0, 4, 1.0), (SPEED, 1, 3, 2.0), (2 * SPEED, 0, 1, 3.0)]
        assert store.fronts(min_speed=1.5 * SPEED) == fronts[2:]
        first = fronts[0]
        members = store.front_members(first.id)
        assert [m.energy_per_metre for m in members] == [80.0, 95.0, 110.0, 150.0]
        for summary, expected in zip(members, FRONT_A):
            assert_same_pattern(store.get_by_id(summary.id), expected)
        assert store.get("min_energy", SPEED).provenance.seed == 9  # the single-objective key is untouched


def test_no_member_satisfies_and_bad_requests_are_refused_with_reasons(tmp_path):
    with _stored(tmp_path / "fronts.sqlite") as store:
        with pytest.raises(PatternNotFoundError, match="margin >= 80 mm"):
            store.select_front_member(SPEED, "least_energy", min_margin_mm=80.0)
        with pytest.raises(PatternNotFoundError, match="stored fronts"):
            store.select_front_member(0.9, "least_energy")
        with pytest.raises(InvalidPatternError, match="selection"):
            store.select_front_member(SPEED, "cheapest")
        before = store.fronts()
        with pytest.raises(InvalidPatternError, match="one speed"):
            store.put_front([member(10, 1.0, 1.0), member(11, 2.0, 2.0, speed=0.5)], seed=0, hypervolume=0.0,
                            reference=REFERENCE, settings={})
        with pytest.raises(InvalidPatternError, match="objective"):
            store.put_front([make_pattern(12)], seed=0, hypervolume=0.0, reference=REFERENCE, settings={})
        assert store.fronts() == before  # nothing half-written


def test_v3_store_is_migrated_to_v4_keeping_every_pattern(tmp_path):
    path = tmp_path / "v3.sqlite"
    patterns = [make_pattern(1, "min_energy", 0.3), make_pattern(2, "max_stability", 0.45)]
    ids = write_v1_store(path, patterns)
    conn = sqlite3.connect(path, isolation_level=None)  # bring it to v3 with the earlier steps, as v3 left it
    conn.execute("BEGIN")
    pattern_store._migrate_v1_to_v2(conn)
    pattern_store._migrate_v2_to_v3(conn)
    conn.execute("UPDATE patterns SET realisable = 1 WHERE objective = 'max_stability'")  # kept across v4
    conn.execute("PRAGMA user_version = 3")
    conn.execute("COMMIT")
    conn.close()
    with PatternStore(path, MODEL_FINGERPRINT, create=False) as store:
        for pattern_id, pattern in zip(ids, patterns):
            migrated = store.get(pattern.objective, pattern.speed)
            assert migrated.id == pattern_id
            assert_same_pattern(migrated, pattern)
        assert store.integrity_problems() == []
        assert store.get("max_stability", 0.45, realisable_only=True).id == ids[1]
        front_id = store.put_front(FRONT_A, seed=0, hypervolume=1.0, reference=REFERENCE, settings={})
        assert store.front_members(front_id)[0].energy_per_metre == 80.0
        replaced = store.put(make_pattern(3, "min_energy", 0.3))  # the key still replaces
        assert store.get("min_energy", 0.3).id == replaced and len(store.list("min_energy")) == 1
    conn = sqlite3.connect(path)
    try:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == 4
        assert conn.execute("PRAGMA foreign_key_check").fetchall() == []
        assert conn.execute("SELECT realisable FROM patterns WHERE id = ?", (ids[1],)).fetchone() == (1,)
        assert conn.execute("SELECT count(*) FROM pattern_arrays").fetchone()[0] == (2 + len(FRONT_A)) * 9
    finally:
        conn.close()


def test_cli_lists_every_pattern_with_energy_and_margin_and_exports_a_member_by_id(tmp_path, capsys):
    path = tmp_path / "fronts.sqlite"
    _stored(path).close()
    assert main(["list", "--store", str(path), "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    conn = sqlite3.connect(path)
    try:
        rows = {pid: (objective, json.loads(metrics)) for pid, objective, metrics in
                conn.execute("SELECT id, objective, metrics_json FROM patterns")}
    finally:
        conn.close()
    assert {p["id"] for p in listing["patterns"]} == set(rows)
    for entry in listing["patterns"]:
        objective, metrics = rows[entry["id"]]
        assert (entry["objective"], entry["energy_per_metre"], entry["stability_margin_mm"]) == (
            objective, metrics["energy_per_metre"], metrics["stability_margin_mm"])
    assert [f["member_count"] for f in listing["fronts"]] == [4, 3, 1]
    assert main(["list", "--store", str(path)]) == 0
    assert "front 1:" in capsys.readouterr().out
    chosen = next(p for p in listing["patterns"] if p["front_id"] == 2 and p["front_member"] == 0)
    csv_path, json_path = tmp_path / "m.csv", tmp_path / "m.json"
    assert main(["export", "--store", str(path), "--id", str(chosen["id"]), "--csv", str(csv_path),
                 "--json", str(json_path)]) == 0
    exported = read_exported(csv_path, json_path)
    tau = FRONT_B[0].arrays["tau"].copy()
    tau[0, 0] = exported.arrays["tau"][0, 0]  # a NaN's payload does not survive text (see test_store_pattern_io)
    assert_same_pattern(exported, dataclasses.replace(FRONT_B[0], arrays={**FRONT_B[0].arrays, "tau": tau}))
    assert main(["export", "--store", str(path), "--id", "999", "--csv", str(csv_path), "--json", str(json_path)]) == 1
    assert "no pattern with id 999" in capsys.readouterr().err
    assert main(["export", "--store", str(path), "--csv", str(csv_path), "--json", str(json_path)]) == 1


def test_stored_fronts_plot_with_the_paper_optima(tmp_path):
    with _stored(tmp_path / "fronts.sqlite") as store:
        records = stored_front_records(store)
    assert [(r.seed, [m.energy_per_metre for m in r.members]) for r in records] == [
        (0, [80.0, 95.0, 110.0, 150.0]), (1, [99.0, 104.0, 180.0]), (0, [10.0])]
    assert records[0].speed_kmh == pytest.approx(1.0)
    optima = [PaperOptimum(speed_kmh=1.0, objective=Objective.MIN_ENERGY, energy_per_metre=84.0,
                           stability_margin_mm=-146.0)]
    path = fronts_figure(records, tmp_path, optima, ReferencePoint(**REFERENCE))
    assert path.stat().st_size > 10_000


def test_verified_only_selection_skips_members_without_a_passed_physics_check(tmp_path):
    """Members as the optimiser stores them with physics_check "all" (verdicts) or "optima" (none)."""
    def checked(pattern, physics):
        return dataclasses.replace(pattern, metrics=dataclasses.replace(pattern.metrics, physics=physics))

    front = [checked(member(21, 70.0, 30.0), {"passed": False, "reason": "left foot tipped 7.0 deg"}),
             member(22, 75.0, 35.0),  # never checked
             checked(member(23, 90.0, 40.0), {"passed": True, "reason": ""})]
    with PatternStore(tmp_path / "fronts.sqlite", MODEL_FINGERPRINT) as store:
        store.put_front(front, seed=0, hypervolume=1.0, reference=REFERENCE, settings={})
        assert store.select_front_member(SPEED, "least_energy").metrics.energy_per_metre == 70.0
        chosen = store.select_front_member(SPEED, "least_energy", verified_only=True)
        assert chosen.metrics.energy_per_metre == 90.0 and chosen.metrics.physics_passed
        with pytest.raises(PatternNotFoundError, match="2 qualify otherwise") as refused:
            store.select_front_member(SPEED, "largest_margin", max_energy=80.0, verified_only=True)
        assert "member 0 of front 1: left foot tipped 7.0 deg" in str(refused.value)
        assert "member 1 of front 1: never checked" in str(refused.value)
        assert [(s.physics_checked, s.physics_passed) for s in store.front_members(1)] == [
            (True, False), (False, False), (True, True)]
