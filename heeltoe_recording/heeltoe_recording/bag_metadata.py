"""rosbag2 bag metadata: what one storage file holds, and the ``metadata.yaml`` listing a bag's files.

A rosbag2 bag is a folder ``<bag>/`` with storage files ``<bag>_0.mcap``, ``<bag>_1.mcap``,
... (``.db3`` for sqlite3), as ``ros2 bag record --max-bag-duration/--max-bag-size``
splits them, and one ``metadata.yaml`` (version :data:`METADATA_VERSION`, Jazzy's) whose
``rosbag2_bagfile_information`` lists them: ``relative_file_paths``, ``files`` (per file
``path``, ``starting_time``, ``duration``, ``message_count``), the totals,
``topics_with_message_count`` (each ``topic_metadata`` with ``name``, ``type``,
``serialization_format``, ``offered_qos_profiles``, ``type_description_hash``) and
``ros_distro``. :func:`file_summary` reads what a finished file holds back from the
file itself (the MCAP summary; the sqlite3 tables), so the metadata of a bag can always
be rebuilt from its files, which is what ``ros2 bag reindex`` does.

``python -m heeltoe_recording.bag_metadata BAG`` prints a bag's metadata laid out as
rosbag2's ``ros2 bag info`` lays it out (``rosbag2_py`` ``format_bag_meta_data``), for
machines without the ros2 command line tools.
"""

from __future__ import annotations

import argparse
import re
import sqlite3
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from heeltoe_ros.atomic_file import write_atomically
from heeltoe_ros.choices import Choice

METADATA_VERSION: Final = 9
"""rosbag2 metadata version written: 9 is what Jazzy's rosbag2 writes (QoS as a YAML list)."""

ROS_DISTRO = "jazzy"

class Storage(Choice):
    """A rosbag2 storage (the recorder's ``storage`` parameter, metadata.yaml's ``storage_identifier``)."""

    MCAP = "mcap"
    """Jazzy's default."""
    SQLITE3 = "sqlite3"


STORAGE_SUFFIXES: dict[Storage, str] = {Storage.MCAP: ".mcap", Storage.SQLITE3: ".db3"}
"""Storage -> storage file suffix."""

METADATA_FILE = "metadata.yaml"


class BagMetadataError(RuntimeError):
    """A storage file or a bag's metadata cannot be read."""


def qos_yaml(profiles: Sequence[Qos]) -> str:
    """The offered QoS profiles as the YAML text rosbag2 stores with a topic (MCAP channel, sqlite3 row)."""
    return yaml.safe_dump(dump_qos_v9(list(profiles)), default_flow_style=False, sort_keys=False).strip() \
        if profiles else ""


@dataclass(frozen=True)
class TopicInfo:
    """A recorded topic as rosbag2 describes it; ``offered_qos_profiles`` as rosbags QoS objects."""

    name: str
    msgtype: str
    type_description_hash: str
    offered_qos_profiles: tuple[Qos, ...] = ()
    serialization_format: str = "cdr"

    def metadata_entry(self) -> dict:
        return {"name": self.name, "type": self.msgtype, "serialization_format": self.serialization_format,
                "offered_qos_profiles": dump_qos_v9(list(self.offered_qos_profiles)),
                "type_description_hash": self.type_description_hash}


@dataclass(frozen=True)
class FileSummary:
    """What one finished storage file holds: times in ns since the epoch, counts per topic."""

    path: Path
    starting_time_ns: int
    duration_ns: int
    topics: tuple[TopicInfo, ...]
    message_counts: dict[str, int] = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        return sum(self.message_counts.values())


def storage_of(path: Path) -> Storage:
    """The storage identifier of a storage file, from its suffix."""
    for storage, suffix in STORAGE_SUFFIXES.items():
        if path.name.endswith(suffix):
            return storage
    raise BagMetadataError(f"{path}: not a storage file ({', '.join(STORAGE_SUFFIXES.values())})")


def _mcap_summary(path: Path) -> FileSummary:
    try:
        with path.open("rb") as stream:
            summary = make_reader(stream).get_summary()
    except (McapError, OSError, EOFError, ValueError) as exc:
        raise BagMetadataError(f"{path}: not a finished MCAP file ({exc})") from None
    if summary is None or summary.statistics is None:
        raise BagMetadataError(f"{path}: MCAP file without a summary")
    stats = summary.statistics
    topics, counts = [], {}
    for channel_id, channel in sorted(summary.channels.items()):
        schema = summary.schemas[channel.schema_id]
        topics.append(TopicInfo(
            channel.topic, schema.name, channel.metadata.get("topic_type_hash", ""),
            tuple(parse_qos(channel.metadata.get("offered_qos_profiles", ""))), channel.message_encoding))
        counts[channel.topic] = stats.channel_message_counts.get(channel_id, 0)
    start = stats.message_start_time if stats.message_count else 0
    return FileSummary(path, start, stats.message_end_time - start if stats.message_count else 0,
                       tuple(topics), counts)


def _sqlite3_summary(path: Path) -> FileSummary:
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            rows = conn.execute("SELECT id, name, type, serialization_format, offered_qos_profiles, "
                                "type_description_hash FROM topics ORDER BY id").fetchall()
            stats = {tid: (n, lo, hi) for tid, n, lo, hi in conn.execute(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id")}
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise BagMetadataError(f"{path}: not a readable rosbag2 sqlite3 file ({exc})") from None
    topics = tuple(TopicInfo(name, msgtype, digest, tuple(parse_qos(qos)), fmt)
                   for _, name, msgtype, fmt, qos, digest in rows)
    counts = {name: stats.get(tid, (0,))[0] for tid, name, *_ in rows}
    times = [t for n, lo, hi in stats.values() for t in (lo, hi)]
    start = min(times, default=0)
    return FileSummary(path, start, max(times, default=0) - start, topics, counts)


def file_summary(path: str | Path) -> FileSummary:
    """What a finished storage file holds, read from the file; BagMetadataError if it is not finished."""
    path = Path(path)
    return _mcap_summary(path) if storage_of(path) == Storage.MCAP else _sqlite3_summary(path)


def bag_metadata(storage: Storage, files: Sequence[FileSummary], custom_data: dict[str, str] | None = None) -> dict:
    """The ``metadata.yaml`` content of a bag made of ``files`` (in order), as rosbag2 writes it."""
    topics: dict[str, TopicInfo] = {}
    counts: dict[str, int] = {}
    for summary in files:
        for topic in summary.topics:
            topics.setdefault(topic.name, topic)
            counts[topic.name] = counts.get(topic.name, 0) + summary.message_counts.get(topic.name, 0)
    filled = [f for f in files if f.message_count]
    start = min((f.starting_time_ns for f in filled), default=0)
    end = max((f.starting_time_ns + f.duration_ns for f in filled), default=0)
    return {"rosbag2_bagfile_information": {
        "version": METADATA_VERSION,
        "storage_identifier": str(storage),  # a plain str: yaml.safe_dump writes no str subclass
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.message_count for f in files),
        "topics_with_message_count": [{"topic_metadata": topic.metadata_entry(), "message_count": counts[name]}
                                      for name, topic in topics.items()],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path.name for f in files],
        "files": [{"path": f.path.name, "starting_time": {"nanoseconds_since_epoch": f.starting_time_ns},
                   "duration": {"nanoseconds": f.duration_ns}, "message_count": f.message_count}
                  for f in files],
        "custom_data": custom_data or {},
        "ros_distro": ROS_DISTRO,
    }}


def write_metadata(bag_dir: Path, storage: Storage, files: Sequence[FileSummary],
                   custom_data: dict[str, str] | None = None) -> None:
    """Replace ``<bag_dir>/metadata.yaml`` atomically (heeltoe_ros.atomic_file's guarantee: temporary
    file, fsync, rename, fsync of the folder).

    On an error (a full disk) the previous metadata stays as it was and the temporary file is removed.
    """
    text = yaml.safe_dump(bag_metadata(storage, files, custom_data), default_flow_style=False, sort_keys=False)
    write_atomically(bag_dir / METADATA_FILE, text)


def read_metadata(bag_dir: Path) -> dict | None:
    """The ``rosbag2_bagfile_information`` of a bag, None if it has no ``metadata.yaml``."""
    path = Path(bag_dir) / METADATA_FILE
    if not path.exists():
        return None
    try:
        info = yaml.safe_load(path.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagMetadataError(f"{path}: not rosbag2 metadata ({exc})") from None
    return info


def listed_files(bag_dir: str | Path) -> list[Path]:
    """The storage files ``metadata.yaml`` lists, in order (none if there is no metadata)."""
    info = read_metadata(Path(bag_dir))
    return [Path(bag_dir) / name for name in (info or {}).get("relative_file_paths", [])]


def split_file_index(bag_dir: Path, path: Path) -> int | None:
    """N of a storage file named ``<bag>_N.<suffix>`` of bag ``bag_dir``, None for any other name."""
    suffixes = "|".join(re.escape(s) for s in STORAGE_SUFFIXES.values())
    match = re.fullmatch(rf"{re.escape(bag_dir.name)}_(\d+)(?:{suffixes})", path.name)
    return int(match.group(1)) if match else None


def storage_files(bag_dir: str | Path) -> list[Path]:
    """Every ``<bag>_N`` storage file in the bag folder (listed or not), by N."""
    root = Path(bag_dir)
    found = [p for p in root.iterdir() if p.is_file() and split_file_index(root, p) is not None] \
        if root.is_dir() else []
    return sorted(found, key=lambda p: split_file_index(root, p) or 0)


def _info_time(ns: int) -> str:
    """A time as ros2 bag info prints it: local date and time, then seconds since the epoch (ms as an integer)."""
    seconds, milliseconds = divmod(ns // 1_000_000, 1000)
    local = time.localtime(seconds)
    return f"{time.strftime('%b %e %Y %H:%M:%S', local)}.{milliseconds} ({seconds}.{milliseconds})"


def _info_size(size: float) -> str:
    units = ["B", "KiB", "MiB", "GiB", "TiB"]
    index = 0
    while size >= 1024 and index < len(units) - 1:
        size /= 1024
        index += 1
    return f"{size:.0f} {units[index]}" if index == 0 else f"{size:.1f} {units[index]}"


def bag_info_text(bag_dir: str | Path) -> str:
    """The bag's ``metadata.yaml`` laid out as ``ros2 bag info`` prints it (bag size: its listed files)."""
    root = Path(bag_dir)
    info = read_metadata(root)
    if info is None:
        raise BagMetadataError(f"{root}: no {METADATA_FILE} (an unfinished recording: run bag_salvage)")
    indent = "\n" + " " * 19
    start = info["starting_time"]["nanoseconds_since_epoch"]
    duration = info["duration"]["nanoseconds"]
    seconds, milliseconds = divmod(duration // 1_000_000, 1000)
    size = sum((root / name).stat().st_size for name in info["relative_file_paths"] if (root / name).exists())
    topics = [f"Topic: {t['topic_metadata']['name']} | Type: {t['topic_metadata']['type']} | "
              f"Count: {t['message_count']} | Serialization Format: {t['topic_metadata']['serialization_format']}"
              for t in info["topics_with_message_count"]]
    return "\n".join([
        "",
        f"Files:             {indent.join(info['relative_file_paths'])}",
        f"Bag size:          {_info_size(size)}",
        f"Storage id:        {info['storage_identifier']}",
        f"ROS Distro:        {info.get('ros_distro') or 'unknown'}",
        f"Duration:          {seconds}.{milliseconds}s",
        f"Start:             {_info_time(start)}",
        f"End:               {_info_time(start + duration)}",
        f"Messages:          {info['message_count']}",
        f"Topic information: {indent.join(topics)}",
        "",
    ])


def main(argv: list[str] | None = None) -> int:
    """``python -m heeltoe_recording.bag_metadata BAG``: exit 0 with the info, 1 with a one-line reason."""
    parser = argparse.ArgumentParser(prog="bag_metadata", description="print a bag's metadata as ros2 bag info does")
    parser.add_argument("bag", type=Path)
    try:
        print(bag_info_text(parser.parse_args(argv).bag), end="")
    except (BagMetadataError, OSError, KeyError) as exc:
        print(f"bag_metadata: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
