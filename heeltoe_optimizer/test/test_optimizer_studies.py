"""Reproduction studies (quick presets), surface values vs direct evaluations, report verdicts."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from heeltoe_dynamics import compiled_planning
from heeltoe_dynamics.contacts import SPLITS
from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_optimizer.evaluation import EvaluationSettings, evaluate_gait, evaluate_with_dynamics
from heeltoe_optimizer.genetic import GAConfig, StopReason
from heeltoe_optimizer.objectives import EnergyMeasure
from heeltoe_optimizer.reproduction import records, report, studies
from heeltoe_patterns.pattern_store import Objective
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model

MODEL = load_robot_model()
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory) -> Path:
    """All four studies with the quick preset, serially, into one folder."""
    output = tmp_path_factory.mktemp("studies")
    assert studies.main(["all", "--quick", "--processes", "1", "--no-progress", "--output", str(output)]) == 0
    return output


def _strict_json(path: Path) -> dict:
    def refuse(constant: str) -> float:
        raise ValueError(f"non-standard JSON constant {constant}")

    return json.loads(path.read_text(), parse_constant=refuse)


def _assert_pngs(folder: Path, names: list[str]) -> None:
    for name in names:
        data = (folder / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 5000, name


@pytest.mark.slow  # quick_results runs all four studies
def test_quick_sweep_writes_one_complete_record_per_speed_and_objective(quick_results):
    sweep = _strict_json(quick_results / "sweep.json")
    assert sweep["speeds_kmh"] == list(studies.QUICK_SPEEDS_KMH)
    assert sweep["ga"]["population_size"] == studies.QUICK_GA.population_size
    pairs = {(run["speed_kmh"], run["objective"]) for run in sweep["runs"]}
    assert pairs == {(v, o) for v in studies.QUICK_SPEEDS_KMH for o in ("min_energy", "max_stability")}
    for run in sweep["runs"]:
        assert run["split"] == "constrained" == run["metrics"]["double_support_split"]
        assert run["metrics"]["constraints"] == "realisable" and "first_realisable_generation" in run
        assert run["stop_reason"] in ("converged", "max_generations")
        assert run["generations"] == len(run["best_fitness_history"]) - 1 <= studies.QUICK_GA.max_generations
        assert run["evaluations"] >= studies.QUICK_GA.population_size and run["wall_time_s"] > 0.0
        assert set(records.parameters_record(GaitParameters())) == set(run["parameters"])
        # The recorded metrics are those of the recorded parameters.
        metrics = evaluate_gait(records.parameters_from_record(run["parameters"]), MODEL, EvaluationSettings())
        assert run["metrics"]["energy_per_metre"] == pytest.approx(metrics.energy_per_metre, rel=1e-12)
        assert run["metrics"]["stability_margin_mm"] == pytest.approx(metrics.stability_margin_mm, rel=1e-12)
    _assert_pngs(quick_results, ["fig10_sweep_objectives.png", "fig11_sweep_parameters.png", "sweep_convergence.png"])


@pytest.mark.slow  # quick_results runs all four studies
def test_quick_surface_swing_mid_and_split_files_are_well_formed(quick_results):
    surface = _strict_json(quick_results / "surface.json")["surfaces"][0]
    assert surface["label"] == "table3" and len(surface["q_ff"]) == 3
    feasible = sum(map(sum, surface["feasible"]))
    assert surface["infeasible_count"] == 9 - feasible
    assert sum(surface["violation_counts"].values()) >= surface["infeasible_count"]
    swing = _strict_json(quick_results / "swing_mid.json")
    assert {c["swing_mid_x_ratio"] for c in swing["cases"]} == {0.5, 1.0}
    assert {t["swing_mid_x_ratio"] for t in swing["traces"]} == {0.5, 1.0}
    split = _strict_json(quick_results / "split.json")
    assert len(split["gaits"]) == len(studies.QUICK_SPEEDS_KMH) + 4  # Table 3 per speed + the sweep's optima
    for gait in split["gaits"]:
        assert set(gait["metrics"]) == {"pseudoinverse", "constrained"}
        assert gait["metrics"]["constrained"]["double_support_split"] == "constrained"
    _assert_pngs(quick_results, ["fig12_energy_surface_table3.png", "fig13_stability_surface_table3.png",
                                 "swing_mid_zmp.png", "split_energy.png"])


@pytest.mark.slow  # quick_results runs all four studies
def test_report_renders_from_quick_results(quick_results, tmp_path):
    path = report.render(quick_results, tmp_path)
    text = path.read_text()
    assert text.startswith("# Reproduction") and text.count("python -m heeltoe_optimizer.reproduction.studies all --quick") == 1
    assert "python -m heeltoe_optimizer.reproduction.report --results" in text
    assert (tmp_path / "fig10_sweep_objectives.png").exists()
    assert sum(line.startswith("| 13 |") for line in text.splitlines()) == 3 and "12 / Eq. 20" in text
    assert "**the realisable setting**" in text and "## Realisability of the main sweep's optima" in text
    # The studies' wall time: the sum of the times their files record, each named.
    times = {name: json.loads((quick_results / file).read_text())["wall_time_s"]
             for name, file in studies.FILES.items() if (quick_results / file).exists()}
    assert set(times) == set(studies.ALL_STUDIES)
    assert f"Wall time of the studies: {sum(times.values()):.0f} s (" in text
    assert all(f"{name} {seconds:.0f} s" in text for name, seconds in times.items())


@pytest.mark.slow  # quick_results runs all four studies
def test_report_sets_a_realisable_sweep_beside_the_main_one(quick_results, tmp_path):
    sweep = _strict_json(quick_results / "sweep.json")
    rows = report.realisability_rows(records.SweepFile.from_json(sweep))
    for run, row in zip(sweep["runs"], rows):  # each row is the optimum's own full check
        direct = evaluate_gait(records.parameters_from_record(run["parameters"]), MODEL,
                               EvaluationSettings(objective=run["objective"]))
        assert row.realisable == direct.realisable == run["metrics"]["realisable"]
        assert row.energy_physical == direct.energy_per_metre
    text = report.render(quick_results, tmp_path, realisable_sweep=quick_results).read_text()
    section = text.split("## Paper setting against realisable setting")[1]
    assert section.count("| +0.0% | +0.0% |") == len(studies.QUICK_SPEEDS_KMH)  # the same sweep on both sides
    assert report.main(["--results", str(quick_results), "--output", str(tmp_path), "--realisable-sweep",
                        str(tmp_path / "absent")]) == 2


def test_surface_grid_values_equal_direct_evaluations():
    base = GaitParameters.table3(MODEL, studies.KMH)
    settings = EvaluationSettings()
    q_ff = [math.radians(4.0), math.radians(7.0)]
    q_fb = [0.0, math.radians(7.0), math.radians(12.0)]
    surface = studies.run_surface(base, q_ff, q_fb, settings, "table3")
    for i, fb in enumerate(q_fb):
        for j, ff in enumerate(q_ff):
            params = dataclasses.replace(base, q_ff=ff, q_fb=fb, toe_roll_start_ratio=1.0 if fb == 0.0 else 0.7)
            direct = evaluate_gait(params, MODEL, settings)
            for key in ("energy_per_metre", "stability_margin_mm"):
                value = getattr(surface, key)[i][j]
                expected = getattr(direct, key)
                assert (value is None and math.isnan(expected)) or value == pytest.approx(expected, rel=1e-12)
            assert surface.feasible[i][j] == direct.feasible
            assert surface.violations[i][j] == tuple(str(v.kind) for v in direct.violations)
    best = surface.argmin_energy_feasible
    feasible_energies = [surface.energy_per_metre[i][j] for i in range(3) for j in range(2) if surface.feasible[i][j]]
    assert best is not None and best.energy_per_metre == min(feasible_energies)


def test_surface_parameters_remove_and_restore_rolling():
    table3 = GaitParameters.table3(MODEL)
    flat = studies.surface_parameters(table3, 0.0, 0.0)
    assert (flat.heel_roll_ratio, flat.toe_roll_start_ratio) == (0.0, 1.0)
    rolled = studies.surface_parameters(flat, math.radians(5.0), math.radians(6.0))
    assert (rolled.heel_roll_ratio, rolled.toe_roll_start_ratio) == (0.3, 0.7)
    assert studies.angle_grid(0.0, 20.0, 1.0)[-1] == pytest.approx(math.radians(20.0))
    assert len(studies.angle_grid(0.0, 20.0, 1.0)) == 21


# --- report verdicts on synthetic results --------------------------------------------------
# Synthetic results are written as the files hold them (JSON) and read through the records,
# as the report reads a results folder; what a claim does not read is filled with placeholders.

SETTINGS = records.StudySettings.of(EvaluationSettings())


def _run(speed: float, objective: str, energy: float, margin: float, step: float, q_ff_deg: float,
         q_fb_deg: float, hip_min: float, feasible: bool = True) -> dict:
    parameters = GaitParameters(step_length=step, q_ff=math.radians(q_ff_deg), q_fb=math.radians(q_fb_deg),
                                hip_height_min=hip_min, hip_height_max=hip_min + 0.02)
    metrics = records.StudyMetrics(energy_per_metre=energy, energy_per_metre_absolute=None, net_work_per_metre=None,
                                   stability_margin_mm=margin, peak_torque={}, peak_power={}, feasible=feasible,
                                   violations=(), reasons=(), double_support_split="constrained")
    return records.SweepRun(
        speed_kmh=speed, speed=speed * studies.KMH, objective=Objective(objective), seed=0, best_genome=(),
        best_fitness=energy, parameters=parameters, metrics=metrics, generations=0,
        stop_reason=StopReason.CONVERGED, evaluations=1, resumed_from=None, best_fitness_history=(), wall_time_s=1.0,
        split="constrained").to_json()


def _paper_like_sweep() -> dict:
    """Trends as the paper describes them: every sweep claim should agree."""
    runs = []
    for k, speed in enumerate((0.5, 1.0, 1.5, 2.0)):
        runs.append(_run(speed, "min_energy", 80 + 10 * k, -20, 0.2 + 0.1 * k, 5 + 2 * k, 5 + 2 * k, 0.72))
        runs.append(_run(speed, "max_stability", 150, 60, 0.4, 20 - 2 * k, 20 - 2 * k, 0.68))
    return records.SweepFile(command="synthetic", quick=True, speeds_kmh=(0.5, 1.0, 1.5, 2.0),
                             objectives=(Objective.MIN_ENERGY, Objective.MAX_STABILITY), ga=GAConfig(), seed=0,
                             processes=1, settings=SETTINGS).to_json() | {"runs": runs}


def _sweep(sweep: dict) -> records.SweepFile:
    return records.SweepFile.from_json(sweep)


def test_sweep_claims_agree_on_paper_like_trends_and_differ_on_reversed_ones():
    sweep = _paper_like_sweep()
    claims = report.evaluate_claims(_sweep(sweep), None, None)
    assert [c.verdict for c in claims] == ["agrees"] * 7, [(c.figure, c.heeltoe) for c in claims]

    reversed_sweep = copy.deepcopy(sweep)
    for run in reversed_sweep["runs"]:
        p, m = run["parameters"], run["metrics"]
        k = [0.5, 1.0, 1.5, 2.0].index(run["speed_kmh"])
        if run["objective"] == "min_energy":
            m["energy_per_metre"], m["stability_margin_mm"] = 200.0, 80.0
            p["step_length"] = 0.5 - 0.1 * k
            p["q_ff"] = p["q_fb"] = math.radians(25.0 - k)  # larger than max stability's, gap grows with speed
            p["hip_height_min"] = 0.60
    claims = report.evaluate_claims(_sweep(reversed_sweep), None, None)
    assert [c.verdict for c in claims] == ["differs"] * 7, [(c.figure, c.heeltoe) for c in claims]
    assert all(c.reason for c in claims)


def test_seed_sweeps_are_judged_beside_the_main_one(tmp_path):
    main_sweep = {**_paper_like_sweep(), "seed": 0}
    other = copy.deepcopy(main_sweep)
    other["seed"] = 1
    for run in other["runs"]:  # seed 1 found a worse min-energy optimum with a shorter step at 2 km/h
        if run["objective"] == "min_energy" and run["speed_kmh"] == 2.0:
            run["metrics"]["energy_per_metre"] += 7.5
            run["parameters"]["step_length"] = 0.1
    section = "\n".join(report._seed_section([_sweep(main_sweep), _sweep(other)]))
    rows = {line.split(" | ")[0]: line for line in section.splitlines() if line.startswith("| 11a")}
    assert rows["| 11a"].endswith("| agrees | differs |")  # the step-length trend rests on that one optimum
    assert "| 2 | min_energy | 110.0 | 117.5 | 7.5 |" in section
    assert "| 0.5 | max_stability | 60.0 | 60.0 | 0.0 |" in section
    assert report.main(["--results", str(tmp_path), "--output", str(tmp_path), "--seed-sweeps",
                        str(tmp_path / "absent")]) == 2


def test_sweep_claims_skip_infeasible_speeds_and_report_undecided():
    sweep = _paper_like_sweep()
    for run in sweep["runs"]:
        run["metrics"]["feasible"] = run["speed_kmh"] == 0.5
    verdicts = {c.figure: c.verdict for c in report.evaluate_claims(_sweep(sweep), None, None)}
    assert verdicts["10c-d"] == verdicts["11a"] == "undecided"
    assert verdicts["10a"] == verdicts["10b"] == "agrees"


def _surface(margin_of, energy_of, feasible_of=lambda ff, fb: True) -> dict:
    grid = list(range(0, 21, 2))
    return {
        "label": "table3", "speed": studies.KMH, "speed_kmh": 1.0,
        "base_parameters": records.parameters_record(GaitParameters()),
        "q_ff": [math.radians(v) for v in grid], "q_fb": [math.radians(v) for v in grid],
        "stability_margin_mm": [[margin_of(ff, fb) for ff in grid] for fb in grid],
        "energy_per_metre": [[energy_of(ff, fb) for ff in grid] for fb in grid],
        "energy_per_metre_absolute": [[None for _ in grid] for _ in grid],
        "feasible": [[feasible_of(ff, fb) for ff in grid] for fb in grid],
        "violations": [[[] for _ in grid] for _ in grid], "infeasible_count": 0, "violation_counts": {},
        "argmin_energy_feasible": None, "argmin_energy_planned": None, "settings": SETTINGS.to_json(),
    }


def _with_argmin(surface: dict) -> dict:
    best = min(((e, i, j) for i, row in enumerate(surface["energy_per_metre"]) for j, e in enumerate(row)
                if surface["feasible"][i][j]))
    surface["argmin_energy_feasible"] = {"q_ff": surface["q_ff"][best[2]], "q_fb": surface["q_fb"][best[1]],
                                         "energy_per_metre": best[0],
                                         "stability_margin_mm": surface["stability_margin_mm"][best[1]][best[2]]}
    return surface


def _surfaces(surface: dict) -> records.SurfaceFile:
    return records.SurfaceFile.from_json({"study": "surface", "command": "synthetic", "quick": True,
                                          "surfaces": [surface]})


def test_surface_claims_agree_on_the_papers_shape():
    surface = _with_argmin(_surface(lambda ff, fb: 10.0 * (fb - 10) + 0.2 * ff,
                                    lambda ff, fb: 100 + (ff - 8) ** 2 + (fb - 6) ** 2))
    claims = report.evaluate_claims(None, _surfaces(surface), None)
    assert [c.verdict for c in claims] == ["agrees"] * 4, [(c.figure, c.heeltoe) for c in claims]


def test_surface_claims_differ_on_another_shape_and_ignore_infeasible_points():
    # Margin falls with q_fb, grows with q_ff as fast; energy optimum far from 7/7 deg. The points
    # with q_fb < 4 deg are infeasible and would otherwise make the q_fb slope positive.
    surface = _with_argmin(_surface(lambda ff, fb: -1000.0 if fb < 4 else 50.0 - fb + ff,
                                    lambda ff, fb: 100 + (ff - 16) ** 2 + (fb - 16) ** 2,
                                    lambda ff, fb: fb >= 4))
    claims = report.evaluate_claims(None, _surfaces(surface), None)
    assert [c.verdict for c in claims] == ["differs"] * 4, [(c.figure, c.heeltoe) for c in claims]
    assert "q_ff = 16 deg, q_fb = 16 deg" in claims[0].heeltoe


def test_split_claim_threshold():
    def split(changes: list[float]) -> records.SplitFile:
        gaits = tuple(records.SplitRow(f"gait {k}", 1.0, GaitParameters(), {}, {EnergyMeasure.POSITIVE: c})
                      for k, c in enumerate(changes))
        return records.SplitFile("synthetic", True, SPLITS, gaits, SETTINGS)

    assert report.claim_split_changes_energy(split([-0.2, -0.15, 0.01])).verdict == "agrees"
    assert report.claim_split_changes_energy(split([-0.02, 0.05, 0.3])).verdict == "differs"


@pytest.mark.slow  # quick_results runs all four studies
def test_ablation_moves_one_choice_at_a_time(quick_results):
    payload = _strict_json(quick_results / "ablation.json")
    names = [variant["variant"] for variant in payload["variants"]]
    assert names[0] == "paper setting" and len(names) == 8
    assert [variant["choice"] for variant in payload["variants"]] == [
        "baseline", "split", "x_am", "x_am", "centre of mass", "interpolation", "interpolation", "interpolation"]
    # Each interpolation variant changes only the interpolation from the paper setting.
    baseline_settings = payload["variants"][0]["surface"]["settings"]
    changed = [{key for key, value in variant["surface"]["settings"].items() if baseline_settings[key] != value}
               for variant in payload["variants"][5:]]
    assert changed == [{"pitch_interpolation"}, {"pitch_interpolation"}, {"swing_interpolation"}]
    urdf = load_robot_model(quick_results / "ablation_anthropometric_com.urdf")
    assert urdf.right.thigh.com[1] == pytest.approx(-0.433 * MODEL.right.thigh_length, abs=1e-6)
    assert urdf.right.shank.com[1] == pytest.approx(-0.433 * MODEL.right.shank_length, abs=1e-6)
    assert urdf.trunk == MODEL.trunk and urdf.right.foot == MODEL.right.foot  # nothing else moved
    rows = report.ablation_rows(records.AblationFile.from_json(payload))
    assert rows[0].argmin_moved_deg == 0.0
    # Eq. 15's ZMP does not depend on the split: the margin surface is the same (the feasible
    # masks may differ through the power penalty, which sees the split's torques).
    paper, constrained = (next(v["surface"] for v in payload["variants"] if v["variant"] == name)
                          for name in ("paper setting", "constrained split"))
    assert paper["stability_margin_mm"] == constrained["stability_margin_mm"]


def test_interpolation_spread_covers_the_baseline_and_the_interpolation_variants_only():
    def row(choice, margin, slope, moved):
        return report.AblationRow(variant=choice, choice=choice, argmin_deg=None, energy=None, base_margin=margin,
                                  slope_fb=slope, slope_ff=0.0, argmin_moved_deg=moved, slope_fb_change=0.0)

    rows = [row("baseline", -20.0, -1.0, 0.0), row("split", -90.0, -9.0, 7.0),
            row("interpolation", -26.5, -0.4, 1.0), row("interpolation", -18.0, -1.5, math.sqrt(2.0))]
    spread = report.interpolation_spread(rows)
    assert spread == report.InterpolationSpread(variants=3, margin=(-26.5, -18.0), slope_fb=(-1.5, -0.4),
                                                argmin_moved_deg=math.sqrt(2.0))
    assert report.interpolation_spread(rows[:2]) is None  # an ablation run before the interpolation variants


def test_the_interpolation_setting_reaches_the_planner():
    params = GaitParameters.table3(MODEL, studies.KMH)
    default = EvaluationSettings(split="pseudoinverse", constraints="paper")
    other = dataclasses.replace(default, interpolation=studies.INTERPOLATION_VARIANTS[0][1])
    _, planned = evaluate_with_dynamics(params, MODEL, other)
    # The evaluation plans with the compiled planner, whose samples differ from the numpy
    # planner's in the last bit (<= 4.4e-16, test_compiled_planning), and solves the first
    # step's dynamics, mirroring the second's (mirror_steps): compare like with like.
    direct = compute_dynamics(compiled_planning.plan_cycle(params, MODEL, interpolation=other.interpolation),
                              split="pseudoinverse", mirror_steps=True)
    np.testing.assert_array_equal(planned.zmp_kinematic, direct.zmp_kinematic)
    _, original = evaluate_with_dynamics(params, MODEL, default)
    assert np.abs(original.zmp_kinematic - planned.zmp_kinematic).max() > 1e-3  # m: a different motion


RECORD_OF_STUDY = {kind.STUDY: kind for kind in (records.SweepFile, records.SurfaceFile, records.SwingMidFile,
                                                 records.SplitFile, records.AblationFile, records.ParetoFile)}
COMMITTED_RESULTS = sorted((Path(__file__).parents[2] / "docs" / "reproduction").glob("**/*.json"))


def test_every_committed_results_file_reads_back_as_written():
    """docs/reproduction's files, several written before fields existed (the sweeps before the
    realisability fields, most before the settings recorded constraints): each read as its
    study's record writes back exactly the JSON it came from, byte for byte (fields it lacks
    stay absent)."""
    assert {path.relative_to(COMMITTED_RESULTS[0].parent).as_posix() for path in COMMITTED_RESULTS} >= {
        "sweep.json", "surface.json", "swing_mid.json", "split.json", "ablation.json", "seed1/sweep.json",
        "seed2/sweep.json", "realisable/sweep.json", "pareto_seeds/pareto.json", "pareto_speeds/pareto.json"}
    for path in COMMITTED_RESULTS:
        text = path.read_text()
        data = json.loads(text)
        record = RECORD_OF_STUDY[data["study"]].from_json(data)
        assert record.to_json() == data, path
        assert json.dumps(record.to_json(), indent=1, allow_nan=False) + "\n" == text, path
    sweep = records.read_study(COMMITTED_RESULTS[0].parent / "sweep.json", records.SweepFile)
    assert sweep.runs and sweep.runs[0].metrics.constraints is None and sweep.settings.constraints is None


def test_a_results_file_of_another_study_is_refused_by_name(tmp_path):
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps({"study": "surface"}))
    with pytest.raises(ValueError, match="'surface' results file, not 'velocity_sweep'"):
        records.read_study(path, records.SweepFile)


@pytest.mark.slow  # quick_results runs all four studies
def test_the_quick_records_round_trip(quick_results):
    sweep = _strict_json(quick_results / "sweep.json")
    runs = records.SweepFile.from_json(sweep).runs
    assert [run.to_json() for run in runs] == sweep["runs"]
    assert [records.SweepRun.from_json(run.to_json()) for run in runs] == list(runs)
    assert all(run.metrics.constraints == "realisable" and run.first_realisable_generation is not None
               for run in runs)
    for path in sorted(quick_results.glob("*.json")):
        data = _strict_json(path)
        record = RECORD_OF_STUDY[data["study"]].from_json(data)
        assert record.to_json() == data and type(record).from_json(record.to_json()) == record, path
