"""Crash-tolerant rosbag2 recording: one bag, split into storage files that are each finished in turn.

rosbags' writers (and MCAP files generally) are readable only when closed, so a recorder
that is killed loses its open file. :class:`SplitBagRecorder` therefore splits the bag
as ``ros2 bag record --max-bag-duration/--max-bag-size`` does, into short files::

    <bag>/metadata.yaml                  lists the finished files (rewritten after each)
    <bag>/<bag>_0.mcap                   finished, readable
    <bag>/<bag>_1.mcap
    <bag>/.partial/<bag>_2/<bag>_2.mcap  open (or left by a crash)

The open file is written under ``.partial/``; when it is finished it is closed, fsynced,
renamed into the bag folder and ``metadata.yaml`` is rewritten atomically (see
``heeltoe_recording.bag_metadata``), so ``ros2 bag info``/``ros2 bag play`` take the
finished part of the bag at any moment. While a file is open its data are pushed to disk
every ``flush_seconds`` (MCAP: the pending chunk is finished and written; sqlite3: the
transaction is committed), so ``heeltoe_recording.bag_salvage`` recovers all but the last
flush interval of a file whose recorder was killed.

MCAP files are written with the ``mcap`` library the way rosbag2_storage_mcap writes
them: profile ``ros2``, schemas ``ros2msg``, channel metadata ``offered_qos_profiles``
and ``topic_type_hash``, a ``rosbag2`` metadata record with ``ROS_DISTRO``, uncompressed
chunks. sqlite3 files are written with rosbags' writer (one thread only: Python's sqlite3
connections are bound to their thread), whose transaction is committed through its
``conn`` attribute (not documented API; rosbags is pinned and the salvage tests use it).

A failed write (a full disk: ``OSError``; sqlite3's ``database or disk is full``) stops
the recording: the open file is left for salvage, every finished file and the metadata
stay as they were, and every later call raises :class:`RecordingStopped` with the reason.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import sqlite3
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from heeltoe_recording.bag_metadata import (
    METADATA_VERSION,
    ROS_DISTRO,
    STORAGE_SUFFIXES,
    FileSummary,
    Storage,
    TopicInfo,
    file_summary,
    listed_files,
    qos_yaml,
    read_metadata,
    split_file_index,
    storage_files,
    write_metadata,
)
from heeltoe_ros.atomic_file import fsync_path
from heeltoe_ros.closing import ClosedOnExit

PARTIAL_DIR = ".partial"
MCAP_CHUNK_BYTES = 768 * 1024
"""Uncompressed MCAP chunk size, rosbag2_storage_mcap's default."""

_IDL_MARK = "=" * 80 + "\nIDL: "


class RecorderError(RuntimeError):
    """The recorder was misused (unknown topic, closed, bad settings)."""


class RecordingStopped(RecorderError):
    """Writing failed (e.g. the disk is full): the recording stopped; finished files are kept."""


def split_file_name(bag_dir: Path, index: int, storage: Storage) -> str:
    """``<bag>_<index>.<suffix>``: rosbag2's name of a bag's split storage file."""
    return f"{bag_dir.name}_{index}{STORAGE_SUFFIXES[storage]}"


def unfinished_files(bag_dir: str | Path) -> list[Path]:
    """The folders of files left open in ``.partial/`` (by a crash, or by a recorder still running)."""
    root = Path(bag_dir)
    partial = root / PARTIAL_DIR
    found = [p for p in partial.iterdir() if p.is_dir() and _partial_index(root, p) is not None] \
        if partial.is_dir() else []
    return sorted(found, key=lambda p: _partial_index(root, p) or 0)


def _partial_index(bag_dir: Path, folder: Path) -> int | None:
    match = re.fullmatch(rf"{re.escape(bag_dir.name)}_(\d+)", folder.name)
    return int(match.group(1)) if match else None


def partial_folder_of(bag_dir: Path, index: int) -> Path:
    return bag_dir / PARTIAL_DIR / f"{bag_dir.name}_{index}"


def jazzy_typestore(msg_dirs: Iterable[str | Path] = ()) -> Typestore:
    """rosbags' ROS 2 Jazzy typestore plus the ``.msg`` files of each ``<package>/msg`` folder."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    for msg_dir in msg_dirs:
        register_msg_dir(typestore, msg_dir)
    return typestore


def register_msg_dir(typestore: Typestore, msg_dir: str | Path, package: str | None = None) -> list[str]:
    """Register every ``*.msg`` in ``msg_dir`` as ``<package>/msg/<Name>``; return the type names.

    ``package`` defaults to the name of the folder holding ``msg_dir``.
    """
    folder = Path(msg_dir)
    package = package or folder.resolve().parent.name
    types: dict[str, Any] = {}
    for msg_file in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(msg_file.read_text(), f"{package}/msg/{msg_file.stem}"))
    typestore.register(types)
    return sorted(types)


def types_from_definition(msgtype: str, definition: str, encoding: str = "ros2msg") -> dict[str, Any]:
    """rosbags types of a definition as bags store it (encoding ``ros2msg`` or ``ros2idl``)."""
    if encoding == "ros2idl":
        return get_types_from_idl(definition)
    if encoding != "ros2msg":
        raise RecorderError(f"{msgtype}: unsupported message definition encoding {encoding!r}")
    return get_types_from_msg(definition, msgtype)


def message_definition(typestore: Typestore, msgtype: str) -> tuple[str, str]:
    """(definition text, encoding ``ros2msg`` or ``ros2idl``) of ``msgtype`` as bags store it."""
    text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
    return text, "ros2idl" if text.startswith(_IDL_MARK) else "ros2msg"


def _default_open(path: Path) -> BinaryIO:
    return path.open("xb")


class McapFileWriter:
    """One MCAP storage file, written as rosbag2_storage_mcap writes it (see the module text)."""

    def __init__(self, path: Path, open_stream: Callable[[Path], BinaryIO] = _default_open) -> None:
        self.path = path
        self._stream = open_stream(path)
        self._writer = McapWriter(self._stream, chunk_size=MCAP_CHUNK_BYTES, compression=CompressionType.NONE)
        self._writer.start(profile="ros2", library=f"heeltoe bag_recorder, mcap {version('mcap')}")
        self._schemas: dict[str, int] = {}

    def add_topic(self, topic: TopicInfo, definition: str, encoding: str) -> int:
        """Register ``topic``; return its channel id."""
        if topic.msgtype not in self._schemas:
            self._schemas[topic.msgtype] = self._writer.register_schema(topic.msgtype, encoding, definition.encode())
        return self._writer.register_channel(
            topic.name, topic.serialization_format, self._schemas[topic.msgtype],
            {"offered_qos_profiles": qos_yaml(topic.offered_qos_profiles),
             "topic_type_hash": topic.type_description_hash})

    def write(self, channel: int, timestamp_ns: int, data: bytes) -> None:
        self._writer.add_message(channel, timestamp_ns, data, timestamp_ns)

    def flush(self) -> None:
        """Finish the pending chunk and push everything to the file."""
        self._writer.flush()

    def close(self) -> None:
        """Write the ``rosbag2`` metadata record, the summary and the footer; fsync; close."""
        self._writer.add_metadata("rosbag2", {"ROS_DISTRO": ROS_DISTRO})
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()

    def abort(self) -> None:
        """Close without finishing (after a failed write); what reached the file stays for salvage."""
        with contextlib.suppress(OSError):
            self._stream.close()


class Sqlite3FileWriter:
    """One sqlite3 storage file, written with rosbags' writer in its own folder (``<dir>/<dir>.db3``)."""

    def __init__(self, folder: Path) -> None:
        self._writer = Writer(folder, version=METADATA_VERSION, storage_plugin=StoragePlugin.SQLITE3)
        self._writer.open()
        self.path = folder / f"{folder.name}.db3"
        self._connections: list[Any] = []

    def add_topic(self, topic: TopicInfo, definition: str, encoding: str) -> int:
        self._connections.append(self._writer.add_connection(
            topic.name, topic.msgtype, msgdef=definition, rihs01=topic.type_description_hash,
            serialization_format=topic.serialization_format, offered_qos_profiles=topic.offered_qos_profiles))
        return len(self._connections) - 1

    def write(self, channel: int, timestamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[channel], timestamp_ns, data)

    def _connection(self) -> sqlite3.Connection:
        """The open storage's database connection (AttributeError once the writer is closed)."""
        storage = self._writer.storage
        if not isinstance(storage, Sqlite3Writer):
            raise AttributeError(f"{self.path}: the sqlite3 storage is not open")
        return storage.conn

    def flush(self) -> None:
        self._connection().commit()

    def close(self) -> None:
        """Close; the stored bag metadata names the distribution as rosbag2 does (rosbags writes its own name)."""
        self._writer.close()
        conn = sqlite3.connect(self.path)
        try:
            for (text,) in conn.execute("SELECT metadata FROM metadata").fetchall():
                info = yaml.safe_load(text)
                info["ros_distro"] = ROS_DISTRO
                conn.execute("UPDATE metadata SET metadata = ?", (yaml.safe_dump(info, sort_keys=False),))
            conn.commit()
        finally:
            conn.close()
        fsync_path(self.path)

    def abort(self) -> None:
        with contextlib.suppress(sqlite3.Error, AttributeError):
            self._connection().close()


def open_file_writer(folder: Path, storage: Storage,
                     open_stream: Callable[[Path], BinaryIO] = _default_open) -> McapFileWriter | Sqlite3FileWriter:
    """A writer of the storage file ``<folder>/<folder name>.<suffix>``; ``folder`` must not exist."""
    if storage == Storage.MCAP:
        folder.mkdir(parents=True)
        return McapFileWriter(folder / f"{folder.name}.mcap", open_stream)
    folder.parent.mkdir(parents=True, exist_ok=True)
    return Sqlite3FileWriter(folder)


def publish_file(written: Path, final: Path) -> None:
    """Make the closed storage file ``written`` durable under ``final`` (atomic rename), then remove its folder."""
    if final.exists():
        raise RecorderError(f"{final} exists already, not overwriting")
    fsync_path(written)
    os.rename(written, final)
    fsync_path(final.parent)
    shutil.rmtree(written.parent)


class _OpenFile:
    """The file being written: its writer, channel per topic, and what it has taken."""

    def __init__(self, index: int, writer: McapFileWriter | Sqlite3FileWriter) -> None:
        self.index = index
        self.writer = writer
        self.channels: dict[str, int] = {}
        self.first_timestamp_ns: int | None = None
        self.messages = 0
        self.bytes = 0


class SplitBagRecorder(ClosedOnExit):
    """Record serialized messages into one rosbag2 bag split into short storage files.

    A file is finished before a message whose timestamp is ``split_seconds`` (s) or more
    after the file's first, and after a write that brings it to ``split_bytes`` payload
    bytes or ``split_messages`` messages. Its data reach the file at least every
    ``flush_seconds`` (s, wall clock; 0: after every write). Thread-safe with MCAP
    storage; :meth:`request_close` is safe from a signal handler. A bag folder that
    exists already is continued (same storage): its listed files stay listed, new files
    are numbered after every file found. ``open_stream`` opens an MCAP file for writing
    (a seam for fault injection).
    """

    def __init__(
        self,
        bag_dir: str | Path,
        *,
        storage: Storage = Storage.MCAP,
        split_seconds: float = 10.0,
        split_bytes: int = 64 * 2**20,
        split_messages: int | None = None,
        flush_seconds: float = 1.0,
        typestore: Typestore | None = None,
        open_stream: Callable[[Path], BinaryIO] = _default_open,
    ) -> None:
        if storage not in STORAGE_SUFFIXES:
            raise RecorderError(f"unknown storage {storage!r}; expected one of {', '.join(STORAGE_SUFFIXES)}")
        if split_seconds <= 0 or split_bytes <= 0 or (split_messages is not None and split_messages <= 0):
            raise RecorderError("split limits must be positive")
        if flush_seconds < 0:
            raise RecorderError("flush_seconds must be >= 0")
        self.bag_dir = Path(bag_dir)
        self.storage = Storage(storage)
        self.split_ns = int(split_seconds * 1e9)
        self.split_bytes = split_bytes
        self.split_messages = split_messages
        self.flush_seconds = flush_seconds
        self.typestore = typestore or jazzy_typestore()
        self.stopped_reason: str | None = None
        self._open_stream = open_stream
        self._topics: dict[str, tuple[TopicInfo, str, str]] = {}
        self._file: _OpenFile | None = None
        self._last_flush = time.monotonic()
        self._closed = False
        self._lock = threading.Lock()
        self._close_requested = False
        self.after_requested_close: Callable[[], None] | None = None
        """Called once a close that :meth:`request_close` asked for has happened (outside the lock)."""
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        existing = read_metadata(self.bag_dir)
        if existing is not None and existing.get("storage_identifier") != storage:
            raise RecorderError(f"{self.bag_dir} is a {existing.get('storage_identifier')} bag, not {storage}")
        self.files: list[FileSummary] = [file_summary(path) for path in listed_files(self.bag_dir)]
        indices = [split_file_index(self.bag_dir, p) or 0 for p in storage_files(self.bag_dir)]
        indices += [_partial_index(self.bag_dir, p) or 0 for p in unfinished_files(self.bag_dir)]
        self._next_index = 1 + max(indices, default=-1)

    @property
    def closed(self) -> bool:
        return self._closed

    def add_topic(self, topic: str, msgtype: str, offered_qos_profiles: Sequence[Qos] = (),
                  type_hash: str | None = None) -> None:
        """Declare ``topic`` of ROS type ``msgtype`` (e.g. ``sensor_msgs/msg/JointState``).

        ``type_hash`` is the type's RIHS01 hash; default: rosbags' hash of the typestore's
        definition (equal to rosidl's for types whose nested names rosbags writes as rosidl does).
        """
        if msgtype not in self.typestore.types:
            raise RecorderError(f"message type {msgtype} is not in the typestore; register its .msg first")
        with self._lock:
            self._check_open()
            if topic in self._topics and self._topics[topic][0].msgtype != msgtype:
                raise RecorderError(f"topic {topic} was added as {self._topics[topic][0].msgtype}, not {msgtype}")
            info = TopicInfo(topic, msgtype, type_hash or self.typestore.hash_rihs01(msgtype),
                             tuple(offered_qos_profiles))
            self._topics[topic] = (info, *message_definition(self.typestore, msgtype))
            if self._file is not None and topic not in self._file.channels:
                self._guarded(self._add_channel, self._file, topic)
        self._serve_close_request()

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Record one serialized (CDR) message as it came off the wire, stored byte for byte."""
        with self._lock:
            self._check_open()
            if topic not in self._topics:
                raise RecorderError(f"topic {topic} was not added")
            self._guarded(self._write_locked, topic, int(timestamp_ns), bytes(data))
        self._serve_close_request()

    def _write_locked(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        current = self._file
        if (current is not None and current.first_timestamp_ns is not None
                and timestamp_ns - current.first_timestamp_ns >= self.split_ns):
            self._finish_file()
        current = self._file or self._open_file()
        current.writer.write(current.channels[topic], timestamp_ns, data)
        current.messages += 1
        current.bytes += len(data)
        if current.first_timestamp_ns is None:
            current.first_timestamp_ns = timestamp_ns
        if current.bytes >= self.split_bytes or (
            self.split_messages is not None and current.messages >= self.split_messages
        ):
            self._finish_file()
        else:
            self._flush_if_due()

    def flush_if_due(self) -> None:
        """Push the open file's data to disk if ``flush_seconds`` have passed.

        Writes flush as they go; call this from a timer too, so the tail of a burst
        reaches the file even when no further message arrives.
        """
        with self._lock:
            if not self._closed:
                self._check_open()
                self._guarded(self._flush_if_due)
        self._serve_close_request()

    def _flush_if_due(self) -> None:
        if self._file is not None and time.monotonic() - self._last_flush >= self.flush_seconds:
            self._file.writer.flush()
            self._last_flush = time.monotonic()

    def close(self) -> None:
        """Finish the open file and stop (idempotent; after a stop, only marks the recorder closed)."""
        with self._lock:
            self._close_locked()
        self._serve_close_request()

    def request_close(self) -> None:
        """Close now, or, if a write is in progress, as soon as it ends. Safe in a signal handler."""
        self._close_requested = True
        self._serve_close_request()

    def _serve_close_request(self) -> None:
        """Called after every release of the lock: closes if a close was requested meanwhile."""
        if not self._close_requested or not self._lock.acquire(blocking=False):
            return
        try:
            self._close_requested = False
            self._close_locked()
        finally:
            self._lock.release()
        if self.after_requested_close is not None:
            self.after_requested_close()

    def _check_open(self) -> None:
        if self.stopped_reason is not None:
            raise RecordingStopped(self.stopped_reason)
        if self._closed:
            raise RecorderError(f"recorder of {self.bag_dir} is closed")

    def _guarded(self, action: Callable[..., Any], *args: Any) -> Any:
        """Run a storage action; on a failed write stop the recording (see the module text)."""
        try:
            return action(*args)
        except (OSError, sqlite3.Error) as exc:
            open_file, self._file = self._file, None
            if open_file is not None:
                open_file.writer.abort()
            kept = f"{len(self.files)} finished file(s) kept in {self.bag_dir}"
            unfinished = " (the open file stays in .partial/ for bag_salvage)" if open_file is not None else ""
            self.stopped_reason = f"recording stopped: {type(exc).__name__}: {exc}; {kept}{unfinished}"
            raise RecordingStopped(self.stopped_reason) from exc

    def _close_locked(self) -> None:
        if self._closed:
            return
        try:
            if self._file is not None and self.stopped_reason is None:
                self._guarded(self._finish_file)
        finally:
            self._closed = True
        partial = self.bag_dir / PARTIAL_DIR
        if partial.is_dir() and not any(partial.iterdir()):
            partial.rmdir()  # a bag that ros2 bag tools see as rosbag2 writes it

    def _open_file(self) -> _OpenFile:
        index = self._next_index
        self._next_index += 1
        opened = _OpenFile(index, open_file_writer(partial_folder_of(self.bag_dir, index), self.storage,
                                                   self._open_stream))
        self._file = opened
        for topic in self._topics:
            self._add_channel(opened, topic)
        self._last_flush = time.monotonic()
        return opened

    def _add_channel(self, target: _OpenFile, topic: str) -> None:
        info, definition, encoding = self._topics[topic]
        target.channels[topic] = target.writer.add_topic(info, definition, encoding)

    def _finish_file(self) -> Path:
        finishing = self._file
        assert finishing is not None
        finishing.writer.close()
        self._file = None
        final = self.bag_dir / split_file_name(self.bag_dir, finishing.index, self.storage)
        publish_file(finishing.writer.path, final)
        self.files.append(file_summary(final))
        write_metadata(self.bag_dir, self.storage, self.files)
        return final
