"""Opening a v1 store (arrays in one .npz blob) or a v2 store (no realisability) migrates it to the
current layout and keeps every pattern; v2 patterns stay unrealisable (never checked)."""

from __future__ import annotations

import io
import json
import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest

from heeltoe_patterns.pattern_store import (
    APPLICATION_ID,
    SCHEMA_VERSION,
    ForeignStoreError,
    PatternNotFoundError,
    PatternStore,
    _content_checksum,
)

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from heeltoe_testing.store_support import MODEL_FINGERPRINT, OTHER_FINGERPRINT, assert_same_pattern, make_pattern

V1_LAYOUT = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE patterns (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    model_fingerprint TEXT NOT NULL,
    objective TEXT NOT NULL,
    speed REAL NOT NULL,
    parameters_json TEXT NOT NULL,
    metrics_json TEXT NOT NULL,
    joint_names_json TEXT NOT NULL,
    provenance_json TEXT NOT NULL,
    arrays_npz BLOB NOT NULL,
    UNIQUE (objective, speed)
);
"""


def write_v1_store(path: Path, patterns: list, fingerprint: str = MODEL_FINGERPRINT) -> list[int]:
    """A store in the v1 layout, written by hand the way v1 wrote it."""
    conn = sqlite3.connect(path)
    conn.executescript(V1_LAYOUT)
    conn.executemany(
        "INSERT INTO meta VALUES (?, ?)",
        [("application", "heeltoe_pattern_store"), ("model_fingerprint", fingerprint)],
    )
    ids = []
    for pattern in patterns:
        blob = io.BytesIO()
        np.savez(blob, **pattern.arrays)
        cursor = conn.execute(
            "INSERT INTO patterns (model_fingerprint, objective, speed, parameters_json, metrics_json,"
            " joint_names_json, provenance_json, arrays_npz) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (
                pattern.model_fingerprint, pattern.objective, pattern.speed,
                json.dumps(dict(pattern.parameters)), json.dumps(pattern.metrics.to_dict()),
                json.dumps(list(pattern.joint_names)), json.dumps(pattern.provenance.to_dict()),
                blob.getvalue(),
            ),
        )
        ids.append(cursor.lastrowid)
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.execute("PRAGMA user_version = 1")
    conn.commit()
    conn.close()
    return ids


def test_v1_store_is_migrated_keeping_every_pattern(tmp_path: Path) -> None:
    path = tmp_path / "v1.sqlite"
    patterns = [make_pattern(1, "min_energy", 0.3), make_pattern(2, "max_stability", 0.45)]
    ids = write_v1_store(path, patterns)
    with PatternStore(path, MODEL_FINGERPRINT, create=False) as store:
        for pattern_id, pattern in zip(ids, patterns):
            migrated = store.get(pattern.objective, pattern.speed)
            assert migrated.id == pattern_id
            assert_same_pattern(migrated, pattern)
        assert store.integrity_problems() == []
        assert store.put(make_pattern(3, "min_energy", 0.6)) > max(ids)
    conn = sqlite3.connect(path)
    try:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 4  # v1 -> v2 -> v3 (realisable) -> v4 (fronts)
        columns = {row[1] for row in conn.execute("PRAGMA table_info(patterns)")}
        assert "arrays_npz" not in columns and "checksum" in columns
        assert conn.execute("SELECT count(*) FROM pattern_arrays").fetchone()[0] == 3 * 9
    finally:
        conn.close()


def test_foreign_v1_store_is_refused_and_left_unmigrated(tmp_path: Path) -> None:
    path = tmp_path / "v1.sqlite"
    write_v1_store(path, [make_pattern(1, fingerprint=OTHER_FINGERPRINT)], fingerprint=OTHER_FINGERPRINT)
    with pytest.raises(ForeignStoreError):
        PatternStore(path, MODEL_FINGERPRINT)
    conn = sqlite3.connect(path)
    try:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == 1
    finally:
        conn.close()


V2_LAYOUT = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE patterns (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    model_fingerprint TEXT NOT NULL,
    objective TEXT NOT NULL,
    speed REAL NOT NULL,
    created_utc TEXT NOT NULL,
    parameters_json TEXT NOT NULL,
    metrics_json TEXT NOT NULL,
    joint_names_json TEXT NOT NULL,
    provenance_json TEXT NOT NULL,
    checksum TEXT NOT NULL,
    UNIQUE (objective, speed)
);
CREATE TABLE pattern_arrays (
    pattern_id INTEGER NOT NULL REFERENCES patterns(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    dtype TEXT NOT NULL,
    shape_json TEXT NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (pattern_id, name)
);
"""


def write_v2_store(path: Path, patterns: list) -> list[int]:
    """A store in the v2 layout, as v2 wrote it: metrics without any realisability keys, even
    for a pattern v2 called feasible (the v2 checksum scheme is unchanged in v3)."""
    conn = sqlite3.connect(path)
    conn.executescript(V2_LAYOUT)
    conn.executemany("INSERT INTO meta VALUES (?, ?)",
                     [("application", "heeltoe_pattern_store"), ("model_fingerprint", MODEL_FINGERPRINT)])
    ids = []
    for pattern in patterns:
        metrics = pattern.metrics.to_dict()
        del metrics["realisable"], metrics["checks"]
        metrics["feasible"] = True
        documents = {"parameters": json.dumps(dict(pattern.parameters), sort_keys=True),
                     "metrics": json.dumps(metrics, sort_keys=True),
                     "joint_names": json.dumps(list(pattern.joint_names), sort_keys=True),
                     "provenance": json.dumps(pattern.provenance.to_dict(), sort_keys=True)}
        checksum = _content_checksum(MODEL_FINGERPRINT, pattern.objective, pattern.speed, documents, pattern.arrays)
        cursor = conn.execute(
            "INSERT INTO patterns (model_fingerprint, objective, speed, created_utc, parameters_json, metrics_json,"
            " joint_names_json, provenance_json, checksum) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (MODEL_FINGERPRINT, pattern.objective, pattern.speed, pattern.provenance.created_utc,
             documents["parameters"], documents["metrics"], documents["joint_names"], documents["provenance"],
             checksum))
        for name, array in pattern.arrays.items():
            conn.execute("INSERT INTO pattern_arrays VALUES (?, ?, ?, ?, ?)",
                         (cursor.lastrowid, name, array.dtype.str, json.dumps(list(array.shape)), array.tobytes()))
        ids.append(cursor.lastrowid)
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.execute("PRAGMA user_version = 2")
    conn.commit()
    conn.close()
    return ids


def test_v2_store_keeps_its_patterns_marked_unchecked_and_unrealisable(tmp_path: Path) -> None:
    path = tmp_path / "v2.sqlite"
    patterns = [make_pattern(1, "min_energy", 0.3), make_pattern(2, "max_stability", 0.45)]
    ids = write_v2_store(path, patterns)
    with PatternStore(path, MODEL_FINGERPRINT, create=False) as store:
        for pattern_id, pattern in zip(ids, patterns):
            migrated = store.get(pattern.objective, pattern.speed)
            assert migrated.id == pattern_id
            assert np.array_equal(migrated.arrays["q"], pattern.arrays["q"])
            assert migrated.metrics.feasible  # as v2 stored it
            assert not migrated.metrics.realisable and migrated.metrics.checks == ()  # never checked
            with pytest.raises(PatternNotFoundError, match="no realisable"):
                store.get(pattern.objective, pattern.speed, realisable_only=True)
        assert [(s.realisable, s.checks_passed, s.checks_failed) for s in store.list()] == [(False, (), ())] * 2
        assert store.integrity_problems() == []
    conn = sqlite3.connect(path)
    try:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert conn.execute("SELECT realisable FROM patterns").fetchall() == [(0,), (0,)]
    finally:
        conn.close()
