"""Recover the complete messages of an unfinished recording segment into a closed bag.

An unfinished segment (``<recording>/.partial/segment_N``) is what a killed
``SegmentedBagRecorder`` leaves: an MCAP file without summary and footer, or an
sqlite3 file whose last transaction never committed. Salvage reads it as far as it
is intact (MCAP: record by record with ``mcap``'s stream reader until the
truncation; sqlite3: the committed rows, on a copy so the original and its journal
stay untouched), writes those messages, in file order, into a new bag, publishes it
atomically as ``<recording>/segment_N`` and then removes the unfinished one, but only
when nothing in it was left unread: a cut-off last record is all a killed recorder
leaves behind, whereas a segment whose reading stopped earlier (a damaged record, an
unreadable database) is moved, untouched, to ``<recording>/.unrecovered/segment_N``.

CLI: ``bag_salvage PATH [--output DIR] [--keep-partial]`` where PATH is a recording
folder (every unfinished segment is salvaged) or one unfinished segment.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sqlite3
import struct
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore

from heeltoe_optimizer.bag_recorder import (
    METADATA_VERSION,
    PARTIAL_DIR,
    STORAGES,
    STORAGE_SUFFIXES,
    publish_bag_dir,
    segment_index,
    types_from_definition,
    unfinished_segments,
)


UNRECOVERED_DIR = ".unrecovered"
"""Folder of a recording for unfinished segments salvage could not read to their end."""


class SalvageError(RuntimeError):
    """The path is not an unfinished segment, or its bag cannot be written."""


@dataclass(frozen=True)
class _Topic:
    name: str
    msgtype: str
    msgdef: str
    encoding: str
    qos_yaml: str
    serialization_format: str


@dataclass
class _Recovered:
    storage: str
    topics: dict[int, _Topic] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)  # (topic key, ns, data)
    stopped_by: str = ""
    read_whole: bool = False  # every byte was read, or all that is left is one cut-off last record


@dataclass(frozen=True)
class SalvageReport:
    """What salvage did: messages recovered per topic, where they went, why reading stopped."""

    source: Path
    destination: Path | None
    messages_per_topic: dict[str, int]
    stopped_by: str
    kept_at: Path | None = None  # where the unfinished segment was kept, if it held more than was read

    @property
    def messages(self) -> int:
        return sum(self.messages_per_topic.values())

    def line(self) -> str:
        where = f"into {self.destination}" if self.destination else "(nothing to keep)"
        kept = f"; the rest was not readable, the segment is kept at {self.kept_at}" if self.kept_at else ""
        return f"{self.source}: salvaged {self.messages} messages {where}; {self.stopped_by}{kept}"


def _storage_file(segment: Path) -> tuple[str, Path] | None:
    """The segment's storage file, None if the recorder died before creating it."""
    for storage, suffix in STORAGE_SUFFIXES.items():
        candidate = segment / f"{segment.name}{suffix}"
        if candidate.exists():
            return storage, candidate
    return None


_MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_PREFIX = 9  # MCAP record: 1-byte opcode, 8-byte little-endian length, then the body


def _cut_off_record(stream: BinaryIO, start: int, size: int) -> bool:
    """Whether the bytes from ``start`` to ``size`` are one record cut short (or nothing)."""
    remaining = size - start
    if remaining < _RECORD_PREFIX:
        return True
    stream.seek(start + 1)
    (length,) = struct.unpack("<Q", stream.read(8))
    return length > remaining - _RECORD_PREFIX


def _read_mcap(path: Path) -> _Recovered:
    """Every record before the first incomplete one (a chunk is taken whole or not at all)."""
    found = _Recovered("mcap")
    schemas: dict[int, Schema] = {}
    size = path.stat().st_size
    with path.open("rb") as stream:
        head = stream.read(len(_MCAP_MAGIC))
        stream.seek(0)
        read_up_to = len(head) if head == _MCAP_MAGIC else 0  # the end of the magic or the last whole record
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                inner = [record]
                if isinstance(record, Chunk):
                    if record.compression == "" and len(record.data) != record.uncompressed_size:
                        found.stopped_by = "truncated chunk"
                        break
                    inner = breakup_chunk(record)
                for item in inner:
                    if isinstance(item, Schema):
                        schemas[item.id] = item
                    elif isinstance(item, Channel):
                        schema = schemas[item.schema_id]
                        found.topics[item.id] = _Topic(
                            item.topic, schema.name, schema.data.decode(), schema.encoding,
                            item.metadata.get("offered_qos_profiles", ""), item.message_encoding,
                        )
                    elif isinstance(item, Message) and item.channel_id in found.topics:
                        found.messages.append((item.channel_id, item.log_time, bytes(item.data)))
                read_up_to = stream.tell()  # the reader reads exactly a record's bytes
            else:
                found.stopped_by, found.read_whole = "file complete", True
        except (McapError, struct.error, KeyError, ValueError, EOFError) as exc:
            found.stopped_by = f"stopped at {type(exc).__name__}: {exc}".rstrip(": ")
            found.read_whole = (_cut_off_record(stream, read_up_to, size) if read_up_to
                                else _MCAP_MAGIC.startswith(head))  # else: the magic itself cut off
    return found


def _read_sqlite(path: Path) -> _Recovered:
    """The committed rows, read from a copy (SQLite rolls a hot journal back on the copy)."""
    found = _Recovered("sqlite3")
    with tempfile.TemporaryDirectory(prefix="heeltoe-salvage-") as scratch:
        copy = Path(scratch) / path.name
        for suffix in ("", "-journal", "-wal", "-shm"):
            source = path.with_name(path.name + suffix)
            if source.exists():
                shutil.copyfile(source, copy.with_name(copy.name + suffix))
        conn = sqlite3.connect(copy)
        try:
            definitions = {
                row[0]: (row[1], row[2])
                for row in conn.execute(
                    "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
                )
            }
            for tid, name, msgtype, fmt, qos in conn.execute(
                "SELECT id, name, type, serialization_format, offered_qos_profiles FROM topics"
            ):
                encoding, msgdef = definitions[msgtype]
                found.topics[tid] = _Topic(name, msgtype, msgdef, encoding, qos, fmt)
            for tid, timestamp, data in conn.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
                if tid in found.topics:
                    found.messages.append((tid, timestamp, bytes(data)))
            found.stopped_by, found.read_whole = "all committed rows read", True
        except (sqlite3.DatabaseError, KeyError) as exc:
            found.stopped_by = f"stopped at {type(exc).__name__}: {exc}"
        finally:
            conn.close()
    return found


def _write_bag(found: _Recovered, destination: Path) -> None:
    """Write the recovered topics and messages as a closed bag, published atomically at ``destination``."""
    typestore = get_typestore(Stores.EMPTY)
    for topic in found.topics.values():
        if topic.msgtype not in typestore.types:
            typestore.register(types_from_definition(topic.msgtype, topic.msgdef, topic.encoding))
    with tempfile.TemporaryDirectory(prefix=".salvage-", dir=destination.parent) as scratch:
        staging = Path(scratch) / destination.name
        writer = Writer(staging, version=METADATA_VERSION, storage_plugin=STORAGES[found.storage])
        writer.open()
        connections = {
            key: writer.add_connection(
                topic.name, topic.msgtype, msgdef=topic.msgdef, rihs01=typestore.hash_rihs01(topic.msgtype),
                serialization_format=topic.serialization_format,
                offered_qos_profiles=parse_qos(topic.qos_yaml) if topic.qos_yaml else (),
            )
            for key, topic in found.topics.items()
        }
        for key, timestamp, data in found.messages:
            writer.write(connections[key], timestamp, data)
        writer.close()
        publish_bag_dir(staging, destination)


def _is_complete_bag(segment: Path) -> bool:
    try:
        with Reader(segment):
            return True
    except (ReaderError, OSError):
        return False


def _unused(path: Path) -> Path:
    """``path``, or ``path.1``, ``path.2``, ... : the first that does not exist (a recorder
    restarted in the recording may reuse a segment number whose segment was kept)."""
    candidate, number = path, 0
    while candidate.exists():
        number += 1
        candidate = path.with_name(f"{path.name}.{number}")
    return candidate


def salvage_segment(
    segment: str | Path, destination: str | Path | None = None, *, keep_partial: bool = False
) -> SalvageReport:
    """Recover ``segment`` (an unfinished segment folder) into ``destination``.

    ``destination`` defaults to ``<recording>/<segment name>`` for a segment in
    ``<recording>/.partial/``. The unfinished folder is removed once the new bag is
    durable, unless ``keep_partial``, or kept (see the module text) if reading it
    stopped before its end. Nothing is written if nothing was recovered.
    """
    source = Path(segment)
    if not source.is_dir() or segment_index(source) is None:
        raise SalvageError(f"{source}: not a recording segment folder")
    if destination is None:
        if source.parent.name != PARTIAL_DIR:
            raise SalvageError(f"{source}: not inside a {PARTIAL_DIR}/ folder; give --output")
        destination = source.parent.parent / source.name
    target = Path(destination)
    if target.exists():
        raise SalvageError(f"{target} exists already, not overwriting")
    if (source / "metadata.yaml").exists() and _is_complete_bag(source):
        # Closed but not yet moved into place when the recorder stopped.
        with Reader(source) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
        publish_bag_dir(source, target)
        return SalvageReport(source, target, counts, "segment was complete")
    located = _storage_file(source)
    if located is None:
        found = _Recovered("mcap", stopped_by="no storage file", read_whole=True)
    elif located[0] == "mcap":
        found = _read_mcap(located[1])
    else:
        found = _read_sqlite(located[1])
    counts: dict[str, int] = {topic.name: 0 for topic in found.topics.values()}
    for key, _, _ in found.messages:
        counts[found.topics[key].name] += 1
    written = None
    if found.messages:
        target.parent.mkdir(parents=True, exist_ok=True)
        _write_bag(found, target)
        written = target
    kept_at = None
    if not found.read_whole and source.parent.name == PARTIAL_DIR:
        kept_at = _unused(source.parent.parent / UNRECOVERED_DIR / source.name)
        kept_at.parent.mkdir(exist_ok=True)
        os.rename(source, kept_at)
    elif not found.read_whole:
        kept_at = source  # given by path, outside a recording: left where it is
    elif not keep_partial:
        shutil.rmtree(source)
    return SalvageReport(source, written, counts, found.stopped_by, kept_at)


def salvage_recording(recording_dir: str | Path, *, keep_partial: bool = False) -> list[SalvageReport]:
    """Salvage every unfinished segment of a recording into its place in the recording.

    Run it only while no recorder writes to ``recording_dir``.
    """
    return [salvage_segment(segment, keep_partial=keep_partial) for segment in unfinished_segments(recording_dir)]


def main(argv: list[str] | None = None) -> int:
    """``bag_salvage PATH [--output DIR] [--keep-partial]``; exit 0 on success, 1 with a reason."""
    parser = argparse.ArgumentParser(prog="bag_salvage", description=__doc__.split("\n\n")[0])
    parser.add_argument("path", type=Path, help="a recording folder, or one unfinished segment folder")
    parser.add_argument("--output", type=Path, help="bag folder to write (one segment only)")
    parser.add_argument("--keep-partial", action="store_true", help="keep the unfinished folder")
    args = parser.parse_args(argv)
    try:
        if segment_index(args.path) is not None:
            reports = [salvage_segment(args.path, args.output, keep_partial=args.keep_partial)]
        elif args.output is not None:
            raise SalvageError("--output needs a single segment folder as PATH")
        elif not args.path.is_dir():
            raise SalvageError(f"{args.path}: no such folder")
        else:
            reports = salvage_recording(args.path, keep_partial=args.keep_partial)
    except (SalvageError, OSError) as exc:
        print(f"bag_salvage: {exc}", file=sys.stderr)
        return 1
    for report in reports:
        print(report.line())
    if not reports:
        print(f"{args.path}: no unfinished segments")
    return 0


if __name__ == "__main__":
    sys.exit(main())
