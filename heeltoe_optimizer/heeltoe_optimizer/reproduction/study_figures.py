"""PNG figures of the reproduction studies (``studies``), drawn from their records (``records``).

Fig. 10 and 11 analogues (optimised objectives and parameters vs speed), Fig. 12 and 13
analogues (energy and margin over q_ff x q_fb, infeasible points hatched), the x_am
comparison and the split comparison.  Angles are shown in degrees, speeds in km/h;
everything else in the payloads' SI units (margin in mm).  Agg canvas only, ~100 dpi.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from heeltoe_dynamics.contacts import Split
from heeltoe_optimizer.pareto import ReferencePoint
from heeltoe_optimizer.reproduction.records import (
    FrontRecord,
    PaperOptimum,
    SplitFile,
    SurfaceFile,
    SurfaceResult,
    SweepFile,
    SweepRun,
    SwingMidFile,
    grid_array,
    number_or_nan,
)
from heeltoe_patterns.pattern_store import Objective

DPI = 100
OBJECTIVE_STYLE = {Objective.MIN_ENERGY: ("tab:blue", "o", "min energy"),
                   Objective.MAX_STABILITY: ("tab:red", "s", "max stability")}


def _figure(rows: int, columns: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    figure = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(figure)
    axes = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).reshape(rows, columns)
    return figure, axes


SweepPanel = tuple[Callable[[SweepRun], float | None], str]
"""A plotted quantity of a sweep run (None: not computable) and its panel's title."""
SWEEP_PANELS_10: tuple[SweepPanel, ...] = (
    (lambda run: run.metrics.energy_per_metre, "a) energy per metre (J/m)"),
    (lambda run: run.metrics.stability_margin_mm, "b) stability margin (mm)"),
    (lambda run: math.degrees(run.parameters.q_ff), "c) q_ff, heel-strike pitch (deg)"),
    (lambda run: math.degrees(run.parameters.q_fb), "d) q_fb, toe-roll pitch (deg)"),
)
SWEEP_PANELS_11: tuple[SweepPanel, ...] = (
    (lambda run: run.parameters.step_length, "a) step length D_c (m)"),
    (lambda run: math.degrees(run.parameters.q_fm), "b) q_fm (deg)"),
    (lambda run: run.parameters.x_ed, "c) x_ed (m)"),
    (lambda run: run.parameters.x_sd, "d) x_sd (m)"),
    (lambda run: run.parameters.hip_height_max, "e) Z_h-max (m)"),
    (lambda run: run.parameters.hip_height_min, "f) Z_h-min (m)"),
)


def _sweep_panels(sweep: SweepFile, panels: tuple[SweepPanel, ...], columns: int, path: Path) -> None:
    rows = math.ceil(len(panels) / columns)
    figure, axes = _figure(rows, columns, (4.2 * columns, 2.8 * rows))
    for axis, (quantity, title) in zip(axes.flat, panels):
        for objective, (colour, marker, label) in OBJECTIVE_STYLE.items():
            runs = sorted((r for r in sweep.runs if r.objective == objective), key=lambda r: r.speed_kmh)
            if not runs:
                continue
            speeds = [r.speed_kmh for r in runs]
            values = [number_or_nan(quantity(r)) for r in runs]
            axis.plot(speeds, values, "-", marker=marker, color=colour, label=label)
            bad = [(s, v) for s, v, r in zip(speeds, values, runs) if not r.metrics.feasible]
            if bad:
                axis.plot(*zip(*bad), "x", color="k", markersize=9, label=f"{label}: infeasible")
        axis.set_title(title, fontsize="medium")
        axis.set_xlabel("speed (km/h)")
        axis.grid(alpha=0.3)
    axes.flat[0].legend(fontsize="small")
    figure.suptitle(f"GA optima vs speed ({sweep.settings.split} split, {sweep.settings.energy_measure} energy)")
    figure.savefig(path, dpi=DPI)


def convergence_figure(sweep: SweepFile, path: Path) -> None:
    """Best fitness so far vs generation of every sweep run (one panel per objective)."""
    figure, axes = _figure(1, 2, (10, 3.6))
    for axis, objective in zip(axes.flat, OBJECTIVE_STYLE):
        runs = [run for run in sweep.runs if run.objective == objective]
        for run in runs:
            axis.plot(run.best_fitness_history, label=f"{run.speed_kmh:g} km/h")
        axis.set_title(OBJECTIVE_STYLE[objective][2])
        axis.set_xlabel("generation")
        axis.set_ylabel("best fitness (J/m or -mm)")
        axis.set_yscale("symlog")
        axis.grid(alpha=0.3)
        if runs:
            axis.legend(fontsize="x-small", ncol=2)
    figure.savefig(path, dpi=DPI)


def sweep_figures(sweep: SweepFile, output: Path) -> list[Path]:
    """fig10_sweep_objectives.png, fig11_sweep_parameters.png, sweep_convergence.png."""
    paths = [output / "fig10_sweep_objectives.png", output / "fig11_sweep_parameters.png",
             output / "sweep_convergence.png"]
    _sweep_panels(sweep, SWEEP_PANELS_10, 2, paths[0])
    _sweep_panels(sweep, SWEEP_PANELS_11, 3, paths[1])
    convergence_figure(sweep, paths[2])
    return paths


def _edges(centres_deg: np.ndarray) -> np.ndarray:
    if centres_deg.size == 1:
        return np.array([centres_deg[0] - 0.5, centres_deg[0] + 0.5])
    step = np.diff(centres_deg).mean()
    return np.concatenate([centres_deg - step / 2, [centres_deg[-1] + step / 2]])


def surface_panel(figure: Figure, axis: Axes, surface: SurfaceResult, grid: Sequence[Sequence[float | None]],
                  label: str) -> None:
    """One q_ff x q_fb map of ``grid`` (one of ``surface``'s); infeasible points hatched, feasible argmin starred."""
    q_ff, q_fb = np.degrees(surface.q_ff), np.degrees(surface.q_fb)
    values = grid_array(grid)
    feasible = np.array(surface.feasible, dtype=bool)
    x_edges, y_edges = _edges(q_ff), _edges(q_fb)
    axis.add_patch(Rectangle((x_edges[0], y_edges[0]), x_edges[-1] - x_edges[0], y_edges[-1] - y_edges[0],
                             hatch="//", fill=False, edgecolor="0.5", linewidth=0, zorder=0))
    mesh = axis.pcolormesh(x_edges, y_edges, np.ma.masked_where(~feasible | ~np.isfinite(values), values),
                           cmap="viridis", zorder=1)
    figure.colorbar(mesh, ax=axis, label=label)
    best = surface.argmin_energy_feasible
    if best is not None:
        axis.plot(math.degrees(best.q_ff), math.degrees(best.q_fb), "*", color="w", markeredgecolor="k",
                  markersize=14, zorder=2, label="feasible energy argmin")
    axis.plot(7.0, 7.0, "P", color="tab:red", markeredgecolor="k", markersize=10, zorder=2, label="paper Eq. 20")
    axis.set_xlim(x_edges[0], x_edges[-1])
    axis.set_ylim(y_edges[0], y_edges[-1])
    axis.set_xlabel("q_ff, heel-strike pitch (deg)")
    axis.set_ylabel("q_fb, toe-roll pitch (deg)")
    axis.legend(fontsize="x-small", loc="upper right")


def surface_figures(surfaces: SurfaceFile, output: Path) -> list[Path]:
    """fig12_energy_surface_<label>.png and fig13_stability_surface_<label>.png per surface."""
    paths = []
    for surface in surfaces.surfaces:
        for number, name, grid, label in ((12, "energy", surface.energy_per_metre, "energy per metre (J/m)"),
                                          (13, "stability", surface.stability_margin_mm, "stability margin (mm)")):
            figure, axes = _figure(1, 1, (6.0, 4.6))
            surface_panel(figure, axes[0, 0], surface, grid, label)
            axes[0, 0].set_title(f"{label} at {surface.speed_kmh:g} km/h, around {surface.label}\n"
                                 f"(hatched: infeasible, {surface.infeasible_count} points)", fontsize="medium")
            path = output / f"fig{number}_{name}_surface_{surface.label}.png"
            figure.savefig(path, dpi=DPI)
            paths.append(path)
    return paths


def swing_mid_figure(swing_mid: SwingMidFile, output: Path) -> Path:
    """swing_mid_zmp.png: ZMP and support interval at 1 km/h for each x_am / D_c."""
    traces = swing_mid.traces
    figure, axes = _figure(max(1, len(traces)), 1, (8.0, 2.4 + 2.0 * len(traces)))
    for axis, trace in zip(axes[:, 0], traces):
        interval = np.array(trace.support_interval)
        axis.fill_between(trace.time, interval[:, 0], interval[:, 1], color="0.85", label="support interval")
        axis.plot(trace.time, trace.zmp, color="tab:blue", label="ZMP (Eq. 15)")
        axis.set_title(f"x_am = {trace.swing_mid_x_ratio:g} D_c", fontsize="medium")
        axis.set_ylabel("world x (m)")
        axis.grid(alpha=0.3)
        axis.legend(fontsize="small", loc="upper left")
    axes[-1, 0].set_xlabel("time (s)")
    path = output / "swing_mid_zmp.png"
    figure.savefig(path, dpi=DPI)
    return path


def split_figure(split: SplitFile, output: Path) -> Path:
    """split_energy.png: positive energy per metre of each gait under both splits."""
    gaits = split.gaits
    figure, axes = _figure(1, 1, (max(6.0, 0.45 * len(gaits) + 2.0), 4.2))
    axis = axes[0, 0]
    positions = np.arange(len(gaits))
    width = 0.4
    for offset, kind, colour in ((-width / 2, Split.PSEUDOINVERSE, "tab:purple"), (width / 2, Split.CONSTRAINED, "tab:green")):
        values = [number_or_nan(g.metrics[kind].energy_per_metre) for g in gaits]
        axis.bar(positions + offset, values, width, color=colour, label=kind)
    axis.set_xticks(positions, [g.label for g in gaits], rotation=70, ha="right", fontsize="x-small")
    axis.set_ylabel("energy per metre (J/m)")
    axis.set_title("Energy of the same gaits under the two double-support splits")
    axis.grid(axis="y", alpha=0.3)
    axis.legend()
    path = output / "split_energy.png"
    figure.savefig(path, dpi=DPI)
    return path


class PlottedMember(Protocol):
    """A front member as the figure plots it: energy J/m, margin mm."""

    @property
    def energy_per_metre(self) -> float: ...

    @property
    def stability_margin_mm(self) -> float: ...


class PlottedFront(Protocol):
    """A front as the figure plots it (``records.FrontRecord``, ``pareto_study.StoredFront``)."""

    @property
    def speed_kmh(self) -> float: ...

    @property
    def seed(self) -> int: ...

    @property
    def members(self) -> Sequence[PlottedMember]: ...


def fronts_figure(fronts: Sequence[PlottedFront], output: Path, paper_optima: Sequence[PaperOptimum] = (),
                  reference: ReferencePoint | None = None, name: str = "pareto_fronts.png") -> Path:
    """Energy (J/m) against margin (mm) of every front, one colour per speed (one line style per
    seed); the paper-setting optima (``pareto_study.paper_optima``) of the same speeds marked;
    usable from any report holding fronts.
    """
    figure, axes = _figure(1, 1, (7.5, 5.0))
    axis = axes[0, 0]
    speeds = sorted({f.speed_kmh for f in fronts})
    colours = {s: f"C{i % 10}" for i, s in enumerate(speeds)}
    styles = ("-", "--", ":", "-.")
    seeds = sorted({f.seed for f in fronts})
    for front in sorted(fronts, key=lambda f: (f.speed_kmh, f.seed)):
        members = sorted(front.members, key=lambda m: m.energy_per_metre)
        label = f"{front.speed_kmh:g} km/h" + (f" seed {front.seed}" if len(seeds) > 1 else "")
        axis.plot([m.stability_margin_mm for m in members], [m.energy_per_metre for m in members],
                  styles[seeds.index(front.seed) % len(styles)], marker=".", color=colours[front.speed_kmh],
                  label=label)
    for optimum in paper_optima:
        if optimum.speed_kmh in colours:
            colour = colours[optimum.speed_kmh]
            marker = OBJECTIVE_STYLE[optimum.objective][1]
            axis.plot(optimum.stability_margin_mm, optimum.energy_per_metre, marker, color=colour,
                      markerfacecolor="none", markersize=10, markeredgewidth=1.5)
    if paper_optima:
        for _objective, (_, marker, text) in OBJECTIVE_STYLE.items():
            axis.plot([], [], marker, color="0.3", markerfacecolor="none", label=f"paper setting, {text} (GA)")
    if reference is not None:
        axis.axvline(reference.stability_margin_mm, color="0.5", linewidth=0.8)
        axis.axhline(reference.energy_per_metre, color="0.5", linewidth=0.8)
    axis.set_xlabel("stability margin (mm)")
    axis.set_ylabel("energy per metre (J/m)")
    axis.set_title("Pareto fronts: energy against stability margin")
    axis.grid(alpha=0.3)
    axis.legend(fontsize="x-small", ncol=2)
    path = output / name
    figure.savefig(path, dpi=DPI)
    return path


def hypervolume_figure(fronts: Sequence[FrontRecord], output: Path) -> Path:
    """pareto_hypervolume.png: hypervolume and front size per generation of every front search."""
    figure, axes = _figure(1, 2, (11.0, 4.0))
    for front in sorted(fronts, key=lambda f: (f.speed_kmh, f.seed)):
        generations = [r.generation for r in front.history]
        label = f"{front.speed_kmh:g} km/h seed {front.seed}"
        axes[0, 0].plot(generations, [r.hypervolume for r in front.history], label=label)
        axes[0, 1].plot(generations, [r.front_size for r in front.history], label=label)
    axes[0, 0].set_ylabel("hypervolume (J/m x mm)")
    axes[0, 1].set_ylabel("front size (members)")
    for axis in axes.flat:
        axis.set_xlabel("generation")
        axis.grid(alpha=0.3)
    axes[0, 0].legend(fontsize="x-small")
    path = output / "pareto_hypervolume.png"
    figure.savefig(path, dpi=DPI)
    return path
