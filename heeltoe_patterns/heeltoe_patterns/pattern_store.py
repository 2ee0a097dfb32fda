"""An embedded SQLite store of optimised walking patterns, one store per robot model.

A store file serves exactly one robot model: the fingerprint given when it was
created (``heeltoe_planner.robot_model.load_robot_model().fingerprint``) is kept in
its ``meta`` table, and opening it for another model, or putting a pattern made for
another model, raises :class:`ForeignStoreError`.

Patterns are keyed by ``(objective, speed)``: the objective is one of
:data:`OBJECTIVES`, the speed a float in m/s matched exactly by :meth:`PatternStore.get`
(use :meth:`PatternStore.nearest` or :meth:`PatternStore.list` with bounds for
tolerant look-ups). Replace policy: putting a pattern under a key that already holds
one replaces it; the store keeps the newest write, under a new id.

Durability: WAL journal with ``synchronous=FULL``; every write is one
``BEGIN IMMEDIATE ... COMMIT`` transaction, so a killed writer leaves each pattern
either wholly stored or absent. Each pattern carries a SHA-256 of its content,
checked on every read (:class:`CorruptStoreError` on mismatch).

Read-only stores: a store whose file or folder this process cannot write (a read-only
filesystem, a file mode) is opened read-only (SQLite ``mode=ro``; on a read-only
filesystem, where SQLite cannot create the WAL index, ``immutable=1``, true there since
nobody can write it): it is checked and served, and ``put``/``delete`` refuse with a
reason.  A 0-byte file is refused, not turned into a new store: it is what an
interrupted copy or a failed creation leaves, and silently starting afresh would hide
that the patterns are gone.

Schema versions (``PRAGMA user_version``): v1 kept all arrays of a pattern in one
``.npz`` blob; v2 (current) keeps one row per array (dtype, shape, raw bytes), a
content checksum and the creation time as a column; v3 adds the ``realisable``
column (patterns stored before v3 were never checked for realisability and stay
unrealisable, with no checks recorded, until evaluated and stored again); v4 (current)
adds Pareto fronts: a ``fronts`` table (speed, seed, hypervolume and its reference
point, settings) and, on ``patterns``, the ``front_id`` and ``front_member`` of a front
member (objective :data:`FRONT_OBJECTIVE`), the ``(objective, speed)`` key holding only
for patterns outside a front.  Opening an older file migrates it step by step in one
transaction.

Realisability: a pattern is stored as realisable only if its metrics record every
realisability check (heeltoe_optimizer.realisability) and all passed; a pattern whose
metrics claim otherwise is refused.  Look-ups take ``realisable_only`` to see only those.
"""

from __future__ import annotations

import builtins
import hashlib
import io
import json
import math
import os
import sqlite3
import urllib.parse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from heeltoe_ros.choices import Choice, choice_list
from heeltoe_ros.closing import ClosedOnExit


class Objective(Choice):
    """What a pattern is optimised for; the values are the strings of messages, the store and JSON."""

    MIN_ENERGY = "min_energy"
    """Least actuator energy per metre (Eq. 17)."""
    MAX_STABILITY = "max_stability"
    """Largest ZMP stability margin (Eq. 18)."""


OBJECTIVES: tuple[Objective, ...] = tuple(Objective)
"""The objectives a pattern can be optimised for, in their order of definition."""

FRONT_OBJECTIVE = "pareto"
"""The objective of a pattern stored as a member of a Pareto front (:meth:`PatternStore.put_front`)."""

STORED_OBJECTIVES: tuple[str, ...] = (*OBJECTIVES, FRONT_OBJECTIVE)

class FrontSelection(Choice):
    """How :meth:`PatternStore.select_front_member` picks a front member (the strings of
    heeltoe_msgs/GetPattern's ``selection``)."""

    LEAST_ENERGY = "least_energy"
    """Least energy among members with a margin of at least ``min_margin_mm``."""
    LARGEST_MARGIN = "largest_margin"
    """Largest margin among members with an energy of at most ``max_energy``."""


FRONT_SELECTIONS: tuple[FrontSelection, ...] = tuple(FrontSelection)
"""Every front selection, in its order of definition."""

SCHEMA_VERSION = 4
"""The layout this module writes (``PRAGMA user_version``)."""

APPLICATION_ID = 0x48544F45
"""``PRAGMA application_id`` of a heeltoe store ('HTOE')."""

APPLICATION_NAME = "heeltoe_pattern_store"
"""Value of the ``application`` key in the ``meta`` table."""

BUSY_TIMEOUT_MS = 10_000
"""How long a connection waits for another writer's lock (ms)."""

_SQLITE_MAGIC = b"SQLite format 3\x00"


class PatternStoreError(Exception):
    """Base class of every pattern store error."""


class UnknownObjectiveError(PatternStoreError, ValueError):
    """The objective is not one of :data:`OBJECTIVES`."""


class PatternNotFoundError(PatternStoreError, LookupError):
    """No pattern is stored under the requested key."""


class ForeignStoreError(PatternStoreError):
    """The store or the pattern belongs to another robot model."""


class CorruptStoreError(PatternStoreError):
    """The file is a heeltoe store whose content is damaged."""


class NotAStoreError(PatternStoreError):
    """The file is not a heeltoe pattern store."""


class InvalidPatternError(PatternStoreError, ValueError):
    """A pattern given to the store is malformed."""


@dataclass(frozen=True)
class PatternMetrics:
    """What a pattern scores.

    ``energy_per_metre`` J/m, ``stability_margin_mm`` mm, ``peak_torque`` N m and
    ``peak_power`` W per joint name, ``feasible`` and the ``reasons`` it is not (under the
    constraints it was optimised with); ``realisable`` and the realisability ``checks``,
    each a ``realisability.CheckResult.to_dict()`` (kind, passed, headroom, unit,
    first_time, detail); none for a pattern never checked.  ``physics`` the MuJoCo check
    of its complete walk (heeltoe_optimizer.walk_check: ``passed``, ``reason`` and the
    verdict's figures, SI), None if never checked; ``segments`` the start's, the cycles'
    and the stop's own figures in that walk (walk_check.WalkCheck.segment_metrics: duration s,
    travel m, energy J, energy per metre J/m, ZMP margin mm at the samples and between them,
    peak torque N m per joint), None if never checked.  ``energy_per_metre_absolute`` and ``net_work_per_metre`` (J/m) and
    ``constraints`` (what ``feasible`` counts: "realisable" or "paper") are None for a pattern
    stored before they were recorded.

    It is the record of a scored gait past the optimiser: the store keeps it, and
    ``heeltoe_patterns.ros.metrics_message`` is its one conversion to heeltoe_msgs/GaitMetrics
    (the optimiser converts its own ``GaitMetrics`` to it once, ``optimum_pattern.pattern_metrics``).
    A gait the planner refused has NaN energies and margin (``planned`` False), and is never stored.
    """

    energy_per_metre: float
    stability_margin_mm: float
    peak_torque: Mapping[str, float]
    peak_power: Mapping[str, float]
    feasible: bool
    reasons: tuple[str, ...] = ()
    realisable: bool = False
    checks: tuple[Mapping[str, Any], ...] = ()
    physics: Mapping[str, Any] | None = None
    segments: Mapping[str, Mapping[str, Any]] | None = None
    energy_per_metre_absolute: float | None = None
    net_work_per_metre: float | None = None
    constraints: str | None = None

    @property
    def planned(self) -> bool:
        """Whether the planner accepted the gait (a refused one has NaN scores)."""
        return not (math.isnan(self.energy_per_metre) and math.isnan(self.stability_margin_mm))

    @property
    def realisability_reasons(self) -> tuple[str, ...]:
        """Why the gait is not realisable, one line each: every failed check ("kind: detail");
        for a refused gait, why the planner refused it; for checks that all passed but are not
        all the checks, that; for a pattern with no checks, that it was never checked."""
        if self.realisable:
            return ()
        failed = tuple(f"{check['kind']}: {check['detail']}" for check in self.checks if not check["passed"])
        if failed:
            return failed
        if not self.planned:
            return tuple(self.reasons)
        if self.checks:
            return (f"not every realisability check ran (only {', '.join(self.checks_passed)})",)
        return ("never checked for realisability (stored before the checks existed): evaluate and store it again",)

    @property
    def checks_passed(self) -> tuple[str, ...]:
        return tuple(str(check["kind"]) for check in self.checks if check["passed"])

    @property
    def checks_failed(self) -> tuple[str, ...]:
        return tuple(str(check["kind"]) for check in self.checks if not check["passed"])

    @property
    def physics_passed(self) -> bool:
        """Whether the complete walk passed the physics check (False if never checked)."""
        return bool(self.physics is not None and self.physics.get("passed") is True)

    @property
    def physics_reason(self) -> str:
        """Why the pattern is not physics-verified: '' if it passed, else the verdict's reason,
        'not realisable' for a failed walk without one, or 'never checked'."""
        if self.physics is None:
            return "never checked"
        return "" if self.physics_passed else str(self.physics.get("reason") or "not realisable")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready form."""
        return {
            "energy_per_metre": float(self.energy_per_metre),
            "stability_margin_mm": float(self.stability_margin_mm),
            "peak_torque": {str(k): float(v) for k, v in self.peak_torque.items()},
            "peak_power": {str(k): float(v) for k, v in self.peak_power.items()},
            "feasible": bool(self.feasible),
            "reasons": [str(r) for r in self.reasons],
            "realisable": bool(self.realisable),
            "checks": [dict(check) for check in self.checks],
            **({} if self.physics is None else {"physics": json.loads(json.dumps(dict(self.physics)))}),
            **({} if self.segments is None else {"segments": json.loads(json.dumps(dict(self.segments)))}),
            **{name: float(value) for name, value in (("energy_per_metre_absolute", self.energy_per_metre_absolute),
                                                      ("net_work_per_metre", self.net_work_per_metre))
               if value is not None},
            **({} if self.constraints is None else {"constraints": str(self.constraints)}),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PatternMetrics:
        """Inverse of :meth:`to_dict`; raises InvalidPatternError on missing keys."""
        try:
            return cls(
                energy_per_metre=float(data["energy_per_metre"]),
                stability_margin_mm=float(data["stability_margin_mm"]),
                peak_torque={str(k): float(v) for k, v in data["peak_torque"].items()},
                peak_power={str(k): float(v) for k, v in data["peak_power"].items()},
                feasible=bool(data["feasible"]),
                reasons=tuple(str(r) for r in data["reasons"]),
                realisable=bool(data.get("realisable", False)),
                checks=tuple(dict(check) for check in data.get("checks", ())),
                physics=None if data.get("physics") is None else dict(data["physics"]),
                segments=None if data.get("segments") is None else {str(k): dict(v) for k, v in data["segments"].items()},
                energy_per_metre_absolute=_optional_float(data.get("energy_per_metre_absolute")),
                net_work_per_metre=_optional_float(data.get("net_work_per_metre")),
                constraints=None if data.get("constraints") is None else str(data["constraints"]),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InvalidPatternError(f"bad metrics: {exc!r}") from None


def _optional_float(value: Any) -> float | None:
    """``value`` as a float, None kept."""
    return None if value is None else float(value)


def _inserted_id(cursor: sqlite3.Cursor) -> int:
    """The row id of the row the INSERT just run on ``cursor`` made."""
    if cursor.lastrowid is None:
        raise PatternStoreError("the store reported no id for the row just inserted")
    return cursor.lastrowid


def utc_now_iso() -> str:
    """The current UTC time as ISO 8601 with offset, e.g. ``2026-05-01T12:00:00.123456+00:00``."""
    return datetime.now(UTC).isoformat()


@dataclass(frozen=True)
class Provenance:
    """Where a pattern came from.

    ``double_support_split`` names how the dynamics split double-support reactions
    ("pseudoinverse" or "constrained"); ``created_utc`` an ISO 8601 UTC time.
    """

    package_version: str
    seed: int
    ga_settings: Mapping[str, Any]
    double_support_split: str
    created_utc: str = field(default_factory=utc_now_iso)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready form."""
        return {
            "package_version": self.package_version,
            "seed": int(self.seed),
            "ga_settings": dict(self.ga_settings),
            "double_support_split": str(self.double_support_split),
            "created_utc": self.created_utc,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Provenance:
        """Inverse of :meth:`to_dict`; raises InvalidPatternError on missing keys."""
        try:
            return cls(
                package_version=str(data["package_version"]),
                seed=int(data["seed"]),
                ga_settings=dict(data["ga_settings"]),
                double_support_split=str(data["double_support_split"]),
                created_utc=str(data["created_utc"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidPatternError(f"bad provenance: {exc!r}") from None


@dataclass(frozen=True, kw_only=True)
class WalkingPattern:
    """One optimised pattern as given to :meth:`PatternStore.put`.

    ``speed`` m/s; ``parameters`` gait parameter name -> SI value; ``arrays`` any
    named numeric arrays (e.g. ``time (N,)``, ``q (N, 9)``, ``tau (N, 6)``,
    ``phase (N, 2) int8``), stored bit-exact with dtype and shape.
    """

    model_fingerprint: str
    objective: str
    speed: float
    parameters: Mapping[str, float]
    metrics: PatternMetrics
    arrays: Mapping[str, np.ndarray]
    joint_names: tuple[str, ...]
    provenance: Provenance


@dataclass(frozen=True, kw_only=True)
class StoredPattern(WalkingPattern):
    """A pattern read back from a store, with its row id and content checksum."""

    id: int
    checksum: str
    front_id: int | None = None
    """The front this pattern is a member of (objective :data:`FRONT_OBJECTIVE`), else None."""
    front_member: int | None = None


@dataclass(frozen=True)
class PatternSummary:
    """One line of :meth:`PatternStore.list`: the key and headline metrics (J/m, mm)."""

    id: int
    objective: str
    speed: float
    energy_per_metre: float
    stability_margin_mm: float
    feasible: bool
    created_utc: str
    realisable: bool = False
    checks_passed: tuple[str, ...] = ()
    checks_failed: tuple[str, ...] = ()
    front_id: int | None = None
    """The front this pattern is a member of (objective :data:`FRONT_OBJECTIVE`), else None."""
    front_member: int | None = None
    physics_checked: bool = False
    """Whether its complete walk was replayed in the physics engine (PatternMetrics.physics)."""
    physics_passed: bool = False
    physics_reason: str = "never checked"
    """PatternMetrics.physics_reason: '' if it passed."""
    segments: Mapping[str, Mapping[str, Any]] | None = None
    """PatternMetrics.segments: the start's, cycles' and stop's own figures, None if never checked."""


@dataclass(frozen=True)
class FrontSummary:
    """One stored Pareto front: ``speed`` m/s, ``hypervolume`` J/m x mm against
    ``reference`` (``energy_per_metre`` J/m, ``stability_margin_mm`` mm)."""

    id: int
    speed: float
    seed: int
    member_count: int
    hypervolume: float
    reference: Mapping[str, float]
    settings: Mapping[str, Any]
    created_utc: str


def validate_objective(objective: str) -> Objective:
    """``objective`` as an :class:`Objective`, else UnknownObjectiveError."""
    if objective not in OBJECTIVES:
        raise UnknownObjectiveError(
            f"unknown objective {objective!r}; expected one of {', '.join(OBJECTIVES)}"
        )
    return Objective(objective)


def _validate_speed(speed: float) -> float:
    try:
        value = float(speed)
    except (TypeError, ValueError):
        raise InvalidPatternError(f"speed must be a number (m/s), got {speed!r}") from None
    if not math.isfinite(value) or value < 0.0:
        raise InvalidPatternError(f"speed must be finite and >= 0 m/s, got {speed!r}")
    return value


def _validate_arrays(arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    if not isinstance(arrays, Mapping) or not arrays:
        raise InvalidPatternError("a pattern needs at least one named array")
    checked: dict[str, np.ndarray] = {}
    for name, array in arrays.items():
        if not isinstance(name, str) or not name:
            raise InvalidPatternError(f"array names must be non-empty strings, got {name!r}")
        if not isinstance(array, np.ndarray):
            raise InvalidPatternError(f"array {name!r} is a {type(array).__name__}, not an ndarray")
        if array.dtype.kind not in "biufc":
            raise InvalidPatternError(
                f"array {name!r} has dtype {array.dtype}; only numeric and bool arrays are stored"
            )
        checked[name] = np.ascontiguousarray(array)
    return checked


def _content_checksum(
    model_fingerprint: str,
    objective: str,
    speed: float,
    documents: Mapping[str, str],
    arrays: Mapping[str, np.ndarray],
) -> str:
    """SHA-256 over the key, the JSON documents and every array's name, dtype, shape and bytes."""
    digest = hashlib.sha256()
    head = json.dumps([model_fingerprint, objective, float(speed).hex()])
    digest.update(head.encode())
    for key in sorted(documents):
        digest.update(f"\0{key}\0".encode())
        digest.update(documents[key].encode())
    for name in sorted(arrays):
        array = arrays[name]
        digest.update(f"\0{name}\0{array.dtype.str}\0{array.shape}\0".encode())
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def _dumps(value: Any) -> str:
    return json.dumps(value, sort_keys=True, allow_nan=True)


_META_DDL = """
CREATE TABLE meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
)
"""

_PATTERN_DDL_V2 = (
    f"""
CREATE TABLE patterns (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    model_fingerprint TEXT NOT NULL,
    objective TEXT NOT NULL CHECK (objective IN ({", ".join(repr(o.value) for o in OBJECTIVES)})),
    speed REAL NOT NULL,
    created_utc TEXT NOT NULL,
    parameters_json TEXT NOT NULL,
    metrics_json TEXT NOT NULL,
    joint_names_json TEXT NOT NULL,
    provenance_json TEXT NOT NULL,
    checksum TEXT NOT NULL,
    UNIQUE (objective, speed)
)
""",
    """
CREATE TABLE pattern_arrays (
    pattern_id INTEGER NOT NULL REFERENCES patterns(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    dtype TEXT NOT NULL,
    shape_json TEXT NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (pattern_id, name)
)
""",
)


_FRONTS_DDL = """
CREATE TABLE fronts (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    model_fingerprint TEXT NOT NULL,
    speed REAL NOT NULL,
    seed INTEGER NOT NULL,
    created_utc TEXT NOT NULL,
    hypervolume REAL NOT NULL,
    reference_json TEXT NOT NULL,
    settings_json TEXT NOT NULL
)
"""


def _pattern_ddl_v4(table: str = "patterns", arrays: str = "pattern_arrays") -> tuple[str, ...]:
    """v4's pattern tables (under the names given, for the migration's rebuild)."""
    return (
        f"""
CREATE TABLE {table} (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    model_fingerprint TEXT NOT NULL,
    objective TEXT NOT NULL CHECK (objective IN ({", ".join(repr(str(o)) for o in STORED_OBJECTIVES)})),
    speed REAL NOT NULL,
    created_utc TEXT NOT NULL,
    parameters_json TEXT NOT NULL,
    metrics_json TEXT NOT NULL,
    joint_names_json TEXT NOT NULL,
    provenance_json TEXT NOT NULL,
    checksum TEXT NOT NULL,
    realisable INTEGER NOT NULL DEFAULT 0,
    front_id INTEGER REFERENCES fronts(id) ON DELETE CASCADE,
    front_member INTEGER,
    CHECK ((objective = '{FRONT_OBJECTIVE}') = (front_id IS NOT NULL))
)
""",
        f"""
CREATE TABLE {arrays} (
    pattern_id INTEGER NOT NULL REFERENCES {table}(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    dtype TEXT NOT NULL,
    shape_json TEXT NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (pattern_id, name)
)
""",
    )


_PATTERN_INDEXES_V4 = (
    "CREATE UNIQUE INDEX patterns_key ON patterns (objective, speed) WHERE front_id IS NULL",
    "CREATE INDEX patterns_front ON patterns (front_id, front_member)",
)


def _migrate_v3_to_v4(conn: sqlite3.Connection) -> None:
    """Add ``fronts`` and rebuild the pattern tables in the v4 layout (the objective check and
    the key change, which SQLite cannot alter in place), keeping ids, rows and array bytes.
    Runs inside the caller's write transaction; the renames carry the foreign keys along."""
    conn.execute(_FRONTS_DDL)
    for statement in _pattern_ddl_v4("patterns_v4", "pattern_arrays_v4"):
        conn.execute(statement)
    columns = ("id, model_fingerprint, objective, speed, created_utc, parameters_json, metrics_json,"
               " joint_names_json, provenance_json, checksum, realisable")
    conn.execute(f"INSERT INTO patterns_v4 ({columns}) SELECT {columns} FROM patterns")
    conn.execute("INSERT INTO pattern_arrays_v4 SELECT pattern_id, name, dtype, shape_json, data FROM pattern_arrays")
    conn.execute("DROP TABLE pattern_arrays")
    conn.execute("DROP TABLE patterns")
    conn.execute("ALTER TABLE patterns_v4 RENAME TO patterns")
    conn.execute("ALTER TABLE pattern_arrays_v4 RENAME TO pattern_arrays")
    for statement in _PATTERN_INDEXES_V4:
        conn.execute(statement)


def _migrate_v1_to_v2(conn: sqlite3.Connection) -> None:
    """v1 kept every array of a pattern in one ``arrays_npz`` blob and had no checksum or
    ``created_utc`` column; rebuild ``patterns`` in the v2 layout, one ``pattern_arrays``
    row per array, keeping ids. Runs inside the caller's write transaction."""
    old_rows = conn.execute(
        "SELECT id, model_fingerprint, objective, speed, parameters_json, metrics_json,"
        " joint_names_json, provenance_json, arrays_npz FROM patterns ORDER BY id"
    ).fetchall()
    conn.execute("DROP TABLE patterns")
    for statement in _PATTERN_DDL_V2:
        conn.execute(statement)
    for row in old_rows:
        (pid, fingerprint, objective, speed, params, metrics, names, provenance, npz) = row
        try:
            with np.load(io.BytesIO(npz), allow_pickle=False) as archive:
                arrays = {name: archive[name] for name in archive.files}
        except (ValueError, OSError) as exc:
            raise CorruptStoreError(f"v1 pattern {pid}: unreadable arrays ({exc})") from None
        documents = {
            "parameters": _dumps(json.loads(params)),
            "metrics": _dumps(json.loads(metrics)),
            "joint_names": _dumps(json.loads(names)),
            "provenance": _dumps(json.loads(provenance)),
        }
        created = json.loads(provenance).get("created_utc", "")
        checksum = _content_checksum(fingerprint, objective, speed, documents, arrays)
        conn.execute(
            "INSERT INTO patterns (id, model_fingerprint, objective, speed, created_utc,"
            " parameters_json, metrics_json, joint_names_json, provenance_json, checksum)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                pid, fingerprint, objective, speed, created, documents["parameters"],
                documents["metrics"], documents["joint_names"], documents["provenance"], checksum,
            ),
        )
        _insert_arrays(conn, pid, arrays)


def _migrate_v2_to_v3(conn: sqlite3.Connection) -> None:
    """v3 adds the ``realisable`` column; patterns of older stores were never checked: 0."""
    conn.execute("ALTER TABLE patterns ADD COLUMN realisable INTEGER NOT NULL DEFAULT 0")


_REALISABILITY_CHECKS_REQUIRED = ("zmp_margin", "contact_forces", "joint_position")
"""Checks a pattern's metrics must record, all passed, to be stored as realisable."""


def _validate_realisability(metrics: PatternMetrics) -> None:
    if not metrics.realisable:
        return
    missing = [kind for kind in _REALISABILITY_CHECKS_REQUIRED if kind not in metrics.checks_passed]
    if metrics.checks_failed or missing:
        raise InvalidPatternError(
            "a pattern is stored as realisable only if it passed every realisability check; failed: "
            f"{list(metrics.checks_failed)}, not recorded as passed: {missing}")


_MIGRATIONS = {1: _migrate_v1_to_v2, 2: _migrate_v2_to_v3, 3: _migrate_v3_to_v4}
"""``from_version -> step`` that brings a store to ``from_version + 1``."""


def _insert_arrays(conn: sqlite3.Connection, pattern_id: int, arrays: Mapping[str, np.ndarray]) -> None:
    conn.executemany(
        "INSERT INTO pattern_arrays (pattern_id, name, dtype, shape_json, data) VALUES (?, ?, ?, ?, ?)",
        [
            (pattern_id, name, array.dtype.str, json.dumps(list(array.shape)), array.tobytes())
            for name, array in sorted(arrays.items())
        ],
    )


class PatternStore(ClosedOnExit):
    """A heeltoe pattern store file, opened for one robot model (use as a context manager).

    ``create``: make a new store if ``path`` does not exist (else raise
    PatternStoreError). One writer at a time; readers in other processes see
    only committed patterns.  ``any_thread``: the object may be used from several
    threads, one at a time (the caller serialises, e.g. a mutually exclusive ROS
    callback group); by default only the opening thread may use it.  An existing store
    this process cannot write is opened read-only (``read_only`` says so).
    """

    def __init__(self, path: str | Path, model_fingerprint: str, *, create: bool = True,
                 any_thread: bool = False) -> None:
        self.path = Path(path)
        self.model_fingerprint = model_fingerprint
        if not isinstance(model_fingerprint, str) or not model_fingerprint:
            raise ForeignStoreError("a model fingerprint (sha256 hex) is required")
        exists = self.path.exists()
        if not exists and not create:
            raise PatternStoreError(f"{self.path}: no pattern store here")
        if exists and self.path.stat().st_size == 0:
            raise NotAStoreError(f"{self.path}: an empty (0-byte) file, not a heeltoe pattern store: an interrupted "
                                 "copy or creation leaves one; move it away to create a new store there")
        if exists:
            self._check_header()
        self.read_only = exists and not (os.access(self.path, os.W_OK) and os.access(self.path.parent, os.W_OK))
        self._conn = self._connect(any_thread)
        try:
            self._configure()
            self._prepare_read_only() if self.read_only else self._prepare()
        except sqlite3.DatabaseError as exc:
            self._conn.close()
            raise NotAStoreError(f"{self.path}: not a heeltoe pattern store ({exc})") from None
        except BaseException:
            self._conn.close()
            raise

    def _check_header(self) -> None:
        with self.path.open("rb") as handle:
            head = handle.read(len(_SQLITE_MAGIC))
        if head != _SQLITE_MAGIC:
            raise NotAStoreError(f"{self.path}: not a heeltoe pattern store (not an SQLite file)")

    def _connect(self, any_thread: bool) -> sqlite3.Connection:
        def connect(database: str | Path, uri: bool = False) -> sqlite3.Connection:
            return sqlite3.connect(database, timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None,
                                   check_same_thread=not any_thread, uri=uri)

        if not self.read_only:
            return connect(self.path)
        uri = f"file:{urllib.parse.quote(str(self.path.resolve()))}?mode=ro"
        conn = connect(uri, uri=True)
        try:
            conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
            return conn
        except sqlite3.OperationalError:  # a WAL store on a read-only filesystem: no WAL index can be made
            conn.close()
            return connect(uri + "&immutable=1", uri=True)

    def _configure(self) -> None:
        self._conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
        if self.read_only:
            return
        mode = self._conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if mode.lower() != "wal":
            raise PatternStoreError(f"{self.path}: could not switch to WAL mode (got {mode})")
        self._conn.execute("PRAGMA synchronous = FULL")
        self._conn.execute("PRAGMA foreign_keys = ON")

    def _prepare(self) -> None:
        """Create, migrate or check the store, all inside one write transaction."""
        with self._write():
            version = self._conn.execute("PRAGMA user_version").fetchone()[0]
            app_id = self._conn.execute("PRAGMA application_id").fetchone()[0]
            tables = {
                row[0] for row in self._conn.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
            if version == 0 and app_id == 0 and not tables:
                self._create_schema()
                return
            if app_id != APPLICATION_ID or "meta" not in tables:
                raise NotAStoreError(f"{self.path}: not a heeltoe pattern store (foreign SQLite database)")
            if self._meta("application") != APPLICATION_NAME:
                raise NotAStoreError(f"{self.path}: not a heeltoe pattern store (meta.application differs)")
            if version > SCHEMA_VERSION:
                raise PatternStoreError(
                    f"{self.path}: schema v{version} is newer than this heeltoe (v{SCHEMA_VERSION})"
                )
            stored_model = self._meta("model_fingerprint")
            if stored_model != self.model_fingerprint:
                raise ForeignStoreError(
                    f"{self.path}: store made for model {stored_model}, not {self.model_fingerprint}"
                )
            while version < SCHEMA_VERSION:
                _MIGRATIONS[version](self._conn)
                version += 1
                self._conn.execute(f"PRAGMA user_version = {version}")
        problems = [row[0] for row in self._conn.execute("PRAGMA quick_check")]
        if problems != ["ok"]:
            raise CorruptStoreError(f"{self.path}: damaged: {'; '.join(problems[:5])}")

    def _prepare_read_only(self) -> None:
        """Check a store opened read-only: the same checks as ``_prepare``, nothing created or migrated."""
        with self._read():
            version = self._conn.execute("PRAGMA user_version").fetchone()[0]
            app_id = self._conn.execute("PRAGMA application_id").fetchone()[0]
            tables = {row[0] for row in self._conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if app_id != APPLICATION_ID or "meta" not in tables or self._meta("application") != APPLICATION_NAME:
                raise NotAStoreError(f"{self.path}: not a heeltoe pattern store (opened read-only)")
            if version != SCHEMA_VERSION:
                raise PatternStoreError(f"{self.path}: schema v{version}, this heeltoe reads v{SCHEMA_VERSION}; "
                                        "it is read-only here, so it cannot be migrated: open it writable once")
            stored_model = self._meta("model_fingerprint")
            if stored_model != self.model_fingerprint:
                raise ForeignStoreError(
                    f"{self.path}: store made for model {stored_model}, not {self.model_fingerprint}"
                )
        problems = [row[0] for row in self._conn.execute("PRAGMA quick_check")]
        if problems != ["ok"]:
            raise CorruptStoreError(f"{self.path}: damaged: {'; '.join(problems[:5])}")

    def _create_schema(self) -> None:
        for statement in (_META_DDL, _FRONTS_DDL, *_pattern_ddl_v4(), *_PATTERN_INDEXES_V4):
            self._conn.execute(statement)
        self._conn.executemany(
            "INSERT INTO meta (key, value) VALUES (?, ?)",
            [
                ("application", APPLICATION_NAME),
                ("model_fingerprint", self.model_fingerprint),
                ("created_utc", utc_now_iso()),
            ],
        )
        self._conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        self._conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    def _meta(self, key: str) -> str | None:
        row = self._conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def _write(self) -> _Transaction:
        if self.read_only:
            raise PatternStoreError(f"{self.path}: opened read-only (this process cannot write the file or its "
                                    "folder): nothing can be put or deleted")
        return _Transaction(self._conn, "BEGIN IMMEDIATE")

    def _read(self) -> _Transaction:
        return _Transaction(self._conn, "BEGIN")

    def close(self) -> None:
        """Close the connection (idempotent; also on leaving a ``with`` block)."""
        self._conn.close()

    def put(self, pattern: WalkingPattern) -> int:
        """Store ``pattern`` in one transaction, replacing any pattern under its key; return its id."""
        objective = validate_objective(pattern.objective)
        prepared = self._prepared(pattern, objective)
        with self._write():
            self._conn.execute("DELETE FROM patterns WHERE objective = ? AND speed = ?", (objective, prepared[0]))
            return self._insert(*prepared)

    def put_front(self, members: Sequence[WalkingPattern], *, seed: int, hypervolume: float,
                  reference: Mapping[str, float], settings: Mapping[str, Any]) -> int:
        """Store a Pareto front in one transaction: every member (objective :data:`FRONT_OBJECTIVE`,
        all at one speed, in the order given) as a pattern of a new front; return the front's id.

        ``hypervolume`` J/m x mm against ``reference`` (``energy_per_metre``, ``stability_margin_mm``);
        ``settings`` what produced the front (JSON-ready).  Earlier fronts are kept.
        """
        if not members:
            raise InvalidPatternError("a front needs at least one member")
        prepared = []
        for member in members:
            if member.objective != FRONT_OBJECTIVE:
                raise InvalidPatternError(f"a front member's objective is {FRONT_OBJECTIVE!r}, not {member.objective!r}")
            prepared.append(self._prepared(member, FRONT_OBJECTIVE))
        speeds = {p[0] for p in prepared}
        if len(speeds) != 1:
            raise InvalidPatternError(f"a front's members share one speed, got {sorted(speeds)} m/s")
        try:
            reference_json = _dumps({k: float(reference[k]) for k in ("energy_per_metre", "stability_margin_mm")})
            settings_json = _dumps(dict(settings))
            hypervolume = float(hypervolume)
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidPatternError(f"bad front description: {exc!r}") from None
        with self._write():
            cursor = self._conn.execute(
                "INSERT INTO fronts (model_fingerprint, speed, seed, created_utc, hypervolume, reference_json,"
                " settings_json) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (self.model_fingerprint, speeds.pop(), int(seed), utc_now_iso(), hypervolume, reference_json,
                 settings_json))
            front_id = _inserted_id(cursor)
            for index, prepared_member in enumerate(prepared):
                self._insert(*prepared_member, front=(front_id, index))
        return front_id

    def _prepared(self, pattern: WalkingPattern, objective: str
                  ) -> tuple[float, str, dict[str, str], dict[str, np.ndarray], str, str, bool]:
        """``(speed, objective, documents, arrays, created_utc, checksum, realisable)`` of a pattern to insert,
        or InvalidPatternError."""
        if pattern.model_fingerprint != self.model_fingerprint:
            raise ForeignStoreError(
                f"pattern made for model {pattern.model_fingerprint}, store serves {self.model_fingerprint}"
            )
        speed = _validate_speed(pattern.speed)
        arrays = _validate_arrays(pattern.arrays)
        if not isinstance(pattern.metrics, PatternMetrics):
            raise InvalidPatternError("metrics must be a PatternMetrics")
        _validate_realisability(pattern.metrics)
        if not isinstance(pattern.provenance, Provenance):
            raise InvalidPatternError("provenance must be a Provenance")
        names = tuple(pattern.joint_names)
        if not names or not all(isinstance(n, str) and n for n in names):
            raise InvalidPatternError("joint_names must be non-empty strings")
        try:
            parameters = {str(k): float(v) for k, v in pattern.parameters.items()}
        except (TypeError, ValueError, AttributeError):
            raise InvalidPatternError("parameters must map names to floats") from None
        documents = {
            "parameters": _dumps(parameters),
            "metrics": _dumps(pattern.metrics.to_dict()),
            "joint_names": _dumps(list(names)),
            "provenance": _dumps(pattern.provenance.to_dict()),
        }
        checksum = _content_checksum(self.model_fingerprint, objective, speed, documents, arrays)
        return speed, objective, documents, arrays, pattern.provenance.created_utc, checksum, pattern.metrics.realisable

    def _insert(self, speed: float, objective: str, documents: Mapping[str, str], arrays: Mapping[str, np.ndarray],
                created_utc: str, checksum: str, realisable: bool, front: tuple[int, int] | None = None) -> int:
        """Insert one prepared pattern inside the caller's write transaction; return its id."""
        front_id, member = front if front is not None else (None, None)
        cursor = self._conn.execute(
            "INSERT INTO patterns (model_fingerprint, objective, speed, created_utc, parameters_json,"
            " metrics_json, joint_names_json, provenance_json, checksum, realisable, front_id, front_member)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (self.model_fingerprint, objective, speed, created_utc, documents["parameters"], documents["metrics"],
             documents["joint_names"], documents["provenance"], checksum, int(realisable), front_id, member),
        )
        pattern_id = _inserted_id(cursor)
        _insert_arrays(self._conn, pattern_id, arrays)
        return pattern_id

    def fronts(self, min_speed: float | None = None, max_speed: float | None = None) -> list[FrontSummary]:
        """Stored fronts by speed then id, optionally within ``[min_speed, max_speed]`` m/s."""
        low = -math.inf if min_speed is None else float(min_speed)
        high = math.inf if max_speed is None else float(max_speed)
        with self._read():
            rows = self._conn.execute(
                "SELECT f.id, f.speed, f.seed, count(p.id), f.hypervolume, f.reference_json, f.settings_json,"
                " f.created_utc FROM fronts f LEFT JOIN patterns p ON p.front_id = f.id"
                " WHERE f.speed >= ? AND f.speed <= ? GROUP BY f.id ORDER BY f.speed, f.id", (low, high)).fetchall()
        return [FrontSummary(id=fid, speed=speed, seed=seed, member_count=count, hypervolume=hypervolume,
                             reference=json.loads(reference), settings=json.loads(settings), created_utc=created)
                for fid, speed, seed, count, hypervolume, reference, settings, created in rows]

    def front_members(self, front_id: int) -> list[PatternSummary]:
        """The members of front ``front_id`` in their stored order (by increasing energy as the
        optimiser stores them)."""
        members = [s for s in self.list(FRONT_OBJECTIVE) if s.front_id == int(front_id)]
        if not members:
            raise PatternNotFoundError(f"no front with id {front_id}")
        return sorted(members, key=lambda s: -1 if s.front_member is None else s.front_member)

    def select_front_member(self, speed: float, selection: str, *, min_margin_mm: float = -math.inf,
                            max_energy: float = math.inf, front_id: int | None = None,
                            realisable_only: bool = False, verified_only: bool = False) -> StoredPattern:
        """A feasible front member at exactly ``speed`` (m/s; of front ``front_id`` if given, else
        of every front at that speed): ``"least_energy"`` among members with a margin of at least
        ``min_margin_mm`` (mm), or ``"largest_margin"`` among members with an energy of at most
        ``max_energy`` (J/m); ``realisable_only``: only realisable members count; ``verified_only``:
        only members whose complete walk passed the physics check count (members that would
        otherwise qualify are skipped, and if that leaves none, the error names each one's
        reason).  Ties go to the lower id.
        """
        if selection not in FRONT_SELECTIONS:
            raise InvalidPatternError(f"selection must be one of {choice_list(FrontSelection)}, got {selection!r}")
        candidates = [s for s in self.list(FRONT_OBJECTIVE)
                      if s.speed == float(speed) and s.feasible and (s.realisable or not realisable_only)
                      and (front_id is None or s.front_id == front_id)
                      and s.stability_margin_mm >= min_margin_mm and s.energy_per_metre <= max_energy]
        at = f"front {front_id}" if front_id is not None else f"{float(speed)!r} m/s"
        which = "realisable" if realisable_only else "feasible"
        if not candidates:
            raise PatternNotFoundError(f"no {which} front member at {at} with margin >= {min_margin_mm:g} mm "
                                       f"and energy <= {max_energy:g} J/m (stored fronts: {self._front_speeds()})")
        if verified_only:
            unverified = [s for s in candidates if not s.physics_passed]
            candidates = [s for s in candidates if s.physics_passed]
            if not candidates:
                reasons = "; ".join(f"member {s.front_member} of front {s.front_id}: {s.physics_reason}"
                                    for s in unverified)
                raise PatternNotFoundError(f"no physics-checked {which} front member at {at} with margin >= "
                                           f"{min_margin_mm:g} mm and energy <= {max_energy:g} J/m; "
                                           f"{len(unverified)} qualify otherwise but have not passed ({reasons})")
        if selection == FrontSelection.LEAST_ENERGY:
            chosen = min(candidates, key=lambda s: (s.energy_per_metre, s.id))
        else:
            chosen = min(candidates, key=lambda s: (-s.stability_margin_mm, s.id))
        return self.get_by_id(chosen.id)

    def _front_speeds(self) -> str:
        speeds = sorted({front.speed for front in self.fronts()})
        return ", ".join(f"{v:g} m/s" for v in speeds) or "none"

    def get(self, objective: str, speed: float, realisable_only: bool = False) -> StoredPattern:
        """The pattern stored under exactly ``(objective, speed)`` (m/s); ``realisable_only``:
        PatternNotFoundError unless it is realisable."""
        validate_objective(objective)
        with self._read():
            row = self._conn.execute(
                "SELECT id FROM patterns WHERE objective = ? AND speed = ? AND realisable >= ?",
                (objective, float(speed), int(realisable_only)),
            ).fetchone()
            if row is None:
                raise PatternNotFoundError(self._not_found_message(objective, speed, realisable_only))
            return self._load(row[0])

    def get_by_id(self, pattern_id: int) -> StoredPattern:
        """The pattern with row id ``pattern_id``."""
        with self._read():
            return self._load(int(pattern_id))

    def nearest(self, objective: str, speed: float, max_distance: float | None = None,
                realisable_only: bool = False) -> StoredPattern:
        """The pattern of ``objective`` whose speed is closest to ``speed`` (ties: the slower).

        ``max_distance`` (m/s): raise PatternNotFoundError if the closest is farther;
        ``realisable_only``: only realisable patterns count.
        """
        validate_objective(objective)
        target = float(speed)
        with self._read():
            row = self._conn.execute(
                "SELECT id, speed FROM patterns WHERE objective = ? AND realisable >= ?"
                " ORDER BY abs(speed - ?), speed LIMIT 1",
                (objective, int(realisable_only), target),
            ).fetchone()
            if row is None or (max_distance is not None and abs(row[1] - target) > max_distance):
                raise PatternNotFoundError(self._not_found_message(objective, speed, realisable_only))
            return self._load(row[0])

    def list(
        self,
        objective: str | None = None,
        min_speed: float | None = None,
        max_speed: float | None = None,
    ) -> list[PatternSummary]:
        """Summaries ordered by objective then speed, optionally within ``[min_speed, max_speed]`` m/s."""
        clauses: list[str] = []
        args: list[Any] = []
        if objective is not None:
            clauses.append("objective = ?")
            args.append(objective if objective == FRONT_OBJECTIVE else validate_objective(objective))
        if min_speed is not None:
            clauses.append("speed >= ?")
            args.append(float(min_speed))
        if max_speed is not None:
            clauses.append("speed <= ?")
            args.append(float(max_speed))
        where = f"WHERE {' AND '.join(clauses)}" if clauses else ""
        with self._read():
            rows = self._conn.execute(
                f"SELECT id, objective, speed, metrics_json, created_utc, front_id, front_member FROM patterns {where}"
                " ORDER BY objective, speed, front_id, front_member",
                args,
            ).fetchall()
        summaries = []
        for pid, obj, spd, metrics_json, created, front_id, front_member in rows:
            metrics = PatternMetrics.from_dict(json.loads(metrics_json))
            summaries.append(
                PatternSummary(
                    id=pid, objective=obj, speed=spd,
                    energy_per_metre=metrics.energy_per_metre,
                    stability_margin_mm=metrics.stability_margin_mm,
                    feasible=metrics.feasible, created_utc=created, realisable=metrics.realisable,
                    checks_passed=metrics.checks_passed, checks_failed=metrics.checks_failed,
                    front_id=front_id, front_member=front_member, physics_checked=metrics.physics is not None,
                    physics_passed=metrics.physics_passed, physics_reason=metrics.physics_reason,
                    segments=metrics.segments,
                )
            )
        return summaries

    def speed_range(self, objective: str, realisable_only: bool = False) -> tuple[float, float] | None:
        """``(slowest, fastest)`` stored speed of ``objective`` (m/s), or None if it has none."""
        validate_objective(objective)
        with self._read():
            return self._speed_range(objective, realisable_only)

    def _speed_range(self, objective: str, realisable_only: bool = False) -> tuple[float, float] | None:
        low, high = self._conn.execute(
            "SELECT min(speed), max(speed) FROM patterns WHERE objective = ? AND realisable >= ?",
            (objective, int(realisable_only)),
        ).fetchone()
        return None if low is None else (low, high)

    def delete(self, objective: str, speed: float) -> None:
        """Remove the pattern under exactly ``(objective, speed)``."""
        validate_objective(objective)
        with self._write():
            cursor = self._conn.execute(
                "DELETE FROM patterns WHERE objective = ? AND speed = ?", (objective, float(speed))
            )
            if cursor.rowcount == 0:
                raise PatternNotFoundError(self._not_found_message(objective, speed))

    def content_version(self) -> tuple[int, int]:
        """A value that changes whenever a write to the store was committed since it was last
        read, by this connection or by any other (another process's included): what a cache
        of loaded patterns is valid for."""
        (data_version,) = self._conn.execute("PRAGMA data_version").fetchone()
        return int(data_version), self._conn.total_changes

    def integrity_problems(self) -> builtins.list[str]:  # ``list`` in this class is the method above
        """``PRAGMA integrity_check`` plus every pattern whose checksum fails; empty if sound."""
        problems = [row[0] for row in self._conn.execute("PRAGMA integrity_check")]
        problems = [] if problems == ["ok"] else problems
        with self._read():
            for (pid,) in self._conn.execute("SELECT id FROM patterns ORDER BY id").fetchall():
                try:
                    self._load(pid)
                except CorruptStoreError as exc:
                    problems.append(str(exc))
        return problems

    def _not_found_message(self, objective: str, speed: float, realisable_only: bool = False) -> str:
        span = self._speed_range(objective, realisable_only)
        which = "realisable " if realisable_only else ""
        stored = "none stored" if span is None else f"stored speeds {span[0]:g}..{span[1]:g} m/s"
        return f"no {which}{objective} pattern at {float(speed)!r} m/s ({stored})"

    def _load(self, pattern_id: int) -> StoredPattern:
        """Read one pattern inside the caller's read transaction and verify its checksum."""
        row = self._conn.execute(
            "SELECT model_fingerprint, objective, speed, parameters_json, metrics_json,"
            " joint_names_json, provenance_json, checksum, front_id, front_member FROM patterns WHERE id = ?",
            (pattern_id,),
        ).fetchone()
        if row is None:
            raise PatternNotFoundError(f"no pattern with id {pattern_id}")
        fingerprint, objective, speed, params, metrics, names, provenance, checksum, front_id, front_member = row
        if fingerprint != self.model_fingerprint:
            raise ForeignStoreError(f"pattern {pattern_id} was made for model {fingerprint}")
        arrays: dict[str, np.ndarray] = {}
        for name, dtype, shape_json, data in self._conn.execute(
            "SELECT name, dtype, shape_json, data FROM pattern_arrays WHERE pattern_id = ? ORDER BY name",
            (pattern_id,),
        ):
            try:
                array = np.frombuffer(data, dtype=np.dtype(dtype)).reshape(json.loads(shape_json))
            except (TypeError, ValueError) as exc:
                raise CorruptStoreError(f"pattern {pattern_id}: array {name!r} unreadable ({exc})") from None
            arrays[name] = array.copy()
        documents = {"parameters": params, "metrics": metrics, "joint_names": names, "provenance": provenance}
        actual = _content_checksum(fingerprint, objective, speed, documents, arrays)
        if actual != checksum:
            raise CorruptStoreError(f"pattern {pattern_id}: checksum mismatch (stored {checksum}, got {actual})")
        try:
            return StoredPattern(
                id=pattern_id,
                checksum=checksum,
                front_id=front_id,
                front_member=front_member,
                model_fingerprint=fingerprint,
                objective=objective,
                speed=speed,
                parameters=json.loads(params),
                metrics=PatternMetrics.from_dict(json.loads(metrics)),
                arrays=arrays,
                joint_names=tuple(json.loads(names)),
                provenance=Provenance.from_dict(json.loads(provenance)),
            )
        except InvalidPatternError as exc:
            raise CorruptStoreError(f"pattern {pattern_id}: {exc}") from None


class _Transaction:
    """``BEGIN ... COMMIT`` on an autocommit connection; ROLLBACK if the body raises."""

    def __init__(self, conn: sqlite3.Connection, begin: str) -> None:
        self._conn = conn
        self._begin = begin

    def __enter__(self) -> None:
        self._conn.execute(self._begin)

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self._conn.execute("COMMIT")
        elif self._conn.in_transaction:
            self._conn.execute("ROLLBACK")
