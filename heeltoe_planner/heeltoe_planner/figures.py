"""Command-line figures of a planned cycle, after the paper's Fig. 4-6, and a walking GIF.

``plan_figures --speed-kmh 1 --output-dir figures`` writes joint_z.png (Fig. 4: z of hip,
knees, ankles), joint_x.png (Fig. 5: x), joint_angles.png (Fig. 6, degrees) and
walk.gif (stick figure; each foot coloured by its contact phase).  Rendering uses
matplotlib's Agg canvas only, no display.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from heeltoe_planner.errors import GaitPlanningError
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters, GaitVariant, variant
from heeltoe_planner.kinematics import forward_kinematics
from heeltoe_planner.phases import FootPhase
from heeltoe_planner.robot_model import JOINT_NAMES, SIDES, RobotModel, load_robot_model

PHASE_COLOURS = {
    FootPhase.SWING: "0.6",
    FootPhase.FLAT: "tab:green",
    FootPhase.HEEL: "tab:orange",
    FootPhase.TOE: "tab:blue",
}
SIDE_STYLES = {"right": "-", "left": "--"}
ANIMATION_FPS = 20


class CycleSamples(Protocol):
    """What the figures draw (a GaitCycle is one): ``time (N,)`` s, ``q (N, 9)`` Eq. 8,
    ``knee (N, 2, 2)`` world x, z (m), ``ankle (N, 2, 3)`` world x, z (m) and foot pitch
    (rad), ``phase (N, 2)`` FootPhase, the gait's ``params`` and the robot ``model``."""

    @property
    def time(self) -> np.ndarray: ...
    @property
    def q(self) -> np.ndarray: ...
    @property
    def knee(self) -> np.ndarray: ...
    @property
    def ankle(self) -> np.ndarray: ...
    @property
    def phase(self) -> np.ndarray: ...
    @property
    def params(self) -> GaitParameters: ...
    @property
    def model(self) -> RobotModel: ...


@dataclasses.dataclass(frozen=True)
class RebuiltCycle:
    """CycleSamples rebuilt from coordinates alone (e.g. a recorded pattern); see :func:`sampled_cycle`."""

    time: np.ndarray
    q: np.ndarray
    knee: np.ndarray
    ankle: np.ndarray
    phase: np.ndarray
    params: GaitParameters
    model: RobotModel


def sampled_cycle(time: np.ndarray, q: np.ndarray, phase: np.ndarray, params: GaitParameters,
                  model: RobotModel) -> RebuiltCycle:
    """Knees and ankles of samples ``q (N, 9)`` by forward kinematics, for drawing without re-planning."""
    legs = forward_kinematics(q, model)
    knee = np.stack([leg.knee for leg in legs], axis=1)
    pitch = [q[:, 8] + q[:, 3 * side] + q[:, 3 * side + 1] + q[:, 3 * side + 2] for side in range(2)]
    ankle = np.stack([np.column_stack([leg.ankle, pitch[side]]) for side, leg in enumerate(legs)], axis=1)
    return RebuiltCycle(time, q, knee, ankle, np.asarray(phase), params, model)


def _new_figure(rows: int = 1) -> tuple[Figure, list]:
    figure = Figure(figsize=(8, 2.6 + 2.2 * rows), layout="constrained")
    FigureCanvasAgg(figure)
    axes = [figure.add_subplot(rows, 1, row + 1) for row in range(rows)]
    return figure, axes


def _mark_phases(axis, cycle: CycleSamples) -> None:
    """Shade the double-support intervals."""
    double = cycle.params.double_support_time
    step = cycle.params.step_period
    for start in (0.0, step):
        axis.axvspan(start, start + double, color="0.92", zorder=0)


def plot_joint_positions(cycle: CycleSamples, axis_index: int, path: Path) -> None:
    """Fig. 4 (axis_index 1: z) or Fig. 5 (axis_index 0: x) of hip, knees and ankles (m)."""
    figure, (axis,) = _new_figure()
    _mark_phases(axis, cycle)
    axis.plot(cycle.time, cycle.q[:, 6 + axis_index], color="k", label="hip")
    for side_index, side in enumerate(SIDES):
        style = SIDE_STYLES[side]
        axis.plot(cycle.time, cycle.knee[:, side_index, axis_index], style, color="tab:red", label=f"{side} knee")
        axis.plot(cycle.time, cycle.ankle[:, side_index, axis_index], style, color="tab:blue", label=f"{side} ankle")
    name = "xz"[axis_index]
    axis.set_xlabel("time (s)")
    axis.set_ylabel(f"{name} (m)")
    axis.set_title(f"Joint positions in {name} ({_describe(cycle.params)}; grey: double support)")
    axis.legend(ncol=5, fontsize="small", loc="best")
    axis.grid(alpha=0.3)
    figure.savefig(path, dpi=110)


def plot_joint_angles(cycle: CycleSamples, path: Path) -> None:
    """Fig. 6: the six joint angles in degrees."""
    figure, axes = _new_figure(rows=3)
    for joint, axis in enumerate(axes):
        _mark_phases(axis, cycle)
        for side_index, side in enumerate(SIDES):
            column = 3 * side_index + joint
            axis.plot(cycle.time, np.degrees(cycle.q[:, column]), SIDE_STYLES[side], label=JOINT_NAMES[column])
        axis.set_ylabel("angle (deg)")
        axis.legend(fontsize="small", loc="best")
        axis.grid(alpha=0.3)
    axes[0].set_title(f"Joint angles ({_describe(cycle.params)})")
    axes[-1].set_xlabel("time (s)")
    figure.savefig(path, dpi=110)


def animate_walk(cycle: CycleSamples, path: Path) -> None:
    """Stick-figure GIF of the cycle; each foot's sole is coloured by its FootPhase."""
    model = cycle.model
    points = forward_kinematics(cycle.q, model)
    stride = max(1, round(cycle.params.sample_rate / ANIMATION_FPS))
    frames = range(0, cycle.time.shape[0], stride)
    figure, (axis,) = _new_figure()
    figure.set_size_inches(8, 4)
    reach = 2 * cycle.params.step_length
    axis.set_xlim(-0.35, reach + 0.45)
    axis.set_ylim(-0.05, cycle.params.hip_height_max + model.trunk_length + 0.05)
    axis.set_aspect("equal")
    axis.axhline(0.0, color="k", linewidth=1)
    axis.set_xlabel("x (m)")
    axis.set_ylabel("z (m)")
    trunk_line = axis.plot([], [], color="k", linewidth=4)[0]
    legs = [axis.plot([], [], SIDE_STYLES[side], color="tab:red", linewidth=2)[0] for side in SIDES]
    soles = [axis.plot([], [], linewidth=4)[0] for _ in SIDES]
    title = axis.set_title("")
    for phase, colour in PHASE_COLOURS.items():
        axis.plot([], [], color=colour, linewidth=4, label=phase.name.lower())
    axis.legend(loc="upper left", fontsize="small", ncol=4)

    def draw(sample: int) -> None:
        hip_x, hip_z = cycle.q[sample, 6], cycle.q[sample, 7]
        trunk_line.set_data([hip_x, hip_x], [hip_z, hip_z + model.trunk_length])
        for side_index, leg_points in enumerate(points):
            chain = [leg_points.hip, leg_points.knee, leg_points.ankle, leg_points.heel, leg_points.toe, leg_points.ankle]
            legs[side_index].set_data([p[sample, 0] for p in chain], [p[sample, 1] for p in chain])
            soles[side_index].set_data(
                [leg_points.heel[sample, 0], leg_points.toe[sample, 0]],
                [leg_points.heel[sample, 1], leg_points.toe[sample, 1]],
            )
            soles[side_index].set_color(PHASE_COLOURS[FootPhase(int(cycle.phase[sample, side_index]))])
        title.set_text(f"t = {cycle.time[sample]:.2f} s  ({_describe(cycle.params)})")

    # The legend is drawn over the stick figure, as in a full redraw.
    write_gif(figure, draw, [trunk_line, *legs, *soles, title, axis.get_legend()], frames, path, ANIMATION_FPS)


def write_gif(figure: Figure, update: Callable[[int], object], moving: Sequence[Artist], frames: Iterable[int],
              path: Path, fps: float) -> None:
    """Write ``figure`` as a looping GIF of ``frames`` at ``fps`` frames per second (Agg canvas).

    ``update(frame)`` changes the ``moving`` artists for one frame.  The figure is laid out
    once (with the first frame in place) and its still part rendered once; each frame then
    draws only the moving artists over it, in zorder, as matplotlib's blitting does (an artist
    drawn over a moving one must be listed as moving too).  FuncAnimation with PillowWriter
    gives the same frames but renders and lays out the whole figure twice per frame.
    """
    from PIL import Image

    frames = list(frames)
    canvas = figure.canvas
    if not isinstance(canvas, FigureCanvasAgg):
        raise TypeError(f"write_gif renders on matplotlib's Agg canvas, not on {type(canvas).__name__}")
    update(frames[0])
    canvas.draw()
    figure.set_layout_engine("none")  # keep the first frame's layout
    moving = sorted(moving, key=lambda artist: artist.get_zorder())
    for artist in moving:
        artist.set_animated(True)
    canvas.draw()
    still = canvas.copy_from_bbox(figure.bbox)
    images = []
    for frame in frames:
        update(frame)
        canvas.restore_region(still)
        for artist in moving:
            figure.draw_artist(artist)
        images.append(Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
                      .copy())
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def _describe(params: GaitParameters) -> str:
    return f"{params.speed * 3.6:.2f} km/h, D_c = {params.step_length:.2f} m"


def write_figures(cycle: CycleSamples, output_dir: Path) -> list[Path]:
    """Write the three PNGs and the GIF of ``cycle`` into ``output_dir``; return their paths."""
    output_dir.mkdir(parents=True, exist_ok=True)
    paths = [output_dir / name for name in ("joint_z.png", "joint_x.png", "joint_angles.png", "walk.gif")]
    plot_joint_positions(cycle, 1, paths[0])
    plot_joint_positions(cycle, 0, paths[1])
    plot_joint_angles(cycle, paths[2])
    animate_walk(cycle, paths[3])
    return paths


def _parameters(arguments: argparse.Namespace, model: RobotModel) -> GaitParameters:
    params = GaitParameters.table3(model, speed=arguments.speed_kmh / 3.6)
    params = dataclasses.replace(params, sample_rate=arguments.sample_rate)
    if arguments.hip_height_ratios is not None:
        leg_length = min(leg.length for leg in model.legs)
        low, high = arguments.hip_height_ratios
        params = dataclasses.replace(params, hip_height_min=low * leg_length, hip_height_max=high * leg_length)
    return variant(params, arguments.variant)


def main(argv: list[str] | None = None) -> int:
    """Plan one cycle with Table 3's parameters and write its figures; 0 on success, 2 if unplannable."""
    parser = argparse.ArgumentParser(prog="plan_figures", description=__doc__.splitlines()[0])
    parser.add_argument("--speed-kmh", type=float, default=1.0, help="walking speed (km/h), default 1")
    parser.add_argument("--output-dir", type=Path, default=Path("figures"), help="where to write (default ./figures)")
    parser.add_argument("--sample-rate", type=float, default=200.0, help="samples per second (Hz), default 200")
    parser.add_argument(
        "--variant", choices=[v.value for v in GaitVariant], default=GaitVariant.FULL.value,
        help="Section 2.1 gait: heel-off = rear foot rolls on its toe (q_fb); toe-off = front foot lands on its heel (q_ff)",
    )
    parser.add_argument(
        "--hip-height-ratios", type=float, nargs=2, metavar=("MIN", "MAX"),
        help="hip heights as fractions of the leg length (Table 3: 0.87 0.9)",
    )
    parser.add_argument("--urdf", type=Path, default=None, help="robot URDF (default: the shipped SURENA III)")
    arguments = parser.parse_args(argv)
    model = load_robot_model(arguments.urdf)
    try:
        cycle = plan_cycle(_parameters(arguments, model), model)
    except GaitPlanningError as error:
        print(f"plan_figures: cannot plan this gait: {error}", file=sys.stderr)
        return 2
    for path in write_figures(cycle, arguments.output_dir):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
