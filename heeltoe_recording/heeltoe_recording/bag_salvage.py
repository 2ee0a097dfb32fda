"""Recover what a killed (or disk-full) recorder left of a bag, and list it in the bag's metadata.

A ``SplitBagRecorder`` that stops unexpectedly leaves at most one unfinished storage file,
``<bag>/.partial/<bag>_N/<bag>_N.mcap`` (no summary or footer; possibly a chunk cut off
in the middle) or ``...db3`` (the last transaction never committed), and, if it died
between moving a finished file into the bag and rewriting ``metadata.yaml``, a finished
file that the metadata does not list yet. Salvage

1. reads the unfinished file as far as it is intact (MCAP: record by record with
   ``mcap``'s stream reader, and inside a cut-off chunk every complete message before
   the cut; sqlite3: the committed rows, read on a copy so the original and its journal
   stay untouched), writes those messages, in file order, into a new finished file
   ``<bag>/<bag>_N.<suffix>`` (published atomically, with the same topics, QoS and type
   hashes), and then keeps the unfinished original, byte for byte, under
   ``<bag>/.salvaged/`` if it was read to its end (all that is left unread is one cut-off
   record) or under ``<bag>/.unrecovered/`` if reading stopped earlier (a damaged record).
   Only a file holding no message at all is removed;
2. rewrites ``metadata.yaml`` atomically from every finished file in the bag (each read
   back from the file itself), which lists the salvaged and the unlisted files.

Run it only while no recorder writes to the bag. A failure (e.g. the disk is still full)
changes nothing: the unfinished file stays where it was.

CLI: ``bag_salvage BAG``; exit 0 with one line per recovered file, 1 with a one-line reason.
"""

from __future__ import annotations

import argparse
import io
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
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore

from heeltoe_recording.bag_metadata import (
    STORAGE_SUFFIXES,
    BagMetadataError,
    Storage,
    TopicInfo,
    file_summary,
    listed_files,
    read_metadata,
    storage_files,
    write_metadata,
)
from heeltoe_recording.bag_recorder import (
    PARTIAL_DIR,
    open_file_writer,
    publish_file,
    split_file_name,
    types_from_definition,
    unfinished_files,
)

SALVAGED_DIR = ".salvaged"
"""Folder of a bag keeping each unfinished original that salvage read to its end."""

UNRECOVERED_DIR = ".unrecovered"
"""Folder of a bag keeping each unfinished original that salvage could not read to its end."""


class SalvageError(RuntimeError):
    """The path is not a bag, or the recovered file cannot be written."""


@dataclass(frozen=True)
class _Topic:
    info: TopicInfo
    definition: str
    encoding: str


@dataclass
class _Recovered:
    storage: Storage
    topics: dict[int, _Topic] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)  # (topic key, ns, data)
    stopped_by: str = ""
    read_whole: bool = False  # every byte was read, or all that is left is one cut-off last record


@dataclass(frozen=True)
class SalvageReport:
    """What salvage did with one unfinished file: messages recovered per topic, where they and the original went."""

    source: Path
    destination: Path | None
    messages_per_topic: dict[str, int]
    stopped_by: str
    kept_at: Path | None = None
    read_whole: bool = True

    @property
    def messages(self) -> int:
        return sum(self.messages_per_topic.values())

    def line(self) -> str:
        where = f"into {self.destination}" if self.destination else "(no message to recover)"
        if self.kept_at is None:
            kept = "; the empty original was removed"
        elif self.read_whole:
            kept = f"; the original is kept at {self.kept_at}"
        else:
            kept = f"; the rest was not readable, the original is kept at {self.kept_at}"
        return f"{self.source}: salvaged {self.messages} messages {where}; {self.stopped_by}{kept}"


def _storage_file(folder: Path) -> tuple[Storage, Path] | None:
    """The unfinished file in ``folder``, None if the recorder died before creating it."""
    for storage, suffix in STORAGE_SUFFIXES.items():
        candidate = folder / f"{folder.name}{suffix}"
        if candidate.exists():
            return storage, candidate
    return None


_MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_PREFIX = 9  # MCAP record: 1-byte opcode, 8-byte little-endian length, then the body
_CHUNK_OPCODE = 0x06
_MCAP_ERRORS = (McapError, struct.error, KeyError, ValueError, EOFError)


def _cut_off_record(stream: BinaryIO, start: int, size: int) -> bool:
    """Whether the bytes from ``start`` to ``size`` are one record cut short (or nothing)."""
    remaining = size - start
    if remaining < _RECORD_PREFIX:
        return True
    stream.seek(start + 1)
    (length,) = struct.unpack("<Q", stream.read(8))
    return length > remaining - _RECORD_PREFIX


def _records_of_cut_chunk(stream: BinaryIO, start: int) -> list:
    """The complete records inside an uncompressed chunk that the file cuts off (none if compressed).

    Chunk body: start time, end time, uncompressed size (u64 each), CRC (u32), compression
    (u32-length string), records length (u64), records.
    """
    stream.seek(start)
    if stream.read(1) != bytes([_CHUNK_OPCODE]):
        return []
    stream.seek(start + _RECORD_PREFIX + 28)
    head = stream.read(4)
    if len(head) < 4 or struct.unpack("<I", head)[0] != 0:
        return []
    length = stream.read(8)
    if len(length) < 8:
        return []
    records: list = []
    try:
        for record in StreamReader(io.BytesIO(stream.read(struct.unpack("<Q", length)[0])), skip_magic=True).records:
            records.append(record)
    except _MCAP_ERRORS:
        pass  # the cut: every record before it was taken
    return records


def _take(found: _Recovered, schemas: dict[int, Schema], records: list) -> None:
    for item in records:
        if isinstance(item, Schema):
            schemas[item.id] = item
        elif isinstance(item, Channel):
            schema = schemas[item.schema_id]
            found.topics[item.id] = _Topic(
                TopicInfo(item.topic, schema.name, item.metadata.get("topic_type_hash", ""),
                          tuple(parse_qos(item.metadata.get("offered_qos_profiles", ""))), item.message_encoding),
                schema.data.decode(), schema.encoding)
        elif isinstance(item, Message) and item.channel_id in found.topics:
            found.messages.append((item.channel_id, item.log_time, bytes(item.data)))


def _read_mcap(path: Path) -> _Recovered:
    """Every complete message, up to the first incomplete record (and inside it, if it is a chunk)."""
    found = _Recovered(Storage.MCAP)
    schemas: dict[int, Schema] = {}
    size = path.stat().st_size
    with path.open("rb") as stream:
        head = stream.read(len(_MCAP_MAGIC))
        stream.seek(0)
        read_up_to = len(head) if head == _MCAP_MAGIC else 0  # the end of the magic or the last whole record
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    if record.compression == "" and len(record.data) != record.uncompressed_size:
                        raise ValueError("chunk size field does not match its records")
                    _take(found, schemas, breakup_chunk(record))
                else:
                    _take(found, schemas, [record])
                read_up_to = stream.tell()  # the reader reads exactly a record's bytes
            found.stopped_by, found.read_whole = "file complete", True
        except _MCAP_ERRORS as exc:
            found.stopped_by = f"stopped at {type(exc).__name__}: {exc}".rstrip(": ")
            if not read_up_to:
                found.read_whole = _MCAP_MAGIC.startswith(head)  # the magic itself cut off
            elif _cut_off_record(stream, read_up_to, size):
                found.read_whole = True
                before = len(found.messages)
                _take(found, schemas, _records_of_cut_chunk(stream, read_up_to))
                if len(found.messages) > before:
                    found.stopped_by += f" ({len(found.messages) - before} messages taken from the cut-off chunk)"
    return found


def _read_sqlite(path: Path) -> _Recovered:
    """The committed rows, read from a copy (SQLite rolls a hot journal back on the copy)."""
    found = _Recovered(Storage.SQLITE3)
    with tempfile.TemporaryDirectory(prefix="heeltoe-salvage-") as scratch:
        copy = Path(scratch) / path.name
        for suffix in ("", "-journal", "-wal", "-shm"):
            source = path.with_name(path.name + suffix)
            if source.exists():
                shutil.copyfile(source, copy.with_name(copy.name + suffix))
        conn = sqlite3.connect(copy)
        try:
            tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if "messages" not in tables:  # killed before its tables were first committed: it holds nothing
                found.stopped_by, found.read_whole = "no committed table", True
                return found
            definitions = {
                row[0]: (row[1], row[2])
                for row in conn.execute(
                    "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
                )
            }
            for tid, name, msgtype, fmt, qos, digest in conn.execute(
                "SELECT id, name, type, serialization_format, offered_qos_profiles, type_description_hash FROM topics"
            ):
                encoding, msgdef = definitions[msgtype]
                found.topics[tid] = _Topic(TopicInfo(name, msgtype, digest, tuple(parse_qos(qos)), fmt),
                                           msgdef, encoding)
            for tid, timestamp, data in conn.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
                if tid in found.topics:
                    found.messages.append((tid, timestamp, bytes(data)))
            found.stopped_by, found.read_whole = "all committed rows read", True
        except (sqlite3.DatabaseError, KeyError) as exc:
            found.stopped_by = f"stopped at {type(exc).__name__}: {exc}"
        finally:
            conn.close()
    return found


def _with_hash(topic: _Topic) -> TopicInfo:
    """The topic, its type hash computed from its stored definition when the file carries none."""
    if topic.info.type_description_hash:
        return topic.info
    typestore = get_typestore(Stores.EMPTY)
    typestore.register(types_from_definition(topic.info.msgtype, topic.definition, topic.encoding))
    return TopicInfo(topic.info.name, topic.info.msgtype, typestore.hash_rihs01(topic.info.msgtype),
                     topic.info.offered_qos_profiles, topic.info.serialization_format)


def _write_file(found: _Recovered, destination: Path) -> None:
    """Write the recovered topics and messages as a finished storage file, published atomically at ``destination``."""
    with tempfile.TemporaryDirectory(prefix=".salvage-", dir=destination.parent) as scratch:
        writer = open_file_writer(Path(scratch) / destination.stem, found.storage)
        try:
            channels = {key: writer.add_topic(_with_hash(topic), topic.definition, topic.encoding)
                        for key, topic in found.topics.items()}
            for key, timestamp, data in found.messages:
                writer.write(channels[key], timestamp, data)
            writer.close()
        except BaseException:
            writer.abort()
            raise
        publish_file(writer.path, destination)


def _unused(path: Path) -> Path:
    """``path``, or ``path.1``, ``path.2``, ... : the first that does not exist."""
    candidate, number = path, 0
    while candidate.exists():
        number += 1
        candidate = path.with_name(f"{path.name}.{number}")
    return candidate


def salvage_file(folder: str | Path) -> SalvageReport:
    """Recover the unfinished file in ``folder`` (``<bag>/.partial/<bag>_N``) into ``<bag>/<bag>_N.<suffix>``.

    Does not touch ``metadata.yaml``: :func:`salvage_bag` does, after every file.
    """
    source = Path(folder)
    if not source.is_dir() or source.parent.name != PARTIAL_DIR:
        raise SalvageError(f"{source}: not an unfinished file's folder (<bag>/{PARTIAL_DIR}/<bag>_N)")
    bag_dir = source.parent.parent
    index = int(source.name.rsplit("_", 1)[-1])
    located = _storage_file(source)
    if located is None:
        found = _Recovered(Storage.MCAP, stopped_by="no storage file", read_whole=True)
    elif located[0] == Storage.MCAP:
        found = _read_mcap(located[1])
    else:
        found = _read_sqlite(located[1])
    counts: dict[str, int] = {topic.info.name: 0 for topic in found.topics.values()}
    for key, _, _ in found.messages:
        counts[found.topics[key].info.name] += 1
    written = None
    if found.messages:
        written = bag_dir / split_file_name(bag_dir, index, found.storage)
        if written.exists():
            raise SalvageError(f"{written} exists already, not overwriting")
        _write_file(found, written)
    kept_at = None
    if found.messages or not found.read_whole:
        kept_at = _unused(bag_dir / (SALVAGED_DIR if found.read_whole else UNRECOVERED_DIR) / source.name)
        kept_at.parent.mkdir(exist_ok=True)
        os.rename(source, kept_at)
    else:
        shutil.rmtree(source)
    return SalvageReport(source, written, counts, found.stopped_by, kept_at, found.read_whole)


def salvage_bag(bag_dir: str | Path) -> list[SalvageReport]:
    """Salvage every unfinished file of a bag, then rewrite its ``metadata.yaml`` from all its finished files."""
    root = Path(bag_dir)
    if not root.is_dir():
        raise SalvageError(f"{root}: no such bag folder")
    reports = [salvage_file(folder) for folder in unfinished_files(root)]
    files = storage_files(root)
    if not files:
        return reports
    storages = {path.suffix for path in files}
    if len(storages) != 1:
        raise SalvageError(f"{root}: storage files of more than one kind ({', '.join(sorted(storages))})")
    try:
        found = [file_summary(path) for path in files]
    except BagMetadataError as exc:
        raise SalvageError(str(exc)) from None
    storage = next(name for name, suffix in STORAGE_SUFFIXES.items() if suffix in storages)
    listed = read_metadata(root)
    if listed is None or listed_files(root) != files or reports:
        write_metadata(root, storage, found)
    return reports


def main(argv: list[str] | None = None) -> int:
    """``bag_salvage BAG``; exit 0 on success, 1 with a reason."""
    parser = argparse.ArgumentParser(prog="bag_salvage", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", type=Path, help="a bag folder written by recorder_node")
    args = parser.parse_args(argv)
    try:
        reports = salvage_bag(args.bag)
    except (SalvageError, BagMetadataError, OSError, sqlite3.Error) as exc:
        print(f"bag_salvage: {exc}", file=sys.stderr)
        return 1
    for report in reports:
        print(report.line())
    if not reports:
        print(f"{args.bag}: no unfinished files; metadata.yaml lists {len(listed_files(args.bag))} files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
