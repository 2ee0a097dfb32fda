"""Figures 7-9 of the paper for one planned cycle: joint torques, ground reactions, ZMPs.

    python -m heeltoe_dynamics.figures --speed-kmh 1.0 --split constrained --output-dir output/figures
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import JOINT_NAMES, SIDES, load_robot_model

from .contacts import DEFAULT_FRICTION_COEFFICIENT, SPLITS, Split
from .dynamics import DynamicsResult, compute_dynamics


def torque_figure(result: DynamicsResult) -> plt.Figure:
    """Fig. 7: the six joint torques (N m) over the cycle."""
    return torque_figure_from_arrays(result.time, result.tau, f"{result.split} split")


def torque_figure_from_arrays(time: np.ndarray, tau: np.ndarray, label: str) -> plt.Figure:
    """Fig. 7 from arrays: ``time (N,)`` s, ``tau (N, 6)`` N m in JOINT_NAMES order; ``label`` goes in the title."""
    figure, axes = plt.subplots(3, 2, sharex=True, figsize=(10, 7))
    for index, name in enumerate(JOINT_NAMES):
        axis = axes[index % 3, index // 3]
        axis.plot(time, tau[:, index])
        axis.set_title(name.replace("_", " "))
        axis.set_ylabel("torque (N m)")
        axis.grid(True, alpha=0.3)
    for axis in axes[-1]:
        axis.set_xlabel("time (s)")
    figure.suptitle(f"Joint torques ({label})")
    figure.tight_layout()
    return figure


def reaction_figure(result: DynamicsResult) -> plt.Figure:
    """Fig. 8: Fx, Fz (N) and My about the sole point (N m) of each foot."""
    return reaction_figure_from_arrays(result.time, result.wrench, f"{result.split} split")


def reaction_figure_from_arrays(time: np.ndarray, wrench: np.ndarray, label: str) -> plt.Figure:
    """Fig. 8 from arrays: ``wrench (N, 2, 3)`` per side (0 right) Fx, Fz (N), My (N m), world axes."""
    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 8))
    for component, (axis, axis_label) in enumerate(zip(axes, ("Fx (N)", "Fz (N)", "My (N m)"))):
        for side, name in enumerate(SIDES):
            axis.plot(time, wrench[:, side, component], label=f"{name} foot")
        axis.set_ylabel(axis_label)
        axis.grid(True, alpha=0.3)
    axes[0].legend()
    axes[-1].set_xlabel("time (s)")
    figure.suptitle(f"Ground reactions about the sole points ({label})")
    figure.tight_layout()
    return figure


def zmp_figure(result: DynamicsResult) -> plt.Figure:
    """Fig. 9: ZMP from kinematics (Eq. 15) and from ground reactions, with the support interval."""
    return zmp_figure_from_arrays(result.time, result.zmp_kinematic, result.zmp_reaction, result.support_interval)


def zmp_figure_from_arrays(time: np.ndarray, zmp_kinematic: np.ndarray, zmp_reaction: np.ndarray,
                           support: np.ndarray) -> plt.Figure:
    """Fig. 9 from arrays: ZMPs (N,) and ``support (N, 2)`` [min, max], all world x in m."""
    figure, axis = plt.subplots(figsize=(9, 5))
    axis.fill_between(time, support[:, 0], support[:, 1], color="0.85", label="support interval")
    axis.plot(time, zmp_kinematic, label="ZMP from kinematics (Eq. 15)")
    axis.plot(time, zmp_reaction, "--", label="ZMP from ground reactions")
    axis.set_xlabel("time (s)")
    axis.set_ylabel("world x (m)")
    axis.grid(True, alpha=0.3)
    axis.legend()
    figure.tight_layout()
    return figure


def save_figures(figures: dict[str, plt.Figure], output_dir: Path, stem: str) -> list[Path]:
    """Write each ``name -> figure`` as ``<output_dir>/<name>_<stem>.png`` and close it; return the paths."""
    output_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, figure in figures.items():
        path = output_dir / f"{name}_{stem}.png"
        figure.savefig(path, dpi=110)
        plt.close(figure)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    """Plan a Table 3 cycle at the given speed and write fig7/fig8/fig9 PNGs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed-kmh", type=float, default=1.0, help="walking speed (km/h)")
    parser.add_argument("--split", choices=SPLITS, default=Split.CONSTRAINED,
                        help="double-support split (pseudoinverse: Eq. 14, not physically consistent)")
    parser.add_argument("--friction", type=float, default=DEFAULT_FRICTION_COEFFICIENT, help="friction coefficient")
    parser.add_argument("--output-dir", type=Path, default=Path("output/figures"), help="where the PNGs go")
    arguments = parser.parse_args(argv)
    model = load_robot_model()
    cycle = plan_cycle(GaitParameters.table3(model, speed=arguments.speed_kmh / 3.6), model)
    result = compute_dynamics(cycle, split=arguments.split, friction_coefficient=arguments.friction)
    stem = f"{arguments.speed_kmh:g}kmh_{arguments.split}"
    figures = {"fig7_torques": torque_figure(result), "fig8_reactions": reaction_figure(result),
               "fig9_zmp": zmp_figure(result)}
    for path in save_figures(figures, arguments.output_dir, stem):
        print(path)
    infeasible = int((~result.feasible).sum())
    print(f"{infeasible} of {result.feasible.size} samples violate a contact condition")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
