"""The main job's report folder: summary.md and summary.json, the figures from the bag, the optima
against speed, the fronts and every stored pattern's physics verdict."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

from heeltoe_bringup.run_settings import SERVED_CYCLES, RunSettings
from heeltoe_optimizer.evaluation import Constraints
from heeltoe_patterns.pattern_store import OBJECTIVES
from heeltoe_ros.atomic_file import write_atomically


def physics_table(verdicts: Sequence[dict]) -> list[str]:
    """summary.md lines: each stored optimum's verdict, figures and start/stop metrics; front members counted."""
    def segment(figures: dict | None) -> str:
        if figures is None:
            return "-"
        per_metre = figures["energy_per_metre"]
        return (f"{figures['duration_s']:.2f} s, {figures['energy_J']:.1f} J"
                + ("" if per_metre is None else f" ({per_metre:.0f} J/m)")
                + f", margin {figures['stability_margin_mm']:.1f} mm, peak {max(figures['peak_torque'].values()):.0f} N m")

    from heeltoe_optimizer.walk_check import BETWEEN_SAMPLES_RATE  # MuJoCo's import, as the verification's

    def cycles_margins(figures: dict | None) -> str:
        if figures is None:
            return "-"
        between = figures.get("between_samples_margin_mm")  # None, or absent in a pattern stored before the check
        return f"{figures['stability_margin_mm']:.1f} / " + ("-" if between is None else f"{between:.1f}")

    lines = ["## Physics check of every stored optimum (MuJoCo)", "",
             f"Each optimum's complete walk (start from standing, {SERVED_CYCLES} cycles, stop to standing) replayed "
             "with its own torques as feedforward plus joint PD (heeltoe_dynamics.physics_replay); start and stop "
             "metrics under the physical split (energy: positive joint work; margin: smallest ZMP distance to the "
             "support's edges; peak: largest joint torque). The cycles' ZMP margin at the pattern's samples and "
             f"between them (the same walk checked at {BETWEEN_SAMPLES_RATE:.0f} Hz, walk_check.between_samples).", "",
             "| pattern | verdict | drift (mm) | CoP-ZMP RMS (mm) | max trunk pitch (deg) | cycles' margin (mm): "
             "at samples / between | start | stop |",
             "|---|---|---|---|---|---|---|---|"]
    for row in (r for r in verdicts if r["front_id"] is None):
        verdict = "passed" if row["passed"] else f"FAILED: {row['reason']}"
        replayed = row["drift"] is not None  # a walk that could not be planned was never replayed
        figures = (f"{1000 * row['drift']:+.1f} | {1000 * row['cop_zmp_rms']:.1f} | "
                   f"{math.degrees(row['max_trunk_pitch']):.2f}") if replayed else "- | - | -"
        segments = row["segments"] or {}
        lines.append(f"| {row['objective']} at {3.6 * row['speed']:.2f} km/h (id {row['id']}) | {verdict} | "
                     f"{figures} | {cycles_margins(segments.get('cycles'))} | {segment(segments.get('start'))} | "
                     f"{segment(segments.get('stop'))} |")
    members = [r for r in verdicts if r["front_id"] is not None]
    if members:
        lines += ["", f"Front members: {sum(r['checked'] for r in members)} of {len(members)} physics-checked, "
                  f"{sum(r['passed'] for r in members)} passed (the server's front selection skips the others)."]
        lines += [f"- front {r['front_id']} member {r['front_member']} ({3.6 * r['speed']:.2f} km/h): FAILED: "
                  f"{r['reason']}" for r in members if r["checked"] and not r["passed"]]
    return lines + [""]


def front_report(settings: RunSettings, fronts: Sequence[dict], front_request: dict | None
                 ) -> tuple[list[str], list[Path]]:
    """The stored fronts as a figure (paper-setting optima of ``settings.paper_sweep`` marked) and a
    table, and the front request's answer: (summary.md lines, figures)."""
    from heeltoe_optimizer.pareto import ReferencePoint
    from heeltoe_optimizer.reproduction.pareto_study import paper_optima, stored_front_records
    from heeltoe_optimizer.reproduction.records import SweepFile, read_study
    from heeltoe_optimizer.reproduction.study_figures import fronts_figure
    from heeltoe_patterns.pattern_store import PatternStore
    from heeltoe_planner.robot_model import load_robot_model

    with PatternStore(settings.store_path, load_robot_model().fingerprint, create=False) as store:
        records = [dataclasses.replace(record, speed_kmh=round(record.speed_kmh, 6))  # matches the sweep's speeds
                   for record in stored_front_records(store)]
        stored = store.fronts()
        realisable = {front.id: sum(m.realisable for m in store.front_members(front.id)) for front in stored}
        verified = {front.id: sum(m.physics_passed for m in store.front_members(front.id)) for front in stored}
    references = {json.dumps(dict(front.reference), sort_keys=True) for front in stored}
    reference = ReferencePoint(**stored[0].reference) if len(references) == 1 else None
    optima = paper_optima(read_study(settings.paper_sweep, SweepFile) if settings.paper_sweep.exists() else None)
    lines = ["## Pareto fronts: energy against realisability margin (NSGA-II)", "",
             f"Population {settings.front_population}, at most {settings.front_generations} generations, seed "
             f"{settings.seed}, same evaluation path and constraints as the single-objective runs; every member "
             "stored after the physics check of its complete walk. Hypervolume against the "
             "reference point "
             + (f"({reference.energy_per_metre:g} J/m, {reference.stability_margin_mm:g} mm)." if reference
                else "stored with each front.")
             + ("" if optima else f" No paper-setting optima marked ({settings.paper_sweep} not found)."), "",
             "| speed (km/h) | members (non-dominated) | realisable | passed MuJoCo | hypervolume (J/m x mm) | "
             "least energy (J/m) | largest margin (mm) | time (s) |", "|---|---|---|---|---|---|---|---|"]
    times = {round(3.6 * f["speed"], 6): f["wall_time_s"] for f in fronts}
    for record in records:
        energies = [m.energy_per_metre for m in record.members]
        margins = [m.stability_margin_mm for m in record.members]
        lines.append(f"| {record.speed_kmh:.2f} | {len(record.members)} | {realisable[record.front_id]} | "
                     f"{verified[record.front_id]} | "
                     f"{record.hypervolume:.0f} | {min(energies):.2f} | {max(margins):.1f} | "
                     f"{times.get(record.speed_kmh, math.nan):.0f} |")
    failed = [f for f in fronts if not f["success"] or not f["members"]]
    lines += [f"- front at {3.6 * f['speed']:.2f} km/h: {f['message']}" for f in failed]
    if front_request is not None:
        lines += ["", f"Front request of the sample controller ({front_request['asked']}): " + (
            f"{front_request['message']}, {front_request['energy_per_metre']:.2f} J/m, margin "
            f"{front_request['stability_margin_mm']:.1f} mm; passed the physics check."
            if front_request["success"] else f"refused: {front_request['message']}.")]
    figures = []
    if records:
        figures.append(fronts_figure(records, settings.report_dir, optima, reference))
        lines += ["", f"![Pareto fronts]({figures[0].name})"]
    return lines + [""], figures


def write_report(settings: RunSettings, summaries: list[dict], served: dict, fronts: Sequence[dict] = (),
                 front_request: dict | None = None, verdicts: Sequence[dict] = ()) -> list[Path]:
    """Figures from the bag, a speed summary figure, the fronts, and summary.md with the key numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from heeltoe_planner.robot_model import load_robot_model
    from heeltoe_recording.bag_analysis import load_run, write_run_figures

    report = settings.report_dir
    figures = write_run_figures(load_run(settings.bag_dir), load_robot_model(), report / "figures")
    figure, (energy_axis, margin_axis) = plt.subplots(1, 2, figsize=(10, 4))
    for objective, colour in zip(OBJECTIVES, ("tab:blue", "tab:red")):
        rows = sorted((s for s in summaries if s["objective"] == objective), key=lambda s: s["speed"])
        speeds = [3.6 * s["speed"] for s in rows]
        energy_axis.plot(speeds, [s["energy_per_metre"] for s in rows], "o-", color=colour, label=objective)
        margin_axis.plot(speeds, [s["stability_margin_mm"] for s in rows], "o-", color=colour, label=objective)
    energy_axis.set(xlabel="speed (km/h)", ylabel="energy per metre (J/m)", title="Energy (cf. Fig. 10a)")
    margin_axis.set(xlabel="speed (km/h)", ylabel="ZMP stability margin (mm)", title="Stability (cf. Fig. 10b)")
    for axis in (energy_axis, margin_axis):
        axis.grid(True)
        axis.legend()
    figure.tight_layout()
    speed_figure = report / "optima_vs_speed.png"
    figure.savefig(speed_figure, dpi=100)
    plt.close(figure)

    setting = ("the PAPER'S SETTING (pseudoinverse split, not physically consistent; only the three printed "
               "penalties): its optima need not be realisable" if settings.constraints == Constraints.PAPER else
               "the realisable setting (every realisability check a constraint, feasibility-first ranking)")
    lines = ["# heeltoe run summary", "",
             f"Population {settings.population_size}, at most {settings.max_generations} generations, seed "
             f"{settings.seed}, double-support split `{settings.double_support_split}`, {setting}; evaluation "
             "through the planner and dynamics services.", "",
             "Per pattern, checked under the physical (constrained) split: the ZMP margin, whether physical contact "
             "forces exist at every sample, the smallest joint-limit headroom, the energy, and whether every "
             "realisability check passes.", "",
             "| objective | speed (km/h) | energy (J/m, run's split) | energy (J/m, physical) | margin (mm) | contact "
             "forces | joint-limit headroom (deg) | realisable | first realisable generation | D_c (m) | "
             "q_fb (deg) | q_ff (deg) | Z_h min/max (m) | generations |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        p, physical = s["parameters"], s["physical"]
        first = s["first_realisable_generation"]
        lines.append(f"| {s['objective']} | {3.6 * s['speed']:.2f} | {s['energy_per_metre']:.2f} | "
                     f"{physical.get('energy_per_metre', math.nan):.2f} | "
                     f"{physical.get('stability_margin_mm', math.nan):.1f} | {physical.get('contact', '-')} | "
                     f"{physical.get('joint_limit_headroom_deg', math.nan):.1f} | "
                     f"{'yes' if physical['realisable'] else 'NO'} | {first if first >= 0 else '-'} | "
                     f"{p['step_length']:.3f} | {math.degrees(p['q_fb']):.1f} | {math.degrees(p['q_ff']):.1f} | "
                     f"{p['hip_height_min']:.3f}/{p['hip_height_max']:.3f} | {s['generations']} |")
    failures = [(s, reason) for s in summaries for reason in s["physical"].get("failed", [])]
    if failures:
        lines += ["", "Why the unrealisable ones are not realisable:", ""]
        lines += [f"- {s['objective']} {3.6 * s['speed']:.2f} km/h: {reason}" for s, reason in failures]
    lines += ["", f"Served to the sample controller: min_energy at {3.6 * served['speed']:.2f} km/h, "
              f"{served['points']} trajectory points, "
              + ("accepted by the joint_trajectory_controller rules." if served["accepted"]
                 else f"rejected: {served['rejection']}."),
              f"Its complete walk (start, {SERVED_CYCLES} cycles, stop) in MuJoCo: {served['physics']['summary']}"
              + ("." if served["verified"] else " (served only on request: UNVERIFIED)."), "",
              "![optima against speed](optima_vs_speed.png)", ""]
    lines += physics_table(verdicts) if verdicts else []
    front_lines, front_figures = front_report(settings, fronts, front_request) if fronts else ([], [])
    lines += front_lines
    lines += [f"![{path.stem}](figures/{path.name})" for path in figures if path.suffix == ".png"]
    write_atomically(report / "summary.md", "\n".join(lines) + "\n")
    write_atomically(report / "summary.json", json.dumps(
        {"runs": summaries, "served": {k: v for k, v in served.items() if k != "pattern"}, "fronts": list(fronts),
         "front_request": front_request, "physics": list(verdicts)}, indent=2))
    return [report / "summary.md", speed_figure, *front_figures, *figures]
