"""Reproduction report: each claim of Sections 5-6 side by side with what the studies find.

    python -m heeltoe_optimizer.reproduction.report --results DIR --output docs/reproduction/ [--seed-sweeps DIR ...]
        [--realisable-sweep DIR]

reads ``sweep.json``, ``surface.json``, ``swing_mid.json`` and ``split.json`` written by
``heeltoe_optimizer.reproduction.studies`` into DIR, copies their PNGs to the output folder if it is
another one, and writes ``report.md`` there; sweeps with other GA seeds (each in its own
folder) are judged beside the main one.  Each claim is decided by a criterion fixed
in this module (slope signs, comparisons of means, a fixed tolerance), stated in the
report next to the numbers it was applied to; a claim without enough data to decide
(e.g. fewer than three speeds where both optima are feasible) is "undecided".

Every sweep optimum is also checked for realisability (heeltoe_optimizer.realisability,
under the physical split), whatever setting found it; ``--realisable-sweep`` names a
sweep run under the realisable setting, set side by side with the main one: the energy
cost of realisability per speed and the generations to the first realisable gait.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from heeltoe_dynamics.contacts import Split
from heeltoe_optimizer.evaluation import EvaluationSettings, cached_model, evaluate_gait
from heeltoe_optimizer.objectives import EnergyMeasure
from heeltoe_optimizer.penalties import ViolationKind
from heeltoe_optimizer.reproduction.pareto_study import report_section as pareto_section
from heeltoe_optimizer.reproduction.records import (
    AblationFile,
    File,
    ParetoFile,
    SplitFile,
    StudyFile,
    StudySettings,
    SurfaceFile,
    SurfaceResult,
    SweepFile,
    SweepRun,
    SwingMidFile,
    grid_array,
    number_or_nan,
    read_study,
)
from heeltoe_optimizer.reproduction.studies import FILES
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective

Verdict = Literal["agrees", "differs", "undecided"]

EQ20_ANGLES_DEG = (7.0, 7.0)
"""The paper's energy optimum at 1 km/h (Eq. 20): q_ff, q_fb in degrees."""
EQ20_TOLERANCE_DEG = 2.0
"""Largest distance per angle (deg) from Eq. 20 still counted as the same optimum (two 1-deg grid steps)."""
FLATNESS_RATIO = 1.0 / 3.0
"""The margin is "flat in q_ff" if its fitted q_ff slope is below this fraction of the q_fb slope."""
STABILITY_LOSS_BELOW_DEG = 10.0
"""Fig. 13's claim: margin negative for q_fb below this angle (deg)."""
TENS_OF_PERCENT = 0.10
"""The split "changes energy by tens of percent" if the median |relative change| is at least this."""
MIN_SPEEDS_FOR_TREND = 3


@dataclass(frozen=True)
class Claim:
    """One paper claim, what heeltoe finds, and the verdict of ``criterion``."""

    figure: str
    paper: str
    criterion: str
    heeltoe: str
    verdict: Verdict
    reason: str = ""
    """Why it differs (or what limits the comparison); empty when it agrees."""


def _slope(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of y on x."""
    return float(np.polyfit(np.asarray(x, dtype=float), np.asarray(y, dtype=float), 1)[0])


def paired_optima(sweep: SweepFile) -> list[tuple[float, SweepRun, SweepRun]]:
    """(speed km/h, min-energy run, max-stability run) at each speed where both optima are feasible."""
    by_speed: dict[float, dict[Objective, SweepRun]] = {}
    for run in sweep.runs:
        if run.metrics.feasible:
            by_speed.setdefault(run.speed_kmh, {})[run.objective] = run
    return [(speed, runs[Objective.MIN_ENERGY], runs[Objective.MAX_STABILITY]) for speed, runs in sorted(by_speed.items())
            if len(runs) == 2]


def _deg(run: SweepRun, name: str) -> float:
    """The foot pitch ``name`` ("q_ff" or "q_fb") of a run's gait in degrees."""
    return math.degrees(getattr(run.parameters, name))


def _energy(run: SweepRun) -> float:
    return number_or_nan(run.metrics.energy_per_metre)


def _margin(run: SweepRun) -> float:
    return number_or_nan(run.metrics.stability_margin_mm)


def _verdict(holds: bool) -> Verdict:
    return "agrees" if holds else "differs"


def _too_few(figure: str, paper: str, criterion: str, pairs: int) -> Claim:
    return Claim(figure, paper, criterion, f"{pairs} speed(s) with both optima feasible", "undecided",
                 f"needs at least {MIN_SPEEDS_FOR_TREND} speeds")


# --- sweep claims --------------------------------------------------------------------------


def _own_objective_better_at_every_speed(sweep: SweepFile, objective: Objective, figure: str, paper: str,
                                         criterion: str) -> Claim:
    """Fig. 10a/b: the optimum of ``objective`` beats the other optimum in its own objective
    (less energy, J/m; a larger margin, mm) at every speed where both are feasible."""
    pairs = paired_optima(sweep)
    if not pairs:
        return _too_few(figure, paper, criterion, 0)
    if objective == Objective.MIN_ENERGY:
        rows = [(v, _energy(a), _energy(b)) for v, a, b in pairs]
        holds, unit = all(own < other for _, own, other in rows), "J/m"
    else:
        rows = [(v, _margin(b), _margin(a)) for v, a, b in pairs]
        holds, unit = all(own > other for _, own, other in rows), "mm"
    text = "; ".join(f"{v:g} km/h: {own:.1f} vs {other:.1f} {unit}" for v, own, other in rows)
    return Claim(figure, paper, criterion, text, _verdict(holds),
                 "" if holds else f"the GA did not reach the {objective.replace('_', '-')} optimum at some speed "
                 "(single seed)")


def claim_energy_lower_for_min_energy(sweep: SweepFile) -> Claim:
    return _own_objective_better_at_every_speed(
        sweep, Objective.MIN_ENERGY, "10a", "Min-energy optima consume less energy than max-stability optima at every "
        "speed", "E(min energy) < E(max stability) at every speed where both are feasible")


def claim_margin_higher_for_max_stability(sweep: SweepFile) -> Claim:
    return _own_objective_better_at_every_speed(
        sweep, Objective.MAX_STABILITY, "10b", "Max-stability optima have a larger stability margin than min-energy "
        "optima at every speed", "margin(max stability) > margin(min energy) at every speed where both are feasible")


def claim_larger_angle_for_max_stability(sweep: SweepFile, name: str) -> Claim:
    """Fig. 10c/d: the mean over speeds of ``name`` ("q_ff" or "q_fb") is larger for max stability."""
    pairs = paired_optima(sweep)
    figure = "10c" if name == "q_ff" else "10d"
    paper = f"Max-stability optima use a larger {name} than min-energy optima"
    criterion = f"mean over speeds of {name}(max stability) > mean of {name}(min energy)"
    if not pairs:
        return _too_few(figure, paper, criterion, 0)
    stab = [_deg(b, name) for _, _, b in pairs]
    low = [_deg(a, name) for _, a, _ in pairs]
    holds = float(np.mean(stab)) > float(np.mean(low))
    larger = sum(s > m for s, m in zip(stab, low))
    text = (f"mean {np.mean(stab):.1f} deg (max stability) vs {np.mean(low):.1f} deg (min energy); "
            f"larger at {larger} of {len(pairs)} speeds")
    reason = "" if holds else (f"the min-energy optima choose {name} at least as large as the max-stability ones; "
                               "with this model the margin is limited elsewhere in the cycle")
    return Claim(figure, paper, criterion, text, _verdict(holds), reason)


def claim_optima_converge(sweep: SweepFile) -> Claim:
    pairs = paired_optima(sweep)
    paper = "The heel/toe angles of the two optimisations approach each other as speed rises"
    criterion = "fitted slope of |dq_ff| + |dq_fb| (between the two optima) vs speed < 0"
    if len(pairs) < MIN_SPEEDS_FOR_TREND:
        return _too_few("10c-d", paper, criterion, len(pairs))
    speeds = [v for v, _, _ in pairs]
    gaps = [abs(_deg(a, "q_ff") - _deg(b, "q_ff")) + abs(_deg(a, "q_fb") - _deg(b, "q_fb")) for _, a, b in pairs]
    slope = _slope(speeds, gaps)
    text = (f"slope {slope:+.2f} deg per km/h; gap " + ", ".join(f"{g:.1f}" for g in gaps)
            + f" deg at {', '.join(f'{v:g}' for v in speeds)} km/h")
    return Claim("10c-d", paper, criterion, text, _verdict(slope < 0.0),
                 "" if slope < 0.0 else "the gap does not shrink with speed in this model")


def claim_step_length_grows(sweep: SweepFile) -> Claim:
    runs = sorted((r for r in sweep.runs if r.objective == Objective.MIN_ENERGY and r.metrics.feasible),
                  key=lambda r: r.speed_kmh)
    paper = "The min-energy step length grows with speed"
    criterion = "fitted slope of D_c(min energy) vs speed > 0"
    if len(runs) < MIN_SPEEDS_FOR_TREND:
        return _too_few("11a", paper, criterion, len(runs))
    slope = _slope([r.speed_kmh for r in runs], [r.parameters.step_length for r in runs])
    text = (f"slope {slope:+.3f} m per km/h; D_c " + ", ".join(f"{r.parameters.step_length:.3f}" for r in runs)
            + " m")
    return Claim("11a", paper, criterion, text, _verdict(slope > 0.0),
                 "" if slope > 0.0 else "short steps are cheaper at every speed in this model")


def claim_higher_hips_for_min_energy(sweep: SweepFile) -> Claim:
    pairs = paired_optima(sweep)
    paper = "Min-energy optima walk with higher hips (Z_h-min) than max-stability optima, i.e. straighter knees"
    criterion = "mean over speeds of Z_h-min(min energy) > mean of Z_h-min(max stability)"
    if not pairs:
        return _too_few("11f", paper, criterion, 0)
    low = [a.parameters.hip_height_min for _, a, _ in pairs]
    stab = [b.parameters.hip_height_min for _, _, b in pairs]
    high_low = [a.parameters.hip_height_max for _, a, _ in pairs]
    high_stab = [b.parameters.hip_height_max for _, _, b in pairs]
    holds = float(np.mean(low)) > float(np.mean(stab))
    higher = sum(m > s for m, s in zip(low, stab))
    text = (f"Z_h-min mean {np.mean(low):.3f} m (min energy) vs {np.mean(stab):.3f} m (max stability), "
            f"higher at {higher} of {len(pairs)} speeds; Z_h-max means {np.mean(high_low):.3f} vs "
            f"{np.mean(high_stab):.3f} m")
    return Claim("11f", paper, criterion, text, _verdict(holds),
                 "" if holds else "the max-stability optima here keep the hips at least as high")


# --- surface claims ------------------------------------------------------------------------


def _feasible_margin(surface: SurfaceResult) -> np.ndarray:
    """The margin grid (mm, [i_fb][i_ff]) with infeasible points NaN, as the figures show it."""
    margin = grid_array(surface.stability_margin_mm)
    return np.where(np.array(surface.feasible, dtype=bool), margin, np.nan)


def complete_block(surface: SurfaceResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The margin (mm) on the q_fb rows feasible at every q_ff column that has a feasible point,
    with those q_fb and q_ff values (deg): a rectangle, so averages along either axis are unbiased."""
    margin = _feasible_margin(surface)
    columns = np.isfinite(margin).any(axis=0)
    rows = np.isfinite(margin[:, columns]).all(axis=1)
    return margin[np.ix_(rows, columns)], np.degrees(surface.q_fb)[rows], np.degrees(surface.q_ff)[columns]


def margin_plane(surface: SurfaceResult) -> tuple[float, float]:
    """Least-squares slopes (mm per deg) of margin = c + s_fb q_fb + s_ff q_ff over ``complete_block``."""
    margin, q_fb, q_ff = complete_block(surface)
    grid_fb, grid_ff = np.meshgrid(q_fb, q_ff, indexing="ij")
    design = np.column_stack([np.ones(margin.size), grid_fb.ravel(), grid_ff.ravel()])
    coefficients = np.linalg.lstsq(design, margin.ravel(), rcond=None)[0]
    return float(coefficients[1]), float(coefficients[2])


def marginal_ranges(surface: SurfaceResult) -> tuple[float, float, float]:
    """Over ``complete_block``: ranges (mm) of the margin averaged over q_ff (a function of q_fb)
    and averaged over q_fb (a function of q_ff), and the q_fb (deg) where the first peaks."""
    margin, q_fb, _ = complete_block(surface)
    by_fb, by_ff = margin.mean(axis=1), margin.mean(axis=0)
    return float(np.ptp(by_fb)), float(np.ptp(by_ff)), float(q_fb[int(np.argmax(by_fb))])


def claim_eq20(surface: SurfaceResult) -> Claim:
    paper = f"At 1 km/h the energy optimum of the q_ff x q_fb surface is q_ff = {EQ20_ANGLES_DEG[0]:g} deg, " \
            f"q_fb = {EQ20_ANGLES_DEG[1]:g} deg (Eq. 20)"
    criterion = f"feasible grid argmin within {EQ20_TOLERANCE_DEG:g} deg of Eq. 20 in both angles"
    best = surface.argmin_energy_feasible
    if best is None:
        return Claim("12 / Eq. 20", paper, criterion, "no feasible grid point", "undecided", "")
    q_ff, q_fb = math.degrees(best.q_ff), math.degrees(best.q_fb)
    holds = abs(q_ff - EQ20_ANGLES_DEG[0]) <= EQ20_TOLERANCE_DEG and abs(q_fb - EQ20_ANGLES_DEG[1]) <= EQ20_TOLERANCE_DEG
    energy = grid_array(surface.energy_per_metre)
    grid_ff, grid_fb = np.degrees(surface.q_ff), np.degrees(surface.q_fb)
    at_paper = ""
    j = np.flatnonzero(np.isclose(grid_ff, EQ20_ANGLES_DEG[0]))
    i = np.flatnonzero(np.isclose(grid_fb, EQ20_ANGLES_DEG[1]))
    if i.size and j.size and math.isfinite(energy[i[0], j[0]]):
        e7 = energy[i[0], j[0]]
        at_paper = f"; at (7, 7) deg {e7:.2f} J/m, {100 * (e7 / best.energy_per_metre - 1):.1f} % above it"
    text = (f"argmin q_ff = {q_ff:g} deg, q_fb = {q_fb:g} deg, {best.energy_per_metre:.2f} J/m "
            f"(around {surface.label}){at_paper}")
    reason = "" if holds else (
        "not established: the surface is shallow near its minimum. The energy measure is ruled out (over a "
        "periodic gait the signed work is ~0, so positive work is half the absolute work and both have the same "
        "argmin). The ablations section measures how far the split, x_am, the assumed centres of mass and the "
        "interpolation of foot pitch and swing between knots move it, one at a time")
    return Claim("12 / Eq. 20", paper, criterion, text, _verdict(holds), reason)


BLOCK_TOO_SMALL = "fewer than two q_fb rows and two q_ff columns feasible throughout: no plane to fit"


def _block_too_small(surface: SurfaceResult) -> bool:
    margin, _, _ = complete_block(surface)
    return margin.shape[0] < 2 or margin.shape[1] < 2


def claim_margin_rises_with_q_fb(surface: SurfaceResult) -> Claim:
    paper = "Stability rises with q_fb (Fig. 13)"
    criterion = "fitted plane slope of margin in q_fb > 0 (largest fully feasible rectangle of the grid)"
    if _block_too_small(surface):
        return Claim("13", paper, criterion, BLOCK_TOO_SMALL, "undecided", "")
    s_fb, s_ff = margin_plane(surface)
    _, _, peak = marginal_ranges(surface)
    text = (f"slope {s_fb:+.2f} mm/deg in q_fb ({s_ff:+.2f} mm/deg in q_ff); the margin averaged over q_ff peaks "
            f"at q_fb = {peak:g} deg; around {surface.label}")
    return Claim("13", paper, criterion, text, _verdict(s_fb > 0.0),
                 "" if s_fb > 0.0 else f"the margin rises with q_fb only up to about {peak:g} deg and falls beyond "
                 "it. Cause not established: the assumed centres of mass alone do not explain it (an independent "
                 "model with the same centres of mass finds the margin rising with q_fb, issue 11), and Eq. 15's "
                 "ZMP does not depend on the split; the ablations section measures x_am, the centres of mass and the "
                 "interpolation between knots one at a time, and the margin's spread over interpolations")


def claim_margin_flat_in_q_ff(surface: SurfaceResult) -> Claim:
    paper = "Stability barely changes with q_ff, q_fb matters (Fig. 13)"
    criterion = (f"range over q_ff of the margin averaged over q_fb < {FLATNESS_RATIO:.2g} x range over q_fb of the "
                 "margin averaged over q_ff (largest fully feasible rectangle of the grid)")
    if _block_too_small(surface):
        return Claim("13", paper, criterion, BLOCK_TOO_SMALL, "undecided", "")
    by_fb, by_ff, _ = marginal_ranges(surface)
    holds = by_ff < FLATNESS_RATIO * by_fb
    text = f"{by_ff:.1f} mm over q_ff vs {by_fb:.1f} mm over q_fb (ratio {by_ff / by_fb:.2f}), around {surface.label}"
    return Claim("13", paper, criterion, text, _verdict(holds),
                 "" if holds else "the margin rises steadily with q_ff in this model, by the fraction of the q_fb "
                 "effect shown; cause not established (see the q_fb slope above)")


def claim_stability_lost_below_10(surface: SurfaceResult) -> Claim:
    margin = _feasible_margin(surface)
    q_fb = np.degrees(surface.q_fb)
    rows = q_fb < STABILITY_LOSS_BELOW_DEG
    below = margin[rows][np.isfinite(margin[rows])]
    paper = f"The robot loses stability if q_fb is below {STABILITY_LOSS_BELOW_DEG:g} deg (Fig. 13)"
    criterion = f"margin < 0 at every feasible grid point with q_fb < {STABILITY_LOSS_BELOW_DEG:g} deg"
    if below.size == 0:
        return Claim("13", paper, criterion, "no feasible point below the threshold", "undecided", "")
    holds = bool((below < 0.0).all())
    text = (f"{int((below < 0).sum())} of {below.size} feasible points negative; margins "
            f"{below.min():.1f} to {below.max():.1f} mm, around {surface.label}")
    return Claim("13", paper, criterion, text, _verdict(holds),
                 "" if holds else "with the other parameters at Table 3 values the ZMP stays inside the support "
                 "interval down to the smallest plannable q_fb; the smaller q_fb cannot be planned at all")


# --- split claim ---------------------------------------------------------------------------


def claim_split_changes_energy(split: SplitFile) -> Claim:
    changes = [change for g in split.gaits if (change := g.relative_change[EnergyMeasure.POSITIVE]) is not None]
    paper = "(reading notes) The double-support split changes the energy by tens of percent"
    criterion = f"median |relative change| of positive energy, pseudoinverse -> constrained, >= {TENS_OF_PERCENT:.0%}"
    if not changes:
        return Claim("notes", paper, criterion, "no gait evaluated", "undecided", "")
    magnitude = np.abs(changes)
    median = float(np.median(magnitude))
    text = (f"median {median:.1%}, range {magnitude.min():.1%} to {magnitude.max():.1%} over {len(changes)} gaits; "
            "the constrained split is lower for most")
    return Claim("notes", paper, criterion, text, _verdict(median >= TENS_OF_PERCENT),
                 "" if median >= TENS_OF_PERCENT else "the gaits studied spend little time in double support")


def sweep_claims(sweep: SweepFile) -> list[Claim]:
    """The claims a velocity sweep decides (Fig. 10-11), in the paper's order."""
    return [claim_energy_lower_for_min_energy(sweep), claim_margin_higher_for_max_stability(sweep),
            claim_larger_angle_for_max_stability(sweep, "q_ff"), claim_larger_angle_for_max_stability(sweep, "q_fb"),
            claim_optima_converge(sweep), claim_step_length_grows(sweep), claim_higher_hips_for_min_energy(sweep)]


def evaluate_claims(sweep: SweepFile | None, surfaces: SurfaceFile | None, split: SplitFile | None) -> list[Claim]:
    """Every claim the available results can decide, in the paper's order."""
    claims = sweep_claims(sweep) if sweep is not None else []
    table3 = surfaces.surface("table3") if surfaces is not None else None
    if table3 is not None:
        claims += [claim_eq20(table3), claim_margin_rises_with_q_fb(table3), claim_margin_flat_in_q_ff(table3),
                   claim_stability_lost_below_10(table3)]
    if split is not None:
        claims.append(claim_split_changes_energy(split))
    return claims


# --- markdown ------------------------------------------------------------------------------


def _fmt(value: float | None, digits: int = 1) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _claims_table(claims: Sequence[Claim]) -> list[str]:
    lines = ["| Fig. | Paper | Criterion | heeltoe | Verdict | Why it differs |", "|---|---|---|---|---|---|"]
    for c in claims:
        cells = (c.figure, c.paper, c.criterion, c.heeltoe, f"**{c.verdict}**", c.reason)
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return lines


def unstable_optima(sweep: SweepFile) -> str:
    """A sentence counting the optima whose ZMP leaves the support interval (margin < 0), per objective."""
    parts = []
    for objective in OBJECTIVES:
        runs = [r for r in sweep.runs if r.objective == objective]
        negative = sum(1 for r in runs if (r.metrics.stability_margin_mm or 0.0) < 0.0)
        parts.append(f"{negative} of {len(runs)} {objective} optima")
    return ("Optima with a negative margin (ZMP outside the support interval at some instant): " + ", ".join(parts)
            + ". Eq. 17 with the paper's three penalties does not require the ZMP inside the support interval.")


def _sweep_section(sweep: SweepFile) -> list[str]:
    ga, settings = sweep.ga, sweep.settings
    lines = [
        "## Velocity sweep (Fig. 10, 11)", "",
        f"GA per (speed, objective): population {ga.population_size}, crossover {ga.crossover_probability}, "
        f"mutation {ga.mutation_probability}, at most {ga.max_generations} generations, stop after "
        f"{ga.patience} generations without improvement > {ga.tolerance:g}; seed {sweep.seed} for every run; "
        f"{sweep.processes} processes; split **{settings.split}**, energy measure **{settings.energy_measure}**, "
        f"power limit {settings.power_limit:g} W (assumed), x_am = {settings.swing_mid_x_ratio:g} D_c. "
        f"Total wall time {number_or_nan(sweep.wall_time_s):.0f} s.", "",
        unstable_optima(sweep), "",
        "![Fig. 10 analogue](fig10_sweep_objectives.png)", "", "![Fig. 11 analogue](fig11_sweep_parameters.png)", "",
        "![GA convergence](sweep_convergence.png)", "",
        "| km/h | objective | E (J/m) | E abs (J/m) | margin (mm) | D_c (m) | q_ff (deg) | q_fb (deg) | q_fm (deg) "
        "| x_ed (m) | x_sd (m) | Z_h-min (m) | Z_h-max (m) | gens | stop | evals | wall (s) | split | violations |",
        "|" + "---|" * 19,
    ]
    for r in sweep.runs:
        m, p = r.metrics, r.parameters
        lines.append(
            f"| {r.speed_kmh:g} | {r.objective} | {_fmt(m.energy_per_metre)} | "
            f"{_fmt(m.energy_per_metre_absolute)} | {_fmt(m.stability_margin_mm)} | {p.step_length:.3f} | "
            f"{math.degrees(p.q_ff):.1f} | {math.degrees(p.q_fb):.1f} | {math.degrees(p.q_fm):.1f} | "
            f"{p.x_ed:.3f} | {p.x_sd:.3f} | {p.hip_height_min:.3f} | {p.hip_height_max:.3f} | "
            f"{r.generations} | {r.stop_reason} | {r.evaluations} | {r.wall_time_s:.0f} | {r.split} | "
            f"{', '.join(m.violations) or 'none'} |")
    return lines + [""]


def _seed_section(sweeps: Sequence[SweepFile]) -> list[str]:
    """The sweep claims judged again on sweeps that differ only in the GA seed, and the spread
    of the optima they found: a verdict or an optimum that moves with the seed rests on the
    GA's search, not on the model."""
    seeds = [str(sweep.seed) for sweep in sweeps]
    header = "| " + " | ".join(f"seed {seed}" for seed in seeds) + " |"
    lines = [
        "## GA seeds", "",
        f"The velocity sweep above (seed {seeds[0]}) repeated with seeds {', '.join(seeds[1:])}, all else equal. "
        "Each sweep claim judged on each sweep:", "",
        "| Fig. | Paper " + header, "|---|---|" + "---|" * len(sweeps),
    ]
    for claims in zip(*(sweep_claims(sweep) for sweep in sweeps)):
        lines.append(f"| {claims[0].figure} | {claims[0].paper} | " + " | ".join(c.verdict for c in claims) + " |")
    lines += [
        "", "The optimum each seed found (J/m for min_energy, mm for max_stability) and the spread between the "
        "best and the worst seed:", "",
        "| km/h | objective " + header + " spread |", "|---|---|" + "---|" * (len(sweeps) + 1),
    ]
    for reference in sweeps[0].runs:
        values = []
        for sweep in sweeps:
            match = [r for r in sweep.runs if (r.speed_kmh, r.objective) == (reference.speed_kmh, reference.objective)]
            values.append(match[0].objective_value if match and match[0].metrics.feasible else None)
        known = [v for v in values if v is not None]
        spread = f"{max(known) - min(known):.1f}" if len(known) > 1 else "n/a"
        lines.append(f"| {reference.speed_kmh:g} | {reference.objective} | "
                     + " | ".join(_fmt(v) for v in values) + f" | {spread} |")
    return lines + [""]


def _surface_section(surfaces: SurfaceFile) -> list[str]:
    lines = ["## q_ff x q_fb surfaces at 1 km/h (Fig. 12, 13)", ""]
    for s in surfaces.surfaces:
        grid = np.degrees(s.q_ff)
        base = ("Table 3 values (D_c 0.4 m, x_ed 0.15 D_c, x_sd 0.1 D_c, Z_h 0.87/0.90 leg, q_fm 0)"
                if s.label == "table3" else "the 1 km/h min-energy optimum of the sweep")
        best, planned = s.argmin_energy_feasible, s.argmin_energy_planned
        lines += [
            f"### Around {s.label}", "",
            f"Grid q_ff, q_fb = {grid[0]:g} to {grid[-1]:g} deg ({len(grid)} x {len(grid)} points); other parameters at "
            f"{base}; split **{s.settings.split}**, energy measure {s.settings.energy_measure}. "
            f"Infeasible (hatched): {s.infeasible_count} points, by violation: "
            + (", ".join(f"{k} {v}" for k, v in s.violation_counts.items()) or "none") + ". "
            "An angle of 0 removes that rolling motion (no planned gait at q_fb = 0 or q_ff = 0 counts as "
            "inverse_kinematics when the legs cannot reach).", "",
            "Energy argmin over feasible points: "
            + (f"q_ff {math.degrees(best.q_ff):g} deg, q_fb {math.degrees(best.q_fb):g} deg, "
               f"{best.energy_per_metre:.2f} J/m, margin {best.stability_margin_mm:.1f} mm" if best else "none")
            + "; over all planned points: "
            + (f"q_ff {math.degrees(planned.q_ff):g} deg, q_fb {math.degrees(planned.q_fb):g} deg, "
               f"{planned.energy_per_metre:.2f} J/m." if planned else "none."), "",
            f"![Fig. 12 analogue](fig12_energy_surface_{s.label}.png) "
            f"![Fig. 13 analogue](fig13_stability_surface_{s.label}.png)", "",
        ]
    return lines


def _swing_mid_section(swing_mid: SwingMidFile) -> list[str]:
    lines = [
        "## x_am = D_c/2 (printed) or D_c", "",
        f"Table 3 gait at each speed, split **{swing_mid.settings.split}**. Single-support ZMP offset: ZMP minus "
        "the middle of the support foot's sole interval (mm), min / mean / max over single support.", "",
        "| km/h | x_am / D_c | E (J/m) | margin (mm) | single-support margin (mm) | SS ZMP offset (mm) | violations |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in swing_mid.cases:
        m = c.metrics
        offset = c.single_support_zmp_offset
        offset_text = (f"{1000 * offset.min:.0f} / {1000 * offset.mean:.0f} / {1000 * offset.max:.0f}"
                       if offset else "n/a")
        lines.append(f"| {c.speed_kmh:g} | {c.swing_mid_x_ratio:g} | {_fmt(m.energy_per_metre)} | "
                     f"{_fmt(m.stability_margin_mm)} | {_fmt(c.single_support_margin_mm)} | {offset_text} | "
                     f"{', '.join(m.violations) or 'none'} |")
    return lines + ["", "![ZMP for both x_am](swing_mid_zmp.png)", ""]


def _split_section(split: SplitFile) -> list[str]:
    lines = [
        "## Split sensitivity", "",
        "The same gaits (Table 3 at each speed, and every sweep optimum, which the GA found under the sweep's split) "
        "scored under the pseudoinverse (Eq. 14; NOT physically consistent: its forces may pull and put a flat foot's "
        "CoP outside the foot) and the constrained (Fz >= 0, friction, CoP under the foot) split. "
        "Violations are those of the constrained split (the pseudoinverse split never reports contact violations).", "",
        "| gait | E pseudoinverse (J/m) | E constrained (J/m) | change | constrained violations |",
        "|---|---|---|---|---|",
    ]
    for g in split.gaits:
        pinv, cons = g.metrics[Split.PSEUDOINVERSE], g.metrics[Split.CONSTRAINED]
        change = g.relative_change[EnergyMeasure.POSITIVE]
        lines.append(f"| {g.label} | {_fmt(pinv.energy_per_metre)} | {_fmt(cons.energy_per_metre)} | "
                     f"{'n/a' if change is None else f'{change:+.1%}'} | {', '.join(cons.violations) or 'none'} |")
    return lines + ["", "![Energy under both splits](split_energy.png)", ""]


def setting_text(settings: StudySettings) -> str:
    """Which setting produced a study (results written before settings recorded constraints
    were made with the paper's penalties)."""
    if settings.paper_setting:
        split = settings.split + (" (Eq. 14, not physically consistent)" if settings.split == Split.PSEUDOINVERSE
                                  else "")
        return f"**the paper's setting**: split {split}, only the paper's printed penalties"
    return (f"**the realisable setting**: split {settings.split}, every realisability check a constraint "
            f"(ZMP margin {1000 * number_or_nan(settings.zmp_margin):g} mm), feasibility-first ranking")


def _reproducible_command(study: StudyFile) -> str:
    """The command that made a results file, as it must be typed today (studies now default to
    the realisable setting, so paper-setting results need --paper-setting)."""
    command = study.command
    if (study.settings is None or study.settings.paper_setting) and "--paper-setting" not in command \
            and not isinstance(study, AblationFile):  # the ablation starts from the paper setting itself
        command += " --paper-setting"
    return command


@dataclass(frozen=True)
class RealisabilityRow:
    """A sweep optimum checked under the realisable setting: energy (J/m) under the sweep's own
    split and the physical one, margin (mm), when the ZMP check first fails (s), the fraction of
    samples without physical contact forces, the joint-limit headroom (deg), the failed checks."""

    speed_kmh: float
    objective: Objective
    realisable: bool
    energy_own_split: float | None
    energy_physical: float
    margin_mm: float
    zmp_first_failure_s: float | None
    contact_failing_fraction: float | None
    joint_headroom_deg: float | None
    failed: tuple[str, ...]
    first_realisable_generation: int | None


def realisability_rows(sweep: SweepFile) -> list[RealisabilityRow]:
    """Each optimum of a sweep checked under the realisable setting (constrained split)."""
    model = cached_model(None)
    rows = []
    for run in sweep.runs:
        metrics = evaluate_gait(run.parameters, model, EvaluationSettings(objective=run.objective))
        report = metrics.realisability
        zmp = None if report is None else report.check(ViolationKind.ZMP_MARGIN)
        contact = None if report is None else report.check(ViolationKind.CONTACT_FORCES)
        position = None if report is None else report.check(ViolationKind.JOINT_POSITION)
        rows.append(RealisabilityRow(
            speed_kmh=run.speed_kmh, objective=run.objective, realisable=metrics.realisable,
            energy_own_split=run.metrics.energy_per_metre, energy_physical=metrics.energy_per_metre,
            margin_mm=metrics.stability_margin_mm, zmp_first_failure_s=None if zmp is None else zmp.first_time,
            contact_failing_fraction=None if contact is None else abs(contact.headroom),
            joint_headroom_deg=None if position is None else math.degrees(position.headroom),
            failed=() if report is None else tuple(str(c.kind) for c in report.checks if not c.passed),
            first_realisable_generation=run.first_realisable_generation))
    return rows


def _realisability_section(title: str, rows: Sequence[RealisabilityRow]) -> list[str]:
    lines = [f"## Realisability of the {title} optima", "",
             "Each optimum checked under the physical (constrained) split with every realisability check "
             "(`heeltoe_optimizer/realisability.py`: ZMP 10 mm inside the support, physical contact forces, URDF "
             "joint limits, knee, ground, power).", "",
             "| speed (km/h) | objective | realisable | failed checks | ZMP margin (mm) | ZMP first fails at (s) | "
             "samples without physical contact forces | joint-limit headroom (deg) | energy, own split (J/m) | "
             "energy, physical split (J/m) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        first = row.zmp_first_failure_s
        fraction = row.contact_failing_fraction
        lines.append(f"| {row.speed_kmh:g} | {row.objective} | {'yes' if row.realisable else 'NO'} | "
                     f"{', '.join(row.failed) or 'none'} | {_fmt(row.margin_mm)} | "
                     f"{'-' if first is None else f'{first:.3f}'} | "
                     f"{'-' if fraction is None else f'{100 * fraction:.0f} %'} | {_fmt(row.joint_headroom_deg)} | "
                     f"{_fmt(row.energy_own_split)} | {_fmt(row.energy_physical)} |")
    return lines + [""]


def _side_by_side_section(paper: Sequence[RealisabilityRow], realisable: Sequence[RealisabilityRow],
                          realisable_sweep: SweepFile) -> list[str]:
    ga = realisable_sweep.ga
    lines = ["## Paper setting against realisable setting: the energy cost of realisability", "",
             f"The realisable sweep: {setting_text(realisable_sweep.settings)}; population {ga.population_size}, "
             f"at most {ga.max_generations} generations, seed {realisable_sweep.seed}, the GA's first generation "
             "including Table 3's gait and the stable reference gait (`search_space.REFERENCE_GENOMES`). Energies of "
             "min-energy optima; cost = realisable optimum / paper-setting optimum - 1, the latter under its own "
             "split and under the physical one.", "",
             "| speed (km/h) | paper setting (J/m, pseudoinverse) | paper setting (J/m, physical) | paper optimum "
             "realisable | realisable optimum (J/m) | realisable | cost vs own split | cost vs physical | generations "
             "to first realisable |", "|---|---|---|---|---|---|---|---|---|"]
    by_speed = {row.speed_kmh: row for row in realisable if row.objective == Objective.MIN_ENERGY}
    for row in paper:
        other = by_speed.get(row.speed_kmh)
        if row.objective != Objective.MIN_ENERGY or other is None:
            continue
        own, physical, found = row.energy_own_split, row.energy_physical, other.energy_physical
        first = other.first_realisable_generation
        lines.append(f"| {row.speed_kmh:g} | {_fmt(own)} | {_fmt(physical)} | "
                     f"{'yes' if row.realisable else 'no'} | {_fmt(found)} | "
                     f"{'yes' if other.realisable else 'NO'} | {found / number_or_nan(own) - 1:+.1%} | "
                     f"{found / physical - 1:+.1%} | {'-' if first is None else first} |")
    return lines + [""]


def base_margin(surface: SurfaceResult) -> float | None:
    """The margin (mm) of the surface's base gait (e.g. Table 3's), if its q_ff, q_fb lie on the grid."""
    base = surface.base_parameters
    rows = [i for i, q_fb in enumerate(surface.q_fb) if math.isclose(q_fb, base.q_fb, abs_tol=1e-9)]
    columns = [j for j, q_ff in enumerate(surface.q_ff) if math.isclose(q_ff, base.q_ff, abs_tol=1e-9)]
    if not rows or not columns:
        return None
    return surface.stability_margin_mm[rows[0]][columns[0]]


@dataclass(frozen=True)
class AblationRow:
    """An ablation variant: the modelling choice it varies, the feasible energy argmin (q_ff,
    q_fb deg; J/m), the base gait's margin (mm), the margin plane's slopes (mm/deg), and how far
    the argmin (deg) and the q_fb slope moved from the first variant (the baseline)."""

    variant: str
    choice: str | None
    argmin_deg: tuple[float, float] | None
    energy: float | None
    base_margin: float | None
    slope_fb: float
    slope_ff: float
    argmin_moved_deg: float | None
    slope_fb_change: float


def ablation_rows(ablation: AblationFile) -> list[AblationRow]:
    """Per ablation variant: the modelling choice it varies, the feasible energy argmin (deg,
    J/m), the base gait's margin (mm) and the margin plane's slopes (mm/deg), and how far each
    moved from the first variant (the baseline)."""
    measured = []
    for variant in ablation.variants:
        surface = variant.surface
        best = surface.argmin_energy_feasible
        slope_fb, slope_ff = (math.nan, math.nan) if _block_too_small(surface) else margin_plane(surface)
        argmin = None if best is None else (math.degrees(best.q_ff), math.degrees(best.q_fb))
        measured.append((variant, argmin, best, slope_fb, slope_ff))
    baseline_argmin, baseline_slope = measured[0][1], measured[0][3]
    return [AblationRow(variant=variant.variant, choice=variant.choice, argmin_deg=argmin,
                        energy=None if best is None else best.energy_per_metre, base_margin=base_margin(variant.surface),
                        slope_fb=slope_fb, slope_ff=slope_ff,
                        argmin_moved_deg=None if argmin is None or baseline_argmin is None else math.hypot(
                            argmin[0] - baseline_argmin[0], argmin[1] - baseline_argmin[1]),
                        slope_fb_change=slope_fb - baseline_slope)
            for variant, argmin, best, slope_fb, slope_ff in measured]


@dataclass(frozen=True)
class InterpolationSpread:
    """Over the paper setting and its interpolation variants (``variants`` of them in all): the
    range (min, max) of the base gait's margin (mm) and of the q_fb margin slope (mm/deg), and
    the largest argmin move (deg); None where no variant has one."""

    variants: int
    margin: tuple[float, float] | None
    slope_fb: tuple[float, float] | None
    argmin_moved_deg: float | None


def interpolation_spread(rows: Sequence[AblationRow]) -> InterpolationSpread | None:
    """Over the baseline and the interpolation variants of ``ablation_rows``: the range (min,
    max) of the base gait's margin (mm) and of the q_fb margin slope (mm/deg), and the largest
    argmin move (deg); None without interpolation variants."""
    chosen = [row for row in rows if row.choice in ("baseline", "interpolation")]
    if not any(row.choice == "interpolation" for row in chosen):
        return None
    margins = [row.base_margin for row in chosen if row.base_margin is not None]
    slopes = [row.slope_fb for row in chosen if math.isfinite(row.slope_fb)]
    moves = [row.argmin_moved_deg for row in chosen if row.argmin_moved_deg is not None]
    return InterpolationSpread(variants=len(chosen), margin=(min(margins), max(margins)) if margins else None,
                               slope_fb=(min(slopes), max(slopes)) if slopes else None,
                               argmin_moved_deg=max(moves) if moves else None)


def _ablation_section(ablation: AblationFile) -> list[str]:
    lines = ["## Ablations: one modelling choice at a time (Fig. 12 argmin, Fig. 13 margin slope)", "",
             "The q_ff x q_fb surface around Table 3's gait at 1 km/h, each variant one modelling choice away from "
             "the paper setting (pseudoinverse split, the paper's penalties, x_am = 0.5 D_c, link centres of mass at "
             "mid-length, foot pitch and swing ankle as clamped C2 splines through the paper's knots). The paper asks "
             "only for \"appropriate spline curves\" with continuous speed and acceleration; the interpolation "
             "variants are other C2 curves through the same knots (`heeltoe_planner.foot_trajectory.FootInterpolation`"
             "). Table 3's margin is that of its grid point (q_ff = q_fb = 10 deg).", "",
             "| variant | argmin q_ff, q_fb (deg) | energy there (J/m) | argmin moved (deg) | Table 3 margin (mm) | "
             "margin slope in q_fb (mm/deg) | change | slope in q_ff (mm/deg) |", "|---|---|---|---|---|---|---|---|"]
    rows = ablation_rows(ablation)
    for row in rows:
        argmin = "-" if row.argmin_deg is None else f"{row.argmin_deg[0]:g}, {row.argmin_deg[1]:g}"
        lines.append(f"| {row.variant} | {argmin} | {_fmt(row.energy, 2)} | {_fmt(row.argmin_moved_deg)} | "
                     f"{_fmt(row.base_margin)} | {row.slope_fb:+.2f} | {row.slope_fb_change:+.2f} | "
                     f"{row.slope_ff:+.2f} |")
    spread = interpolation_spread(rows)
    if spread is not None:
        margin, slope = spread.margin, spread.slope_fb
        lines += ["", f"Uncertainty from the interpolation the paper leaves open (the paper setting and its "
                  f"{spread.variants - 1} interpolation variants): Table 3's margin at 1 km/h lies between "
                  + ("-" if margin is None else f"{margin[0]:.1f} and {margin[1]:.1f} mm (spread "
                                                 f"{margin[1] - margin[0]:.1f} mm)")
                  + ", the Fig. 13 margin slope in q_fb between "
                  + ("-" if slope is None else f"{slope[0]:+.2f} and {slope[1]:+.2f} mm/deg (spread "
                                              f"{slope[1] - slope[0]:.2f} mm/deg)")
                  + ", and the Fig. 12 argmin moves by up to " + _fmt(spread.argmin_moved_deg) + " deg."]
    return lines + [""]


def wall_time_line(studies: Mapping[str, StudyFile | None]) -> str:
    """Each study's own wall time (s, the one its file records) and their sum."""
    timed = {name: float(study.wall_time_s) for name, study in studies.items()
             if study is not None and study.wall_time_s is not None}
    if not timed:
        return "Wall time: no study file records one."
    parts = ", ".join(f"{name} {seconds:.0f} s" for name, seconds in timed.items())
    return f"Wall time of the studies: {sum(timed.values()):.0f} s ({parts})."


@dataclass(frozen=True)
class StudyResults:
    """The results files in one ``studies`` output folder (None: that study has not written one)."""

    sweep: SweepFile | None
    surface: SurfaceFile | None
    swing_mid: SwingMidFile | None
    split: SplitFile | None
    pareto: ParetoFile | None
    ablation: AblationFile | None

    @classmethod
    def read(cls, folder: Path) -> StudyResults:
        def read(study: str, kind: type[File]) -> File | None:
            path = folder / FILES[study]
            return read_study(path, kind) if path.exists() else None

        return cls(sweep=read("sweep", SweepFile), surface=read("surface", SurfaceFile),
                   swing_mid=read("swing-mid", SwingMidFile), split=read("split", SplitFile),
                   pareto=read("pareto", ParetoFile), ablation=read("ablation", AblationFile))

    def by_study(self) -> dict[str, StudyFile | None]:
        """Each file by its study's name on the ``studies`` command line, in ``studies.FILES``' order."""
        files: dict[str, StudyFile | None] = {
            "sweep": self.sweep, "surface": self.surface, "swing-mid": self.swing_mid, "split": self.split,
            "pareto": self.pareto, "ablation": self.ablation}
        return {study: files[study] for study in FILES}


def render(results: Path, output: Path, seed_sweeps: Sequence[Path] = (),
           realisable_sweep: Path | None = None) -> Path:
    """Write ``output/report.md`` from the results in ``results`` (copying PNGs across if needed).

    ``seed_sweeps``: folders of further ``studies sweep`` runs with other seeds; their
    claims and optima are set beside the main sweep's.
    """
    found = StudyResults.read(results)
    other_sweeps = [read_study(folder / FILES["sweep"], SweepFile) for folder in seed_sweeps]
    output.mkdir(parents=True, exist_ok=True)
    if results.resolve() != output.resolve():
        for png in results.glob("*.png"):
            shutil.copy2(png, output / png.name)
    claims = evaluate_claims(found.sweep, found.surface, found.split)
    realisable = read_study(realisable_sweep / FILES["sweep"], SweepFile) if realisable_sweep is not None else None
    by_study = found.by_study()
    commands = list(dict.fromkeys(_reproducible_command(p) for p in [*by_study.values(), *other_sweeps, realisable]
                                  if p is not None))
    seed_option = "".join(f" {folder}" for folder in seed_sweeps)
    report_command = (f"python -m heeltoe_optimizer.reproduction.report --results {results} --output {output}"
                      + (f" --seed-sweeps{seed_option}" if seed_sweeps else "")
                      + (f" --realisable-sweep {realisable_sweep}" if realisable_sweep is not None else ""))
    lines = [
        "# Reproduction of Sadedel et al., Sections 5-6", "",
        "Regenerate (results, figures, then this report):", "", "```",
        *commands, report_command, "```", "",
        "Units: energies are positive joint work per metre (J/m) unless marked absolute, margins in mm (Eq. 18, "
        "positive inside the support interval), angles in degrees. Naming follows Section 2.1: q_fb is the rear "
        "foot's toe-roll pitch at the end of double support, q_ff the front foot's heel-strike pitch.", "",
        "## Claims", "",
        f"Verdicts: {sum(c.verdict == 'agrees' for c in claims)} agree, {sum(c.verdict == 'differs' for c in claims)} "
        f"differ, {sum(c.verdict == 'undecided' for c in claims)} undecided. Criteria are fixed in "
        "`heeltoe_optimizer/reproduction/report.py`.", "",
        *_claims_table(claims), "",
        wall_time_line(by_study), "",
    ]
    if found.sweep is not None:
        lines[lines.index("## Claims") + 2:lines.index("## Claims") + 2] = [
            f"The claims are judged on results of {setting_text(found.sweep.settings)}.", ""]
        paper_rows = realisability_rows(found.sweep)
        lines += _sweep_section(found.sweep)
        lines += _realisability_section("main sweep's", paper_rows)
        if realisable is not None:
            realisable_rows = realisability_rows(realisable)
            lines += _realisability_section("realisable sweep's", realisable_rows)
            lines += _side_by_side_section(paper_rows, realisable_rows, realisable)
    if found.sweep is not None and other_sweeps:
        lines += _seed_section([found.sweep, *other_sweeps])
    if found.surface is not None:
        lines += _surface_section(found.surface)
    if found.swing_mid is not None:
        lines += _swing_mid_section(found.swing_mid)
    if found.split is not None:
        lines += _split_section(found.split)
    if found.pareto is not None:
        lines += pareto_section(found.pareto)
    if found.ablation is not None:
        lines += _ablation_section(found.ablation)
    path = output / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m heeltoe_optimizer.reproduction.report", description=__doc__.split("\n")[0])
    parser.add_argument("--results", type=Path, required=True, help="folder the studies wrote")
    parser.add_argument("--output", type=Path, required=True, help="folder for report.md (and copied PNGs)")
    parser.add_argument("--seed-sweeps", type=Path, nargs="*", default=[], metavar="DIR",
                        help="folders of sweeps with other GA seeds, compared with the main one")
    parser.add_argument("--realisable-sweep", type=Path, metavar="DIR",
                        help="folder of a sweep under the realisable setting, set beside the main one")
    arguments = parser.parse_args(argv)
    missing = [folder for folder in arguments.seed_sweeps if not (folder / FILES["sweep"]).exists()]
    if missing:
        print(f"report: no {FILES['sweep']} in {', '.join(map(str, missing))}", file=sys.stderr)
        return 2
    if arguments.realisable_sweep is not None and not (arguments.realisable_sweep / FILES["sweep"]).exists():
        print(f"report: no {FILES['sweep']} in {arguments.realisable_sweep}", file=sys.stderr)
        return 2
    path = render(arguments.results, arguments.output, arguments.seed_sweeps, arguments.realisable_sweep)
    print(path)
    print(next(line for line in path.read_text().splitlines() if line.startswith("Wall time")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
