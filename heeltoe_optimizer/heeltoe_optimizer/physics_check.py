"""Check a walking pattern in the MuJoCo physics engine and print the verdict.

The pattern's complete walk (start from standing, N cycles, stop to standing) is planned
from its gait parameters, its dynamics computed with the physical split, each segment
checked for realisability and the walk replayed in MuJoCo (heeltoe_optimizer.walk_check).
It prints each segment's realisability, each segment's own figures (duration, hip travel,
energy, ZMP margin, peak torque: walk_check.segment_metrics) and the physics verdict.

Usage::

    physics_check --store S --objective O --speed V [options]   # a stored pattern (exact key, m/s)
    physics_check --store S --id N [options]                    # a stored pattern by id
    physics_check --params gait.yaml [options]                  # a gait-parameter file (YAML or JSON)

A parameter file maps GaitParameters field names to SI values (m, rad, ratios; fields
left out keep their defaults, which are Table 3's); an optional ``walk`` mapping sets
WalkParameters fields.  Options: ``--cycles N`` (default 3), ``--urdf U``,
``--no-feedforward`` (PD alone, a negative control), ``--json out.json`` (the verdict's
figures and the segments' figures), ``--gif out.gif`` (a stick figure of the simulated walk beside the planned one).

Exit status 0 when the walk is realisable and passes the replay, 3 when it does not (the
verdict says why), 1 with a one-line reason on stderr for bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from heeltoe_optimizer.walk_check import WalkCheck, check_walk
from heeltoe_patterns.pattern_io import segment_text
from heeltoe_patterns.pattern_store import PatternStore, PatternStoreError
from heeltoe_planner.errors import GaitPlanningError
from heeltoe_planner.gait_parameters import GaitParameters, gait_parameters_of
from heeltoe_planner.kinematics import forward_kinematics
from heeltoe_planner.robot_model import RobotModel, RobotModelError, load_robot_model
from heeltoe_planner.walk import WalkParameters

FAILED_EXIT = 3
"""Exit status of a pattern that fails the check (1 is bad input, 2 argparse's usage error)."""
GIF_FRAME_RATE = 20
"""Frames per second of the GIF (Hz), in real time."""


class PhysicsCheckInputError(ValueError):
    """The pattern or parameter file cannot be checked."""


def _dataclass_from(cls: type, values: Mapping[str, Any], what: str) -> Any:
    names = {field.name for field in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise PhysicsCheckInputError(f"{what}: unknown field(s) {', '.join(unknown)}")
    return cls(**values)


def read_parameter_file(path: Path) -> tuple[GaitParameters, dict[str, Any]]:
    """GaitParameters and WalkParameters fields from a YAML or JSON file (see the module docstring)."""
    try:
        text = path.read_text()
    except OSError as error:
        raise PhysicsCheckInputError(f"{path}: {error.strerror}") from None
    try:
        document = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as error:
        raise PhysicsCheckInputError(f"{path}: not {'JSON' if path.suffix == '.json' else 'YAML'}: {error}") from None
    if not isinstance(document, dict):
        raise PhysicsCheckInputError(f"{path}: expected a mapping of gait parameter names to values")
    walk = document.pop("walk", {}) or {}
    if not isinstance(walk, dict):
        raise PhysicsCheckInputError(f"{path}: 'walk' must be a mapping of WalkParameters fields")
    for name, value in document.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PhysicsCheckInputError(f"{path}: {name} must be a number, is {value!r}")
    return _dataclass_from(GaitParameters, {k: float(v) for k, v in document.items()}, str(path)), walk


def stored_parameters(store: PatternStore, objective: str | None, speed: float | None,
                      pattern_id: int | None) -> GaitParameters:
    """The gait parameters of a stored pattern, by key or by id."""
    if pattern_id is not None:
        pattern = store.get_by_id(pattern_id)
    elif objective is None or speed is None:
        raise PhysicsCheckInputError("a stored pattern is named by its id or by both objective and speed")
    else:
        pattern = store.get(objective, speed)
    return gait_parameters_of(pattern.parameters)


def save_gif(check: WalkCheck, path: Path, model: RobotModel) -> None:
    """A stick figure of the planned walk (left) and the simulated one (right), real time."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot

    from heeltoe_planner.figures import write_gif

    replay, walk = check.replay, check.walk
    stride = max(round(1.0 / (GIF_FRAME_RATE * (walk.time[1] - walk.time[0]))), 1)
    frames = np.arange(0, replay.time.shape[0], stride)
    figure, axes = pyplot.subplots(1, 2, figsize=(10, 4), sharey=True)
    lines = []
    for axis, title, q in ((axes[0], "planned", walk.q), (axes[1], "simulated (MuJoCo)", replay.q)):
        axis.set_title(title)
        axis.set_xlim(float(np.nanmin(walk.q[:, 6])) - 0.5, float(np.nanmax(walk.q[:, 6])) + 0.5)
        axis.set_ylim(-0.05, model.trunk_length + model.right.length + 0.1)
        axis.set_aspect("equal")
        axis.axhline(0.0, color="0.5", linewidth=1)
        axis.set_xlabel("x [m]")
        legs = [axis.plot([], [], "-o", markersize=2, color=color)[0] for color in ("tab:red", "tab:blue")]
        trunk = axis.plot([], [], "-", color="k", linewidth=3)[0]
        lines.append((q, legs, trunk))
    axes[0].set_ylabel("z [m]")
    caption = figure.suptitle("")

    def draw(frame: int) -> list[Any]:
        artists = [caption]
        for q, legs, trunk in lines:
            pose = q[frame:frame + 1]
            if not np.all(np.isfinite(pose)):
                continue
            points = forward_kinematics(pose, model)
            for line, leg in zip(legs, points):
                chain = [leg.hip, leg.knee, leg.ankle, leg.heel, leg.toe, leg.ankle]
                line.set_data([p[0, 0] for p in chain], [p[0, 1] for p in chain])
            pitch = pose[0, 8]
            top = pose[0, 6:8] + model.trunk_length * np.array([math.sin(pitch), math.cos(pitch)])
            trunk.set_data([pose[0, 6], top[0]], [pose[0, 7], top[1]])
            artists += [*legs, trunk]
        caption.set_text(f"t = {walk.time[frame]:.2f} s   {check.verdict.summary().split(':')[0]}")
        return artists

    moving = [caption, *(artist for _, legs, trunk in lines for artist in (*legs, trunk))]
    write_gif(figure, draw, moving, frames, path, GIF_FRAME_RATE)
    pyplot.close(figure)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="physics_check", description="Check a walking pattern in MuJoCo.")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--store", type=Path, help="pattern store file")
    source.add_argument("--params", type=Path, help="gait-parameter file (YAML, or JSON by its .json suffix)")
    parser.add_argument("--objective", help="stored pattern's objective (with --store)")
    parser.add_argument("--speed", type=float, help="stored pattern's speed, m/s, exact key (with --store)")
    parser.add_argument("--id", type=int, help="stored pattern's id (with --store)")
    parser.add_argument("--cycles", type=int, help="gait cycles between start and stop (default 3)")
    parser.add_argument("--urdf", type=Path, help="robot model (default: heeltoe's URDF)")
    parser.add_argument("--no-feedforward", action="store_true", help="replay with joint PD alone")
    parser.add_argument("--json", type=Path, help="write the verdict's figures here")
    parser.add_argument("--gif", type=Path, help="save a stick-figure GIF of the planned and simulated walk")
    args = parser.parse_args(argv)
    try:
        model = load_robot_model(args.urdf)
        walk_fields: dict[str, Any] = {}
        if args.store is not None:
            if args.id is None and (args.objective is None or args.speed is None):
                raise PhysicsCheckInputError("--store needs --id or both --objective and --speed")
            if args.speed is not None and not math.isfinite(args.speed):
                raise PhysicsCheckInputError("--speed must be finite")
            if not args.store.exists():
                raise PhysicsCheckInputError(f"{args.store}: no such store")
            with PatternStore(args.store, model.fingerprint, create=False) as store:
                params = stored_parameters(store, args.objective, args.speed, args.id)
        else:
            params, walk_fields = read_parameter_file(args.params)
        if args.cycles is not None:
            walk_fields["cycles"] = args.cycles
        walk = _dataclass_from(WalkParameters, walk_fields, "walk")
        check = check_walk(params, model, walk, feedforward=not args.no_feedforward)
        segments = check.segment_metrics()
        print(check.summary())
        print("\n".join(f"{name} figures: {segment_text(figures)}" for name, figures in segments.items()))
        if args.json is not None:
            document = {**check.stored_verdict(), "segments": segments, "parameters": dataclasses.asdict(params),
                        "walk": dataclasses.asdict(walk)}
            args.json.write_text(json.dumps(document, indent=2) + "\n")
        if args.gif is not None:
            save_gif(check, args.gif, model)
            print(f"saved {args.gif}")
    except (PhysicsCheckInputError, PatternStoreError, RobotModelError, GaitPlanningError, OSError, TypeError) as exc:
        print(f"physics_check: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    return 0 if check.passed else FAILED_EXIT


if __name__ == "__main__":
    sys.exit(main())
