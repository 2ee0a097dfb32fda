"""The Pareto study (pareto_study, ``studies pareto``): end-point gaps, seed spread, files written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from heeltoe_optimizer.genetic import StopReason
from heeltoe_optimizer.optimisation import optimise_gait
from heeltoe_optimizer.pareto import ParetoRecord, ReferencePoint, hypervolume_2d
from heeltoe_optimizer.reproduction import pareto_study, records, report, studies
from heeltoe_optimizer.reproduction.pareto_study import end_point_comparison, seed_spread
from heeltoe_patterns.pattern_store import Objective
from heeltoe_planner.gait_parameters import GaitParameters


def _front(seed, members, hypervolume=0.0):
    """A front at 1 km/h of (energy J/m, margin mm) members; what the comparisons do not read is a placeholder."""
    last = ParetoRecord(generation=0, hypervolume=hypervolume, front_size=len(members), feasible=len(members),
                        min_energy=min(e for e, _ in members), max_margin=max(m for _, m in members), evaluations=1)
    return records.FrontRecord(
        speed_kmh=1.0, speed=studies.KMH, seed=seed,
        members=tuple(records.FrontMemberRecord((), GaitParameters(), e, m) for e, m in members), history=(last,),
        hypervolume=hypervolume, front_size=len(members), generations=0, evaluations=1,
        stop_reason=StopReason.CONVERGED, wall_time_s=1.0, evaluations_per_second=1.0)


def _optimum(objective, energy, margin):
    """A single-objective GA optimum at 1 km/h (energy J/m, margin mm)."""
    return records.SingleObjectiveRecord(speed_kmh=1.0, seed=0, objective=objective, energy_per_metre=energy,
                                         stability_margin_mm=margin, feasible=True, genome=(), evaluations=1,
                                         generations=0, wall_time_s=1.0, evaluations_per_second=1.0)


def test_end_point_gaps_say_how_far_the_optima_lie_behind_the_ends():
    front = _front(0, [(80.0, -100.0), (120.0, 20.0), (200.0, 90.0)])
    behind = end_point_comparison(front, _optimum(Objective.MIN_ENERGY, 85.0, -120.0),
                                  _optimum(Objective.MAX_STABILITY, 210.0, 85.0))
    assert behind.energy_gap == pytest.approx(5.0) and behind.margin_gap == pytest.approx(5.0)
    assert behind.min_energy_optimum_dominated and behind.max_stability_optimum_dominated
    beyond = end_point_comparison(front, _optimum(Objective.MIN_ENERGY, 78.0, -150.0),
                                  _optimum(Objective.MAX_STABILITY, 250.0, 100.0))
    assert beyond.energy_gap == pytest.approx(-2.0) and beyond.margin_gap == pytest.approx(-10.0)
    assert not beyond.min_energy_optimum_dominated and not beyond.max_stability_optimum_dominated


def test_seed_spread_collects_each_seed():
    spread = seed_spread([_front(1, [(90.0, 10.0)], 3.0), _front(0, [(80.0, 30.0), (100.0, 40.0)], 5.0)])
    (entry,) = spread
    assert entry.seeds == (0, 1)
    assert entry.hypervolume == records.Spread(values=(5.0, 3.0), mean=4.0, range=2.0)
    assert entry.min_energy.values == (80.0, 90.0) and entry.max_margin.values == (40.0, 10.0)


def test_quick_study_writes_fronts_records_and_figures(tmp_path):
    argv = ["pareto", "--quick", "--output", str(tmp_path), "--speeds-kmh", "1.0", "--processes", "1",
            "--no-progress"]
    assert studies.main(argv) == 0
    payload = json.loads((tmp_path / "pareto.json").read_text())
    reference = ReferencePoint(**payload["reference"])
    (front,) = payload["fronts"]
    points = [(m["energy_per_metre"], m["stability_margin_mm"]) for m in front["members"]]
    assert front["hypervolume"] == pytest.approx(hypervolume_2d(points, reference))
    assert len(front["history"]) == front["generations"] + 1
    assert {r["objective"] for r in payload["single_objective"]} == {"min_energy", "max_stability"}
    assert (tmp_path / "pareto_fronts.png").stat().st_size > 0 and (tmp_path / "pareto_hypervolume.png").exists()
    report_path = report.render(tmp_path, tmp_path / "report")
    text = report_path.read_text()
    assert "## Energy-stability trade-off: Pareto fronts (NSGA-II)" in text
    assert f"| 1 | 0 | {front['front_size']} | {front['hypervolume']:.0f} |" in text
    assert (tmp_path / "report" / "pareto_fronts.png").exists()
    assert pareto_study.main([str(tmp_path), "--output", str(tmp_path / "report" / "pareto.md")]) == 0
    page = (tmp_path / "report" / "pareto.md").read_text()
    assert "](../pareto_fronts.png)" in page and f"{front['hypervolume']:.0f}" in page


TINY_GA = ["--population", "8", "--max-generations", "2", "--patience", "2", "--speeds-kmh", "1.0",
           "--processes", "1", "--no-progress"]
"""A GA small enough for a test, the sweep's and the pareto study's single-objective runs alike."""


def _pareto_ga_runs(monkeypatch, argv):
    """``studies.main(argv)``: the pareto study's records and how many GA runs it made itself."""
    calls = []

    def counted(*args, **kwargs):
        calls.append(args[0])
        return optimise_gait(*args, **kwargs)

    monkeypatch.setattr(pareto_study, "optimise_gait", counted)
    assert studies.main(argv) == 0
    output = Path(argv[argv.index("--output") + 1])
    payload = json.loads((output / "pareto.json").read_text())
    return payload, len(calls)


def _without_wall_times(records):
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "evaluations_per_second")} for r in records]


@pytest.mark.slow  # three runs of the studies command (GA runs, NSGA-II fronts, the sweep's figures)
def test_the_sweeps_identical_runs_are_reused_and_equal_rerunning_them(tmp_path, monkeypatch):
    rerun, rerun_count = _pareto_ga_runs(monkeypatch, ["pareto", *TINY_GA, "--output", str(tmp_path / "alone")])
    assert rerun_count == 2
    together, together_count = _pareto_ga_runs(monkeypatch, ["sweep", "pareto", *TINY_GA,
                                                             "--output", str(tmp_path / "together")])
    assert together_count == 0  # both taken from the sweep that ran before in the same command
    sweep = json.loads((tmp_path / "together" / "sweep.json").read_text())
    assert sum(run["evaluations"] for run in sweep["runs"]) == sum(
        r["evaluations"] for r in together["single_objective"])
    assert _without_wall_times(together["single_objective"]) == _without_wall_times(rerun["single_objective"])
    assert together["end_points"] == rerun["end_points"]

    # Later, from the sweep file left in the folder: the same reuse.
    later, later_count = _pareto_ga_runs(monkeypatch, ["pareto", *TINY_GA, "--output", str(tmp_path / "together")])
    assert later_count == 0
    assert _without_wall_times(later["single_objective"]) == _without_wall_times(rerun["single_objective"])


@pytest.mark.slow  # a sweep and two pareto studies per case, end to end through the studies command
@pytest.mark.parametrize("sweep_argv, edit, reruns", [
    (["--power-limit", "150"], None, 2),  # another evaluation setting
    (["--patience", "1"], None, 2),  # another GA setting
    ([], "metrics", 1),  # a recorded result its genome no longer scores (other code or model)
])
def test_a_sweep_that_differs_in_anything_is_run_again(tmp_path, monkeypatch, sweep_argv, edit, reruns):
    argv = [*TINY_GA, "--output", str(tmp_path)]
    assert studies.main(["sweep", *argv, *sweep_argv]) == 0
    if edit == "metrics":
        sweep = json.loads((tmp_path / "sweep.json").read_text())
        sweep["runs"][0]["metrics"]["energy_per_metre"] += 1.0
        (tmp_path / "sweep.json").write_text(json.dumps(sweep))
    payload, count = _pareto_ga_runs(monkeypatch, ["pareto", *argv])
    assert count == reruns
    alone, _ = _pareto_ga_runs(monkeypatch, ["pareto", *TINY_GA, "--output", str(tmp_path / "alone")])
    assert _without_wall_times(payload["single_objective"]) == _without_wall_times(alone["single_objective"])
