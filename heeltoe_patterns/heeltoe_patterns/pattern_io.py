"""Export a stored pattern to CSV + JSON and import such files back into a store.

CSV: one row per sample, columns ``time [s]`` then, for each coordinate of ``q``
(the six joints, then hip_x, hip_z, trunk_pitch), position, velocity and
acceleration, then the six joint torques; units in the header. Floats are written
with ``repr`` so they read back bit-exact.

JSON: key, model fingerprint, parameters, metrics, provenance, joint names, and the
pattern's other arrays (dtype, shape, values; NaN and infinities as JSON's
non-standard ``NaN``/``Infinity``, which Python reads back).

``export --walk N`` writes the pattern's complete walk instead (heeltoe_planner.walk:
start from standing, N cycles, stop to standing), planned from its stored parameters
and its torques computed with the pattern's own double-support split: the same CSV
columns, then each foot's FootPhase and the walk segment (0 start, 1 cycles, 2 stop);
the JSON adds ``walk`` (its WalkParameters and junction times) and holds the walk's
ZMP, support interval and wrenches.  A walk export is not a pattern the store takes
back (``import`` refuses its header).

Usage::

    pattern_io export --store S --objective O --speed V --csv out.csv --json out.json [--urdf U] [--walk N]
    pattern_io export --store S --id N --csv out.csv --json out.json [--urdf U] [--walk N]
    pattern_io import --store S --csv in.csv --json in.json [--urdf U]
    pattern_io list --store S [--json] [--urdf U]

``list`` prints every stored pattern (id, objective, speed, energy J/m, margin mm,
feasible, front and member of a Pareto front member, physics verdict of its complete
walk: passed, FAILED or unchecked, with the reason below; then the start's and the
stop's own duration, energy, energy per metre, ZMP margin and peak torque) and every
front; ``--json`` as one JSON document.

Exit status 0 on success, 1 with a one-line reason on stderr otherwise.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from heeltoe_patterns.pattern_store import (
    PatternMetrics,
    PatternStore,
    PatternStoreError,
    Provenance,
    StoredPattern,
    WalkingPattern,
)
from heeltoe_planner.errors import GaitPlanningError
from heeltoe_planner.gait_parameters import gait_parameters_of
from heeltoe_planner.robot_model import (
    BASE_COORDINATES,
    JOINT_NAMES,
    SIDES,
    RobotModel,
    RobotModelError,
    load_robot_model,
)
from heeltoe_planner.walk import WalkParameters, plan_walk
from heeltoe_ros.atomic_file import write_atomically

CSV_ARRAYS = ("time", "q", "qd", "qdd", "tau")
"""Arrays that go to the CSV; every other array goes to the JSON file."""

_BASE_UNITS = {"hip_x": "m", "hip_z": "m", "trunk_pitch": "rad"}
_DERIVATIVES = (("position", "q", ""), ("velocity", "qd", "/s"), ("acceleration", "qdd", "/s^2"))
JSON_FORMAT = "heeltoe_pattern/1"


class PatternIOError(Exception):
    """The files or the pattern do not fit the export format."""


def csv_columns() -> list[str]:
    """The CSV header: column names with units."""
    columns = ["time [s]"]
    coordinates = [(name, "rad") for name in JOINT_NAMES] + [(n, _BASE_UNITS[n]) for n in BASE_COORDINATES]
    for label, _, per in _DERIVATIVES:
        columns += [f"{name}.{label} [{unit}{per}]" for name, unit in coordinates]
    columns += [f"{name}.torque [N m]" for name in JOINT_NAMES]
    return columns


def walk_csv_columns() -> list[str]:
    """The header of a complete walk's CSV: the pattern columns, each foot's phase, the segment."""
    return csv_columns() + [f"{side}_foot.phase [FootPhase]" for side in SIDES] + ["segment [WalkSegment]"]


def _csv_matrix(arrays: dict[str, np.ndarray]) -> np.ndarray:
    n_coords = len(JOINT_NAMES) + len(BASE_COORDINATES)
    missing = [name for name in CSV_ARRAYS if name not in arrays]
    if missing:
        raise PatternIOError(f"pattern lacks arrays {', '.join(missing)}")
    time = arrays["time"]
    n = time.shape[0] if time.ndim == 1 else -1
    expected = {"time": (n,), "q": (n, n_coords), "qd": (n, n_coords), "qdd": (n, n_coords), "tau": (n, len(JOINT_NAMES))}
    for name, shape in expected.items():
        if arrays[name].shape != shape or arrays[name].dtype != np.float64:
            raise PatternIOError(f"array {name} is {arrays[name].dtype}{arrays[name].shape}, expected float64{shape}")
    return np.column_stack([time, arrays["q"], arrays["qd"], arrays["qdd"], arrays["tau"]])


def csv_text(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A CSV file's text (the csv module's dialect, CRLF line ends): ``header``, then ``rows``."""
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(header)
    writer.writerows(rows)
    return text.getvalue()


def write_exported(pattern: StoredPattern, csv_path: Path, json_path: Path) -> None:
    """Write a stored pattern (e.g. ``store.get_by_id(n)``) to ``csv_path`` and ``json_path``."""
    if tuple(pattern.joint_names) != JOINT_NAMES:
        raise PatternIOError(f"pattern joints {pattern.joint_names} are not {JOINT_NAMES}")
    matrix = _csv_matrix(dict(pattern.arrays))
    write_atomically(csv_path, csv_text(csv_columns(), ([repr(float(x)) for x in row] for row in matrix)))
    extra = {
        name: {"dtype": array.dtype.str, "shape": list(array.shape), "values": array.ravel().tolist()}
        for name, array in sorted(pattern.arrays.items())
        if name not in CSV_ARRAYS
    }
    document = {
        "format": JSON_FORMAT,
        "model_fingerprint": pattern.model_fingerprint,
        "objective": pattern.objective,
        "speed": pattern.speed,
        "joint_names": list(pattern.joint_names),
        "parameters": dict(pattern.parameters),
        "metrics": pattern.metrics.to_dict(),
        "provenance": pattern.provenance.to_dict(),
        "arrays": extra,
    }
    write_atomically(json_path, json.dumps(document, indent=2, allow_nan=True) + "\n")


def export_walk(pattern: StoredPattern, cycles: int, csv_path: Path, json_path: Path, model: RobotModel) -> None:
    """Write the complete walk (``cycles`` cycles) of a stored pattern, with its joint torques.

    The torques need heeltoe_dynamics (sympy, numba), imported here only: the rest of the
    pattern package, and the pattern server, run without it.  PatternIOError if it is not installed."""
    try:
        from heeltoe_dynamics.contacts import Split
        from heeltoe_dynamics.dynamics import compute_dynamics
    except ImportError as error:
        raise PatternIOError(f"export --walk needs heeltoe_dynamics for the torques ({error})") from error

    walk_parameters = WalkParameters(cycles=cycles)
    walk = plan_walk(gait_parameters_of(pattern.parameters), model, walk_parameters)
    dynamics = compute_dynamics(walk, split=Split(pattern.provenance.double_support_split))
    matrix = _csv_matrix({"time": walk.time, "q": walk.q, "qd": walk.qd, "qdd": walk.qdd, "tau": dynamics.tau})
    matrix = np.column_stack([matrix, walk.phase, walk.segment])
    write_atomically(csv_path, csv_text(walk_csv_columns(), ([repr(float(x)) for x in row[:-3]]
                                                            + [str(int(x)) for x in row[-3:]] for row in matrix)))
    arrays = {"zmp": dynamics.zmp_kinematic, "support_interval": dynamics.support_interval, "wrench": dynamics.wrench}
    document = {
        "format": JSON_FORMAT + "+walk",
        "model_fingerprint": pattern.model_fingerprint,
        "objective": pattern.objective,
        "speed": pattern.speed,
        "joint_names": list(pattern.joint_names),
        "parameters": dict(pattern.parameters),
        "walk": {**dataclasses.asdict(walk_parameters), "junctions": list(walk.junctions),
                 "double_support_split": dynamics.split},
        "arrays": {name: {"dtype": array.dtype.str, "shape": list(array.shape), "values": array.ravel().tolist()}
                   for name, array in arrays.items()},
    }
    write_atomically(json_path, json.dumps(document, indent=2, allow_nan=True) + "\n")


def _read_csv(csv_path: Path) -> dict[str, np.ndarray]:
    with csv_path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows or rows[0] != csv_columns():
        raise PatternIOError(f"{csv_path}: header is not the heeltoe pattern CSV header")
    try:
        matrix = np.array([[float(x) for x in row] for row in rows[1:]], dtype=np.float64)
    except ValueError as exc:
        raise PatternIOError(f"{csv_path}: {exc}") from None
    if matrix.ndim != 2 or matrix.shape[0] == 0 or matrix.shape[1] != len(rows[0]):
        raise PatternIOError(f"{csv_path}: expected rows of {len(rows[0])} numbers")
    n_coords = len(JOINT_NAMES) + len(BASE_COORDINATES)
    split = np.cumsum([1, n_coords, n_coords, n_coords])
    time, q, qd, qdd, tau = np.split(matrix, split, axis=1)
    return {
        "time": np.ascontiguousarray(time[:, 0]),
        "q": np.ascontiguousarray(q),
        "qd": np.ascontiguousarray(qd),
        "qdd": np.ascontiguousarray(qdd),
        "tau": np.ascontiguousarray(tau),
    }


def read_exported(csv_path: Path, json_path: Path) -> WalkingPattern:
    """The pattern in an exported CSV + JSON pair."""
    try:
        document: dict[str, Any] = json.loads(json_path.read_text())
    except json.JSONDecodeError as exc:
        raise PatternIOError(f"{json_path}: not JSON ({exc})") from None
    if not isinstance(document, dict) or document.get("format") != JSON_FORMAT:
        raise PatternIOError(f"{json_path}: not a {JSON_FORMAT} document")
    arrays = _read_csv(csv_path)
    try:
        for name, item in document["arrays"].items():
            if name in arrays:
                raise PatternIOError(f"{json_path}: array {name} is also in the CSV")
            arrays[name] = np.array(item["values"], dtype=np.dtype(item["dtype"])).reshape(item["shape"])
        return WalkingPattern(
            model_fingerprint=document["model_fingerprint"],
            objective=document["objective"],
            speed=float(document["speed"]),
            parameters={k: float(v) for k, v in document["parameters"].items()},
            metrics=PatternMetrics.from_dict(document["metrics"]),
            arrays=arrays,
            joint_names=tuple(document["joint_names"]),
            provenance=Provenance.from_dict(document["provenance"]),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise PatternIOError(f"{json_path}: {type(exc).__name__}: {exc}") from None


def store_listing(store: PatternStore) -> dict[str, Any]:
    """Every stored pattern's summary and every front, JSON-ready (speeds m/s, J/m, mm)."""
    return {"patterns": [asdict(summary) for summary in store.list()],
            "fronts": [asdict(front) for front in store.fronts()]}


def segment_text(figures: dict[str, Any]) -> str:
    """One walk segment's figures (walk_check.segment_metrics) as a short line."""
    per_metre = figures["energy_per_metre"]
    peak_joint = max(figures["peak_torque"], key=figures["peak_torque"].get)
    return (f"{figures['duration_s']:.2f} s, travel {1000 * figures['travel_m']:.0f} mm, energy "
            f"{figures['energy_J']:.1f} J" + ("" if per_metre is None else f" ({per_metre:.1f} J/m)")
            + f", ZMP margin {figures['stability_margin_mm']:.1f} mm, peak torque "
            f"{figures['peak_torque'][peak_joint]:.1f} N m ({peak_joint})")


def listing_text(listing: dict[str, Any]) -> str:
    """The listing as an aligned table, patterns then fronts."""
    lines = [f"{'id':>5}  {'objective':<13} {'speed m/s':>9} {'km/h':>5} {'energy J/m':>10} {'margin mm':>9} "
             f"{'feasible':<8} {'front':<6} physics"]
    for p in listing["patterns"]:
        front = f"{p['front_id']}#{p['front_member']}" if p["front_id"] is not None else "-"
        physics = "passed" if p["physics_passed"] else "FAILED" if p["physics_checked"] else "unchecked"
        lines.append(f"{p['id']:>5}  {p['objective']:<13} {p['speed']:>9.4f} {3.6 * p['speed']:>5.2f} "
                     f"{p['energy_per_metre']:>10.2f} {p['stability_margin_mm']:>9.1f} {p['feasible']!s:<8} "
                     f"{front:<6} {physics}")
        if p["physics_checked"] and not p["physics_passed"]:
            lines.append(f"{'':7}physics: {p['physics_reason']}")
        for name in ("start", "stop"):
            if p["segments"] is not None:
                lines.append(f"{'':7}{name}: {segment_text(p['segments'][name])}")
    for f in listing["fronts"]:
        lines.append(f"front {f['id']}: {f['speed']:.4f} m/s, seed {f['seed']}, {f['member_count']} members, "
                     f"hypervolume {f['hypervolume']:.6g} J/m x mm against ({f['reference']['energy_per_metre']:g} J/m, "
                     f"{f['reference']['stability_margin_mm']:g} mm)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="pattern_io", description="Export or import heeltoe walking patterns.")
    commands = parser.add_subparsers(dest="command", required=True)
    for name in ("export", "import", "list"):
        command = commands.add_parser(name)
        command.add_argument("--store", type=Path, required=True, help="pattern store file")
        command.add_argument("--urdf", type=Path, help="robot model (default: heeltoe's URDF)")
        if name == "list":
            command.add_argument("--json", action="store_true", help="one JSON document instead of a table")
            continue
        command.add_argument("--csv", type=Path, required=True, help="samples: time, q, qd, qdd, tau")
        command.add_argument("--json", type=Path, required=True, help="parameters, metrics, provenance")
        if name == "export":
            command.add_argument("--objective", help="with --speed: the pattern stored under this key")
            command.add_argument("--speed", type=float, help="m/s, exact stored key")
            command.add_argument("--id", type=int, help="instead of --objective/--speed: the pattern with this id")
            command.add_argument("--walk", type=int, metavar="N",
                                 help="export the complete walk with N cycles (start, N cycles, stop) instead")
    args = parser.parse_args(argv)
    try:
        if args.command == "export":
            if (args.id is None) == (args.objective is None or args.speed is None):
                raise PatternIOError("export needs either --id or both --objective and --speed")
            if args.speed is not None and not math.isfinite(args.speed):
                raise PatternIOError("--speed must be finite")
        if args.command in ("export", "list") and not args.store.exists():
            raise PatternIOError(f"{args.store}: no such store")
        if args.command == "export" and args.walk is not None and args.walk < 1:
            raise PatternIOError(f"--walk needs at least 1 cycle, is {args.walk}")
        model = load_robot_model(args.urdf)
        with PatternStore(args.store, model.fingerprint, create=args.command == "import") as store:
            if args.command == "list":
                listing = store_listing(store)
                print(json.dumps(listing, indent=2, allow_nan=True) if args.json else listing_text(listing))
            elif args.command == "export":
                pattern = store.get_by_id(args.id) if args.id is not None else store.get(args.objective, args.speed)
                if args.walk is not None:
                    export_walk(pattern, args.walk, args.csv, args.json, model)
                    print(f"exported the complete walk ({args.walk} cycles) of pattern {pattern.id} "
                          f"({pattern.objective} at {pattern.speed:g} m/s) to {args.csv} and {args.json}")
                else:
                    write_exported(pattern, args.csv, args.json)
                    print(f"exported pattern {pattern.id} ({pattern.objective} at {pattern.speed:g} m/s) "
                          f"to {args.csv} and {args.json}")
            else:
                pattern_id = store.put(read_exported(args.csv, args.json))
                print(f"imported {args.csv} + {args.json} into {args.store} as pattern {pattern_id}")
    except (PatternIOError, PatternStoreError, RobotModelError, GaitPlanningError, OSError) as exc:
        print(f"pattern_io: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
