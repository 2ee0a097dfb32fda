"""pattern_io export --walk N: the complete walk of a stored pattern, with foot phases."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait
from heeltoe_optimizer.genetic import GAConfig
from heeltoe_optimizer.optimum_pattern import walking_pattern
from heeltoe_patterns.pattern_io import csv_columns, main, walk_csv_columns
from heeltoe_patterns.pattern_store import PatternStore
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.walk import WalkSegment

MODEL = load_robot_model()
SPEED = 1.0 / 3.6


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    settings = EvaluationSettings(split="constrained")
    params = GaitParameters.table3(MODEL, speed=SPEED)
    pattern = walking_pattern(params, evaluate_gait(params, MODEL, settings), MODEL, settings, GAConfig(), seed=0)
    path = tmp_path_factory.mktemp("walk") / "store.sqlite"
    with PatternStore(path, MODEL.fingerprint) as opened:
        opened.put(pattern)
    return path


def export(store: Path, tmp_path: Path, cycles: int) -> tuple[list[list[str]], dict]:
    csv_path, json_path = tmp_path / "walk.csv", tmp_path / "walk.json"
    assert main(["export", "--store", str(store), "--objective", "min_energy", "--speed", repr(SPEED),
                 "--csv", str(csv_path), "--json", str(json_path), "--walk", str(cycles)]) == 0
    with csv_path.open() as handle:
        return list(csv.reader(handle)), json.loads(json_path.read_text())


def test_walk_export_holds_start_cycles_and_stop_with_foot_phases(store: Path, tmp_path: Path) -> None:
    rows, document = export(store, tmp_path, 3)
    header = rows[0]
    assert header == walk_csv_columns() and header[:len(csv_columns())] == csv_columns()
    assert header[-3:] == ["right_foot.phase [FootPhase]", "left_foot.phase [FootPhase]", "segment [WalkSegment]"]
    values = np.array([[float(x) for x in row] for row in rows[1:]])
    time, segment = values[:, 0], values[:, -1].astype(int)
    phases = values[:, -3:-1].astype(int)
    # Rest to rest: every velocity (joints and base) exactly zero in the first and last rows.
    velocity = slice(1 + 9, 1 + 18)
    assert np.all(values[0, velocity] == 0.0) and np.all(values[-1, velocity] == 0.0)
    # Start, cycles and stop in order, each present; both feet flat while standing.
    assert segment[0] == WalkSegment.START and segment[-1] == WalkSegment.STOP
    assert np.all(np.diff(segment) >= 0) and set(segment) == {0, 1, 2}
    assert np.all(phases[segment != WalkSegment.CYCLES] == FootPhase.FLAT)
    # Three cycles: each foot swings three times.
    for side in (0, 1):
        assert np.count_nonzero(np.diff((phases[:, side] == FootPhase.SWING).astype(int)) == 1) == 3
    assert document["walk"]["cycles"] == 3
    assert document["walk"]["junctions"][0] == pytest.approx(time[segment == WalkSegment.CYCLES][0], abs=0.005)
    assert document["walk"]["double_support_split"] == "constrained"
    assert len(document["arrays"]["zmp"]["values"]) == len(rows) - 1


def test_walk_export_refuses_zero_cycles(store: Path, tmp_path: Path, capsys) -> None:
    assert main(["export", "--store", str(store), "--objective", "min_energy", "--speed", repr(SPEED),
                 "--csv", str(tmp_path / "a.csv"), "--json", str(tmp_path / "a.json"), "--walk", "0"]) == 1
    assert "--walk needs at least 1 cycle" in capsys.readouterr().err


def test_a_walk_export_is_not_imported_as_a_pattern(store: Path, tmp_path: Path, capsys) -> None:
    export(store, tmp_path, 1)
    assert main(["import", "--store", str(tmp_path / "other.sqlite"), "--csv", str(tmp_path / "walk.csv"),
                 "--json", str(tmp_path / "walk.json")]) == 1
    assert "not a heeltoe_pattern/1 document" in capsys.readouterr().err  # its format is "...+walk"
