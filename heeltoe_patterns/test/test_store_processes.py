"""The store across processes: a reader during writes, and writers killed with SIGKILL.

Run as a script, this file is the writer child: ``writer STORE FIRST_SEED`` puts patterns
with seeds FIRST_SEED, FIRST_SEED+1, ... (each at its own speed) until killed, printing
``committed <id> <seed>`` after each commit.
"""

from __future__ import annotations

import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # test modules do not import each other under importlib mode

from heeltoe_patterns.pattern_store import PatternStore  # noqa: E402
from heeltoe_testing.store_support import MODEL_FINGERPRINT, assert_same_pattern, make_pattern  # noqa: E402

OBJECTIVES = ("min_energy", "max_stability")


def seed_pattern(seed: int):
    """The pattern the writer child puts for ``seed``."""
    return make_pattern(seed, OBJECTIVES[seed % 2], speed=0.1 + 0.001 * seed)


def run_writer(store_path: str, first_seed: int) -> None:
    with PatternStore(store_path, MODEL_FINGERPRINT) as store:
        print("ready", flush=True)
        seed = first_seed
        while True:
            pattern_id = store.put(seed_pattern(seed))
            print(f"committed {pattern_id} {seed}", flush=True)
            seed += 1


def start_writer(store_path: Path, first_seed: int) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    process = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "writer", str(store_path), str(first_seed)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    assert process.stdout.readline().strip() == "ready", process.stderr.read()
    return process


def committed_seeds(output: str) -> dict[int, int]:
    """``id -> seed`` of every line the writer printed whole."""
    result = {}
    for line in output.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "committed":
            result[int(parts[1])] = int(parts[2])
    return result


def test_reader_sees_only_complete_patterns_while_writer_writes(tmp_path: Path) -> None:
    store_path = tmp_path / "patterns.sqlite"
    PatternStore(store_path, MODEL_FINGERPRINT).close()
    writer = start_writer(store_path, 0)
    seen: set[int] = set()
    try:
        with PatternStore(store_path, MODEL_FINGERPRINT) as reader:
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline and len(seen) < 40:
                for summary in reader.list():
                    stored = reader.get_by_id(summary.id)  # verifies the stored checksum
                    assert_same_pattern(stored, seed_pattern(stored.provenance.seed))
                    seen.add(summary.id)
    finally:
        writer.kill()
        writer.wait()
    assert len(seen) >= 5, "the reader saw too few patterns to mean anything"


def test_writer_killed_at_random_moments_loses_nothing_committed(tmp_path: Path) -> None:
    rng = random.Random(20260512)
    store_path = tmp_path / "patterns.sqlite"
    expected: dict[int, int] = {}
    verified: set[int] = set()
    next_seed = 0
    for _trial in range(6):
        writer = start_writer(store_path, next_seed)
        time.sleep(rng.uniform(0.05, 0.5))
        writer.send_signal(signal.SIGKILL)
        output = writer.stdout.read()  # not communicate(): it would skip lines already buffered
        assert writer.wait() == -signal.SIGKILL
        printed = committed_seeds(output)
        expected.update(printed)
        conn = sqlite3.connect(store_path)
        try:
            assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        finally:
            conn.close()
        with PatternStore(store_path, MODEL_FINGERPRINT) as store:
            assert store.integrity_problems() == []
            stored = {s.id: s for s in store.list()}
            missing = set(expected) - set(stored)
            assert not missing, f"committed patterns lost: {sorted(missing)}"
            for pattern_id in set(stored) - verified:
                pattern = store.get_by_id(pattern_id)
                assert_same_pattern(pattern, seed_pattern(pattern.provenance.seed))
                if pattern_id in expected:
                    assert expected[pattern_id] == pattern.provenance.seed
                verified.add(pattern_id)
            extra = set(stored) - set(expected)
            assert len(extra) <= _trial + 1  # at most the one commit per kill that was not yet printed
            next_seed = 1 + max(p.provenance.seed for p in map(store.get_by_id, stored)) if stored else 0
    assert set(expected) <= verified
    assert len(expected) >= 6


if __name__ == "__main__":
    if sys.argv[1] == "writer":
        run_writer(sys.argv[2], int(sys.argv[3]))
