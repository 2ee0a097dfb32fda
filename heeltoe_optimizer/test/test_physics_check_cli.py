"""physics_check: a parameter file or a stored pattern in, a verdict out, exit codes by outcome."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest

from heeltoe_optimizer.physics_check import FAILED_EXIT, main
from heeltoe_patterns.pattern_io import segment_text
from heeltoe_patterns.pattern_store import PatternStore
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model

sys.path.insert(0, str(Path(__file__).parent))  # test modules do not import each other under importlib mode
from heeltoe_testing.store_support import make_pattern

MODEL = load_robot_model()


def test_parameter_file_check_passes_table3_and_writes_its_figures(tmp_path: Path, capsys) -> None:
    params = tmp_path / "table3.yaml"
    params.write_text("speed: 0.2777777777777778\nwalk:\n  cycles: 1\n")
    figures = tmp_path / "verdict.json"
    assert main(["--params", str(params), "--json", str(figures)]) == 0
    out = capsys.readouterr().out
    assert "physics: PASSED" in out and "start: realisable" in out and "stop: realisable" in out
    document = json.loads(figures.read_text())
    assert document["passed"] is True and document["walk"]["cycles"] == 1
    assert document["parameters"] == dataclasses.asdict(GaitParameters.table3(MODEL))
    assert abs(document["drift"]) < 0.1 and document["fell"] is False
    # Each segment's figures, printed and written: the three durations make up the walk (one
    # sample period more than its last sample's time), the cycle's 2 steps carry the hip the
    # furthest, and each weight shift less than a step.
    segments = document["segments"]
    assert list(segments) == ["start", "cycles", "stop"]
    for name, figures_of_segment in segments.items():
        assert f"{name} figures: {segment_text(figures_of_segment)}" in out.splitlines()
    sample_period = 1.0 / GaitParameters.table3(MODEL).sample_rate
    assert sum(f["duration_s"] for f in segments.values()) == pytest.approx(document["simulated_time"] + sample_period)
    step = GaitParameters.table3(MODEL).step_length
    assert 0.0 < segments["start"]["travel_m"] < step and 0.0 < segments["stop"]["travel_m"] < step
    assert segments["cycles"]["travel_m"] > step


@pytest.mark.slow  # simulates the fall and renders it as a GIF
def test_pd_alone_fails_with_exit_3_and_saves_a_gif(tmp_path: Path, capsys) -> None:
    params = tmp_path / "table3.json"
    params.write_text(json.dumps({"walk": {"cycles": 1}}))
    gif = tmp_path / "walk.gif"
    assert main(["--params", str(params), "--no-feedforward", "--gif", str(gif)]) == FAILED_EXIT
    assert "physics: FAILED (fell at" in capsys.readouterr().out
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_stored_pattern_is_checked_from_its_parameters(tmp_path: Path, capsys) -> None:
    """The store's test pattern has made-up parameters; its walk cannot be planned, which
    the command reports as bad input, naming the planner's reason."""
    pattern = make_pattern(1, "min_energy", 0.3)
    pattern = dataclasses.replace(pattern, model_fingerprint=MODEL.fingerprint,
                                  parameters={"speed": 0.3, "step_length": 5.0})
    store = tmp_path / "store.sqlite"
    with PatternStore(store, MODEL.fingerprint) as opened:
        pattern_id = opened.put(pattern)
    assert main(["--store", str(store), "--id", str(pattern_id)]) == 1
    assert "step_length" in capsys.readouterr().err


@pytest.mark.parametrize(
    "arguments, reason",
    [
        (["--params", "/nonexistent/gait.yaml"], "No such file"),
        (["--store", "/nonexistent/store.sqlite", "--id", "1"], "no such store"),
        (["--store", "/nonexistent/store.sqlite"], "--store needs --id"),
    ],
)
def test_bad_input_exits_1_with_a_one_line_reason(arguments, reason, capsys) -> None:
    assert main(arguments) == 1
    err = capsys.readouterr().err
    assert reason in err and err.count("\n") == 1


@pytest.mark.parametrize("text, reason", [("sped: 1\n", "unknown field(s) sped"), ("- 1\n", "expected a mapping"),
                                          ("speed: fast\n", "speed must be a number"),
                                          ("walk:\n  cycles: 0\n", "cycles")])
def test_bad_parameter_files_exit_1(tmp_path: Path, text, reason, capsys) -> None:
    params = tmp_path / "gait.yaml"
    params.write_text(text)
    assert main(["--params", str(params)]) == 1
    assert reason in capsys.readouterr().err
