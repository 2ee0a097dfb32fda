"""Pattern store: bit-exact round trip, keys and queries, refusals and bad input."""

from __future__ import annotations

import dataclasses
import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest

from heeltoe_patterns.pattern_store import (
    SCHEMA_VERSION,
    CorruptStoreError,
    ForeignStoreError,
    InvalidPatternError,
    NotAStoreError,
    PatternNotFoundError,
    PatternStore,
    PatternStoreError,
    UnknownObjectiveError,
)

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from heeltoe_testing.store_support import MODEL_FINGERPRINT, OTHER_FINGERPRINT, assert_same_pattern, make_pattern


@pytest.fixture
def store_path(tmp_path: Path) -> Path:
    return tmp_path / "patterns.sqlite"


def test_round_trip_is_bit_exact_across_reopen(store_path: Path) -> None:
    pattern = make_pattern(7, "max_stability", 0.35)
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        pattern_id = store.put(pattern)
    with PatternStore(store_path, MODEL_FINGERPRINT, create=False) as store:
        stored = store.get("max_stability", 0.35)
        assert stored.id == pattern_id
        assert_same_pattern(stored, pattern)
        assert store.get_by_id(pattern_id).checksum == stored.checksum
        nan_bits = stored.arrays["tau"][0, 0].tobytes()
        assert nan_bits == np.uint64(0x7FF8_0000_DEAD_BEEF).tobytes()
        assert np.signbit(stored.arrays["tau"][0, 1])
        assert stored.arrays["phase"].dtype == np.int8


def test_store_is_wal_with_full_sync(store_path: Path) -> None:
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        store.put(make_pattern(1))
    conn = sqlite3.connect(store_path)
    try:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 4
        meta = dict(conn.execute("SELECT key, value FROM meta"))
        assert meta["model_fingerprint"] == MODEL_FINGERPRINT
    finally:
        conn.close()


def test_same_key_keeps_newest_write(store_path: Path) -> None:
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        first = store.put(make_pattern(1, speed=0.4))
        newer = make_pattern(2, speed=0.4)
        second = store.put(newer)
        assert second != first
        assert_same_pattern(store.get("min_energy", 0.4), newer)
        assert [s.id for s in store.list()] == [second]
        with pytest.raises(PatternNotFoundError):
            store.get_by_id(first)
        rows = store._conn.execute("SELECT count(*) FROM pattern_arrays WHERE pattern_id = ?", (first,))
        assert rows.fetchone()[0] == 0


def test_queries_exact_nearest_list_and_range(store_path: Path) -> None:
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        for seed, speed in enumerate([0.2, 0.3, 0.5]):
            store.put(make_pattern(seed, "min_energy", speed))
        store.put(make_pattern(9, "max_stability", 0.25))
        assert store.speed_range("min_energy") == (0.2, 0.5)
        assert store.speed_range("max_stability") == (0.25, 0.25)
        assert store.nearest("min_energy", 0.44).speed == 0.5
        assert store.nearest("min_energy", 0.25).speed == 0.2  # tie goes to the slower
        assert store.nearest("min_energy", 0.31, max_distance=0.02).speed == 0.3
        with pytest.raises(PatternNotFoundError):
            store.nearest("min_energy", 0.41, max_distance=0.05)
        assert [s.speed for s in store.list("min_energy", min_speed=0.25)] == [0.3, 0.5]
        assert [(s.objective, s.speed) for s in store.list()] == [
            ("max_stability", 0.25), ("min_energy", 0.2), ("min_energy", 0.3), ("min_energy", 0.5),
        ]
        with pytest.raises(PatternNotFoundError, match=r"0\.2\.\.0\.5 m/s"):
            store.get("min_energy", 0.30000000000000004)
        store.delete("min_energy", 0.3)
        assert [s.speed for s in store.list("min_energy")] == [0.2, 0.5]


def test_empty_objective_reports_none_stored(store_path: Path) -> None:
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        assert store.speed_range("max_stability") is None
        with pytest.raises(PatternNotFoundError, match="none stored"):
            store.nearest("max_stability", 0.3)


def test_foreign_model_is_refused_both_ways(store_path: Path) -> None:
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        store.put(make_pattern(1))
        with pytest.raises(ForeignStoreError):
            store.put(make_pattern(2, speed=0.6, fingerprint=OTHER_FINGERPRINT))
        assert len(store.list()) == 1
    with pytest.raises(ForeignStoreError, match=MODEL_FINGERPRINT):
        PatternStore(store_path, OTHER_FINGERPRINT)


def test_unknown_objective(store_path: Path) -> None:
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        with pytest.raises(UnknownObjectiveError, match="min_energy, max_stability"):
            store.put(make_pattern(1, objective="fastest"))
        with pytest.raises(UnknownObjectiveError):
            store.get("fastest", 0.5)
        with pytest.raises(UnknownObjectiveError):
            store.list("fastest")


@pytest.mark.parametrize(
    "change",
    [
        {"speed": float("nan")},
        {"speed": -0.1},
        {"speed": "fast"},
        {"arrays": {}},
        {"arrays": {"time": np.array(["a", "b"], dtype=object)}},
        {"arrays": {"time": [0.0, 1.0]}},
        {"joint_names": ()},
        {"parameters": {"step_length": "long"}},
        {"metrics": {"energy_per_metre": 1.0}},
    ],
)
def test_bad_patterns_are_rejected_and_nothing_is_written(store_path: Path, change: dict) -> None:
    bad = dataclasses.replace(make_pattern(1), **change)
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        with pytest.raises(InvalidPatternError):
            store.put(bad)
        assert store.list() == []


def test_refuses_files_that_are_not_stores(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello, this is not a database at all" * 10)
    with pytest.raises(NotAStoreError, match="not an SQLite file"):
        PatternStore(text, MODEL_FINGERPRINT)
    other = tmp_path / "other.sqlite"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE things (x)")
    conn.commit()
    conn.close()
    with pytest.raises(NotAStoreError, match="foreign SQLite database"):
        PatternStore(other, MODEL_FINGERPRINT)
    with pytest.raises(PatternStoreError, match="no pattern store"):
        PatternStore(tmp_path / "missing.sqlite", MODEL_FINGERPRINT, create=False)


def test_tampered_content_is_detected(store_path: Path) -> None:
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        pattern_id = store.put(make_pattern(4))
    conn = sqlite3.connect(store_path)
    blob = bytearray(conn.execute(
        "SELECT data FROM pattern_arrays WHERE pattern_id = ? AND name = 'q'", (pattern_id,)
    ).fetchone()[0])
    blob[100] ^= 0x01
    conn.execute(
        "UPDATE pattern_arrays SET data = ? WHERE pattern_id = ? AND name = 'q'", (bytes(blob), pattern_id)
    )
    conn.commit()
    conn.close()
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        with pytest.raises(CorruptStoreError, match="checksum mismatch"):
            store.get("min_energy", 0.5)
        assert any("checksum mismatch" in p for p in store.integrity_problems())


def test_a_zero_byte_file_is_refused_not_recreated(store_path: Path) -> None:
    store_path.write_bytes(b"")
    for create in (True, False):
        with pytest.raises(NotAStoreError, match="0-byte"):
            PatternStore(store_path, MODEL_FINGERPRINT, create=create)
    assert store_path.read_bytes() == b""


def test_a_store_this_process_cannot_write_is_read_only(store_path: Path, monkeypatch) -> None:
    """The seam: ``os.access`` says what this process may write (root's permission override makes a
    chmod useless here; test_server_node has a real read-only filesystem where unshare allows)."""
    from heeltoe_patterns import pattern_store

    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        store.put(make_pattern(3))
    before = store_path.read_bytes()
    monkeypatch.setattr(pattern_store.os, "access", lambda path, mode: mode != pattern_store.os.W_OK)
    with PatternStore(store_path, MODEL_FINGERPRINT, create=False) as store:
        assert store.read_only
        assert_same_pattern(store.get("min_energy", make_pattern(3).speed), make_pattern(3))
        with pytest.raises(PatternStoreError, match="read-only"):
            store.put(make_pattern(5))
        with pytest.raises(PatternStoreError, match="read-only"):
            store.delete("min_energy", make_pattern(3).speed)
    assert store_path.read_bytes() == before


def test_a_read_only_store_needing_migration_says_so(store_path: Path, monkeypatch) -> None:
    from heeltoe_patterns import pattern_store

    with PatternStore(store_path, MODEL_FINGERPRINT):
        pass
    conn = sqlite3.connect(store_path)
    conn.execute("PRAGMA user_version = 1")
    conn.close()
    monkeypatch.setattr(pattern_store.os, "access", lambda path, mode: mode != pattern_store.os.W_OK)
    with pytest.raises(PatternStoreError, match="cannot be migrated"):
        PatternStore(store_path, MODEL_FINGERPRINT, create=False)
