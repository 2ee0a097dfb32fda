"""pattern_io: export to CSV + JSON, import back, and one-line errors with non-zero exits."""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from heeltoe_patterns.pattern_io import csv_columns, main
from heeltoe_patterns.pattern_store import PatternStore

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from heeltoe_testing.store_support import MODEL_FINGERPRINT, assert_same_pattern, make_pattern


@pytest.fixture
def exported(tmp_path: Path):
    pattern = make_pattern(5, "max_stability", 0.45)
    source = tmp_path / "source.sqlite"
    with PatternStore(source, MODEL_FINGERPRINT) as store:
        store.put(pattern)
    csv_path, json_path = tmp_path / "p.csv", tmp_path / "p.json"
    assert main(["export", "--store", str(source), "--objective", "max_stability", "--speed", "0.45",
                 "--csv", str(csv_path), "--json", str(json_path)]) == 0
    return pattern, csv_path, json_path


def test_export_writes_named_columns_with_units(exported) -> None:
    pattern, csv_path, json_path = exported
    with csv_path.open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == csv_columns()
    assert rows[0][:2] == ["time [s]", "right_hip_pitch.position [rad]"]
    assert "hip_x.velocity [m/s]" in rows[0] and "left_ankle_pitch.acceleration [rad/s^2]" in rows[0]
    assert rows[0][-1] == "left_ankle_pitch.torque [N m]"
    assert len(rows) == 1 + pattern.arrays["time"].shape[0]
    assert float(rows[3][1]) == pattern.arrays["q"][2, 0]
    document = json.loads(json_path.read_text())
    assert document["parameters"] == dict(pattern.parameters)
    assert document["provenance"] == pattern.provenance.to_dict()
    assert document["metrics"]["peak_torque"] == dict(pattern.metrics.peak_torque)


def test_import_round_trips_every_array_exactly(exported, tmp_path: Path) -> None:
    pattern, csv_path, json_path = exported
    target = tmp_path / "target.sqlite"
    assert main(["import", "--store", str(target), "--csv", str(csv_path), "--json", str(json_path)]) == 0
    with PatternStore(target, MODEL_FINGERPRINT) as store:
        imported = store.get("max_stability", 0.45)
    # A NaN's payload does not survive text; every other bit does.
    tau = imported.arrays["tau"]
    assert np.isnan(tau[0, 0])
    expected_tau = pattern.arrays["tau"].copy()
    expected_tau[0, 0] = tau[0, 0]
    assert_same_pattern(imported, dataclasses.replace(pattern, arrays={**pattern.arrays, "tau": expected_tau}))


def test_bad_input_exits_non_zero_with_one_line(exported, tmp_path: Path, capsys) -> None:
    _, csv_path, json_path = exported
    source = tmp_path / "source.sqlite"
    cases = [
        (["export", "--store", str(source), "--objective", "fastest", "--speed", "0.45",
          "--csv", str(tmp_path / "a.csv"), "--json", str(tmp_path / "a.json")], "unknown objective"),
        (["export", "--store", str(source), "--objective", "max_stability", "--speed", "0.5",
          "--csv", str(tmp_path / "a.csv"), "--json", str(tmp_path / "a.json")], "0.45..0.45 m/s"),
        (["export", "--store", str(tmp_path / "none.sqlite"), "--objective", "max_stability", "--speed", "0.5",
          "--csv", str(tmp_path / "a.csv"), "--json", str(tmp_path / "a.json")], "no such store"),
        (["import", "--store", str(tmp_path / "t.sqlite"), "--csv", str(json_path), "--json", str(json_path)],
         "header"),
        (["import", "--store", str(tmp_path / "t.sqlite"), "--csv", str(csv_path), "--json", str(csv_path)],
         "not JSON"),
    ]
    for argv, reason in cases:
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("pattern_io: ") and reason in err, err
    foreign = json.loads(json_path.read_text())
    foreign["model_fingerprint"] = "f" * 64
    (tmp_path / "foreign.json").write_text(json.dumps(foreign))
    assert main(["import", "--store", str(tmp_path / "t.sqlite"), "--csv", str(csv_path),
                 "--json", str(tmp_path / "foreign.json")]) == 1
    assert "pattern made for model ffff" in capsys.readouterr().err
