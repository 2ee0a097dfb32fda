"""A default subscriber in a process of its own, as a user's ``ros2 topic echo`` is.

Tests that claim "a default subscriber receives every sample" must not subscribe from the
pytest process: a loaded xdist worker (a large heap whose full garbage collections take
seconds, other workers' compiles and GA runs on the same cores) can stop taking messages
for longer than a depth-10 queue lasts, and then the test measures its own process, not
the publisher.  The child here does nothing but take messages: rclpy's default
subscription QoS (reliable, volatile, keep last 10), one callback per message, each
message's serialized bytes appended to a file per topic (length-prefixed, flushed), which
the test reads back and deserializes.  A topic counts as matched once the child's own
subscription reports a matched publisher (its ``matched`` event, written as a marker file):
the child being in the test's graph view says nothing of whether the publisher's process
has discovered it, and a volatile subscriber misses what is published before that.

Child: ``python -m heeltoe_testing.default_subscriber DIRECTORY TOPIC=package.msg:Type ...``
"""

from __future__ import annotations

import importlib
import os
import signal
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

from rclpy.qos import QoSProfile

from heeltoe_ros.ros_environment import isolated_environment

DEFAULT_QOS = QoSProfile(depth=10)
"""rclpy's default subscription (reliable, volatile, keep last 10), as a plain ``ros2 topic echo``
of a reliable topic subscribes."""

_LENGTH = struct.Struct("<I")
"""Each record of a topic's file: the message's byte count, then its serialized bytes."""

REPOSITORY = Path(__file__).resolve().parents[1]


def _message_type(spec: str) -> Any:
    """``package.msg:Type`` -> the message class."""
    module, name = spec.split(":")
    return getattr(importlib.import_module(module), name)


def _spec(message_type: Any) -> str:
    return f"{message_type.__module__.rsplit('.', 1)[0]}:{message_type.__name__}"


def _file_name(topic: str) -> str:
    return topic.strip("/").replace("/", "__") + ".bin"


def _matched_marker(topic: str) -> str:
    return _file_name(topic) + ".matched"


def _records(path: Path) -> list[bytes]:
    """The complete records of a topic's file (a record being written is left for later)."""
    data = path.read_bytes() if path.exists() else b""
    records, offset = [], 0
    while offset + _LENGTH.size <= len(data):
        (length,) = _LENGTH.unpack_from(data, offset)
        if offset + _LENGTH.size + length > len(data):
            break
        records.append(data[offset + _LENGTH.size:offset + _LENGTH.size + length])
        offset += _LENGTH.size + length
    return records


class DefaultSubscriber:
    """A child process subscribing to ``topics`` (name -> message class) at DEFAULT_QOS."""

    def __init__(self, topics: dict[str, Any], directory: Path) -> None:
        self.topics = dict(topics)
        self.directory = directory
        directory.mkdir(parents=True, exist_ok=True)
        for topic in topics:
            (directory / _file_name(topic)).unlink(missing_ok=True)
            (directory / _matched_marker(topic)).unlink(missing_ok=True)
        self.log = open(directory / "default_subscriber.log", "w")  # noqa: SIM115 - closed in stop()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "heeltoe_testing.default_subscriber", str(directory),
             *(f"{topic}={_spec(kind)}" for topic, kind in topics.items())],
            cwd=REPOSITORY, stdout=self.log, stderr=subprocess.STDOUT,
            env=isolated_environment(int(os.environ["ROS_DOMAIN_ID"])))  # the test's domain, on loopback

    def matched(self) -> bool:
        """Whether the child's subscription of every topic has matched a publisher."""
        return all((self.directory / _matched_marker(topic)).exists() for topic in self.topics)

    def count(self, topic: str) -> int:
        """Messages received on ``topic`` so far."""
        return len(_records(self.directory / _file_name(topic)))

    def messages(self, topic: str) -> list[Any]:
        """Every message received on ``topic``, deserialized, in arrival order."""
        from rclpy.serialization import deserialize_message

        kind = self.topics[topic]
        return [deserialize_message(record, kind) for record in _records(self.directory / _file_name(topic))]

    def stop(self) -> None:
        """End the child (SIGINT, then SIGKILL after 10 s); what it wrote stays readable."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(10.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.log.close()


def main(arguments: list[str]) -> int:
    import rclpy
    from rclpy.event_handler import QoSSubscriptionMatchedInfo, SubscriptionEventCallbacks
    from rclpy.executors import ExternalShutdownException

    directory, topics = Path(arguments[0]), dict(argument.split("=", 1) for argument in arguments[1:])
    rclpy.init()
    node = rclpy.create_node(f"default_subscriber_{os.getpid()}")
    files = {topic: open(directory / _file_name(topic), "ab") for topic in topics}  # noqa: SIM115 - closed below

    def writer(topic: str):
        out = files[topic]

        def write(data: bytes) -> None:
            out.write(_LENGTH.pack(len(data)) + data)
            out.flush()
        return write

    def on_matched(topic: str):
        def mark(status: QoSSubscriptionMatchedInfo) -> None:
            if status.current_count > 0:
                (directory / _matched_marker(topic)).touch()
        return mark

    for topic, spec in topics.items():
        node.create_subscription(_message_type(spec), topic, writer(topic), DEFAULT_QOS, raw=True,
                                 event_callbacks=SubscriptionEventCallbacks(matched=on_matched(topic)))
    print("subscribed", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for out in files.values():
            out.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
