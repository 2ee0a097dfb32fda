"""Read a recorded bag (see ``bag_recorder``) back as one time-ordered stream, with rosbags."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader
from rosbags.typesys.store import Typestore

from heeltoe_recording.bag_recorder import jazzy_typestore, types_from_definition


@dataclass(frozen=True)
class RecordedMessage:
    """One message of a recording: receive time (ns), topic, ROS type and CDR bytes as stored."""

    timestamp_ns: int
    topic: str
    msgtype: str
    data: bytes


def read_recording(bag_dir: str | Path, topics: Iterable[str] | None = None) -> Iterator[RecordedMessage]:
    """Every message of the files ``metadata.yaml`` lists, by timestamp.

    An unfinished file (``.partial/``) is not listed: salvage it first.
    """
    wanted = None if topics is None else frozenset(topics)
    with Reader(bag_dir) as reader:
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for connection, timestamp, data in reader.messages(connections=connections):
            yield RecordedMessage(int(timestamp), connection.topic, connection.msgtype, bytes(data))


def recording_typestore(bag_dir: str | Path, base: Typestore | None = None) -> Typestore:
    """``base`` (default: Jazzy's) plus every message type defined in the bag."""
    typestore = base or jazzy_typestore()
    with Reader(bag_dir) as reader:
        for connection in reader.connections:
            if connection.msgtype in typestore.types:
                continue
            encoding = "ros2idl" if connection.msgdef.format == MessageDefinitionFormat.IDL else "ros2msg"
            typestore.register(types_from_definition(connection.msgtype, connection.msgdef.data, encoding))
    return typestore
