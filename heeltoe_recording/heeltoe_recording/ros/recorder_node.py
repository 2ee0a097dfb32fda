"""ROS 2 node recording the suite's topics into one crash-tolerant rosbag2 bag, split into files.

Recorded streams (``topics.<stream>`` parameters give the topic names; empty: skipped):

==================== ================================================== ============================
stream               type                                               QoS (as its publisher)
==================== ================================================== ============================
planned_gait         heeltoe_msgs/msg/GaitPattern                       reliable, transient local, 1
joint_states         sensor_msgs/msg/JointState (with efforts)          reliable, keep last 100
right/left_foot_wrench geometry_msgs/msg/WrenchStamped                  reliable, keep last 100
zmp, zmp_kinematic   geometry_msgs/msg/PointStamped                     reliable, keep last 100
walk_markers         visualization_msgs/msg/MarkerArray                 reliable, keep last 100
robot_description    std_msgs/msg/String (the URDF)                     reliable, transient local, 1
optimizer_feedback   heeltoe_msgs/action/OptimizeGait_FeedbackMessage   reliable, volatile, 10
controller_trajectory trajectory_msgs/msg/JointTrajectory               reliable, volatile, 10
==================== ================================================== ============================

Subscriptions to the reliable volatile streams keep all (RecordedStream.subscription_qos).
Subscriptions are raw: each message is stored as the CDR bytes that arrived on the
wire, stamped with the node's clock at reception (ns), so nothing is re-serialized
(``rclpy.serialization`` pads a trailing empty ``float64[]`` in a way rosbags rejects).
The heeltoe_msgs types are registered in rosbags' typestore from the installed
``share/heeltoe_msgs/msg/*.msg`` and ``action/*.action`` files, so every bag carries
their definitions; each message topic's type hash is the one rosidl generated for its
type (``share/<package>/msg/<Name>.json``), the one its publisher announces and ``ros2 bag
record`` stores (see :func:`recorded_type_hash` for the action feedback topic). Writing goes to ``heeltoe_recording.bag_recorder.SplitBagRecorder``
(MCAP by default, ``storage: sqlite3`` selectable). SIGINT and SIGTERM stop spinning
(rclpy's handlers), the open file is finished and the node exits 0. A failed write (a
full disk) stops the recording with one error log line; the node stays up, keeps every
finished file and reports the reason in ``recorder_status``.
Parameters and their defaults: config/recorder.yaml.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import get_types_from_msg
from rosbags.typesys.store import Typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from heeltoe_msgs.action import OptimizeGait
from heeltoe_msgs.msg import GaitPattern
from heeltoe_recording.bag_metadata import Storage
from heeltoe_recording.bag_recorder import RecorderError, RecordingStopped, SplitBagRecorder, jazzy_typestore
from heeltoe_ros.node_main import run_node
from heeltoe_ros.node_parameters import NodeSettings, ParameterSpec
from heeltoe_ros.qos import (
    ACTION_FEEDBACK_QOS,
    CONTROLLER_QOS,
    LATEST_PLAN_QOS,
    ROBOT_DESCRIPTION_QOS,
    SAMPLE_QOS,
)


@dataclass(frozen=True)
class RecordedStream:
    """One kind of topic the recorder knows: rclpy class, ROS type name and its publisher's QoS
    (stored in the bag); the subscription is the same but keeps all of a reliable volatile
    topic, so no sample is lost while this process is slower than the publisher."""

    message_class: Any
    msgtype: str
    qos: QoSProfile

    @property
    def subscription_qos(self) -> QoSProfile:
        if self.qos.reliability != ReliabilityPolicy.RELIABLE or self.qos.durability != DurabilityPolicy.VOLATILE:
            return self.qos
        return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


STREAMS: dict[str, RecordedStream] = {
    "planned_gait": RecordedStream(GaitPattern, "heeltoe_msgs/msg/GaitPattern", LATEST_PLAN_QOS),
    "joint_states": RecordedStream(JointState, "sensor_msgs/msg/JointState", SAMPLE_QOS),
    "right_foot_wrench": RecordedStream(WrenchStamped, "geometry_msgs/msg/WrenchStamped", SAMPLE_QOS),
    "left_foot_wrench": RecordedStream(WrenchStamped, "geometry_msgs/msg/WrenchStamped", SAMPLE_QOS),
    "zmp": RecordedStream(PointStamped, "geometry_msgs/msg/PointStamped", SAMPLE_QOS),
    "zmp_kinematic": RecordedStream(PointStamped, "geometry_msgs/msg/PointStamped", SAMPLE_QOS),
    "walk_markers": RecordedStream(MarkerArray, "visualization_msgs/msg/MarkerArray", SAMPLE_QOS),
    "robot_description": RecordedStream(String, "std_msgs/msg/String", ROBOT_DESCRIPTION_QOS),
    "optimizer_feedback": RecordedStream(OptimizeGait.Impl.FeedbackMessage,
                                         "heeltoe_msgs/action/OptimizeGait_FeedbackMessage", ACTION_FEEDBACK_QOS),
    "controller_trajectory": RecordedStream(JointTrajectory, "trajectory_msgs/msg/JointTrajectory", CONTROLLER_QOS),
}

_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
                         "int32", "uint32", "int64", "uint64", "string", "wstring"})
_FIELD = re.compile(r"^(\s*)([A-Za-z][\w/]*)((?:<=\d+)?(?:\[[^\]]*\])?\s+\S.*)$")


def _qualify_bare_types(definition: str, package: str) -> str:
    """Write a bare message type of ``package`` (``GaitParameters``) as ``package/msg/GaitParameters``.

    An action's sections refer to their package's messages by bare name; rosbags would
    resolve them within the registered type's own namespace.
    """
    lines = []
    for line in definition.splitlines():
        match = _FIELD.match(line.split("#", 1)[0])
        base = match.group(2) if match else ""
        if match and "/" not in base and base not in _PRIMITIVES and not base.startswith("string"):
            line = f"{match.group(1)}{package}/msg/{base}{match.group(3)}"
        lines.append(line)
    return "\n".join(lines)


def register_action_dir(typestore: Typestore, action_dir: Path, package: str) -> list[str]:
    """Register each ``*.action``'s feedback topic type ``<package>/action/<Name>_FeedbackMessage``.

    rosidl makes it (``goal_id``, ``feedback``) for the topic ``<action>/_action/feedback``
    and names the nested feedback type ``<package>/<Name>_Feedback`` in its message form,
    which is ``<package>/msg/<Name>_Feedback`` here (rosbags writes nested type names of
    that form only).
    """
    types: dict[str, Any] = {}
    for action_file in sorted(action_dir.glob("*.action")):
        sections = re.split(r"^---\s*$", action_file.read_text(), flags=re.MULTILINE)
        if len(sections) != 3:
            raise RecorderError(f"{action_file}: expected goal, result and feedback sections")
        feedback = f"{package}/msg/{action_file.stem}_Feedback"
        types.update(get_types_from_msg(_qualify_bare_types(sections[2], package), feedback))
        types.update(get_types_from_msg(f"unique_identifier_msgs/msg/UUID goal_id\n{feedback} feedback",
                                        f"{package}/action/{action_file.stem}_FeedbackMessage"))
    typestore.register(types)
    return sorted(types)


def heeltoe_typestore() -> Typestore:
    """Jazzy's typestore plus heeltoe_msgs' messages and action types, from the installed interface files."""
    share = Path(get_package_share_directory("heeltoe_msgs"))
    typestore = jazzy_typestore([share / "msg"])
    register_action_dir(typestore, share / "action", "heeltoe_msgs")
    return typestore


def installed_type_hash(msgtype: str) -> str:
    """The RIHS01 hash rosidl generated for ``msgtype`` (``<package>/<msg|action>/<Name>``), read from
    the package's installed type description ``share/<package>/<kind>/<Interface>.json``."""
    package, kind, name = msgtype.split("/")
    interface = name if kind == "msg" else name.split("_")[0]
    path = Path(get_package_share_directory(package)) / kind / f"{interface}.json"
    for entry in json.loads(path.read_text())["type_hashes"]:
        if entry["type_name"] == msgtype:
            return str(entry["hash_string"])
    raise RecorderError(f"{path}: no type hash for {msgtype}")


def recorded_type_hash(msgtype: str) -> str | None:
    """The type hash stored with a topic of ``msgtype``: rosidl's for a message type; None (rosbags'
    hash of the stored definition) for an action's feedback message. A ros2msg definition can name a
    nested type only as ``<package>/msg/<Name>``, so a reader that checks a hash against the stored
    definition (rosbags' AnyReader) refuses rosidl's hash, which covers ``<package>/action/<Name>_Feedback``."""
    return installed_type_hash(msgtype) if msgtype.split("/")[1] == "msg" else None


def bag_qos(profile: QoSProfile) -> Qos:
    """rosbags' form of an rclpy QoS profile (the offered QoS stored with a topic)."""
    keep_all = profile.history.name == "KEEP_ALL"
    return Qos(QosHistory[profile.history.name], 0 if keep_all else profile.depth,
               QosReliability[profile.reliability.name], QosDurability[profile.durability.name],
               QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


def default_output_dir() -> Path:
    return Path("output/bags") / datetime.now(UTC).strftime("recording_%Y%m%dT%H%M%SZ")


PARAMETERS = (
    ParameterSpec("output_dir", str, "the recording folder; empty: output/bags/recording_<UTC time>"),
    ParameterSpec("storage", str, "rosbag2 storage of the recording", choices=tuple(Storage)),
    ParameterSpec("segment_seconds", float, "s of messages per bag file before the next file starts", above=0.0),
    ParameterSpec("segment_megabytes", float, "MiB of payload per bag file at most", above=0.0),
    ParameterSpec("flush_seconds", float, "s between pushes of the open file's data to disk", above=0.0),
    ParameterSpec("status_seconds", float, "s between log lines of messages recorded per topic", above=0.0),
    *(ParameterSpec(f"topics.{name}", str, f"topic of the {stream.msgtype} stream '{name}'; empty: not recorded")
      for name, stream in STREAMS.items()),
)


@dataclass(frozen=True)
class RecorderSettings:
    """What the recorder node reads, built from its declared parameters; ``topics``: stream -> topic."""

    output_dir: str
    storage: Storage
    segment_seconds: float
    segment_megabytes: float
    flush_seconds: float
    status_seconds: float
    topics: dict[str, str]

    @classmethod
    def from_parameters(cls, values) -> RecorderSettings:
        plain = {name: value for name, value in values.items() if not name.startswith("topics.")}
        return cls(**{**plain, "storage": Storage(plain["storage"])},
                   topics={name: values[f"topics.{name}"] for name in STREAMS})


class RecorderNode(Node):
    def __init__(self, node_name: str = "recorder_node") -> None:
        super().__init__(node_name)
        settings = NodeSettings(self, "heeltoe_recording", "recorder.yaml", PARAMETERS,
                                RecorderSettings.from_parameters).current
        self.output_dir = Path(settings.output_dir) if settings.output_dir else default_output_dir()
        self.recorder = SplitBagRecorder(
            self.output_dir, storage=settings.storage, split_seconds=settings.segment_seconds,
            split_bytes=int(settings.segment_megabytes * 2**20),
            flush_seconds=settings.flush_seconds, typestore=heeltoe_typestore())
        self.counts: dict[str, int] = {}
        for stream_name, stream in STREAMS.items():
            topic = settings.topics[stream_name]
            if not topic:
                continue
            resolved = self.resolve_topic_name(topic)
            self.recorder.add_topic(resolved, stream.msgtype, [bag_qos(stream.qos)],
                                    recorded_type_hash(stream.msgtype))
            self.counts[resolved] = 0
            self.create_subscription(stream.message_class, resolved, self.recording_callback(resolved),
                                     stream.subscription_qos,
                                     raw=True)
        self.reported_counts: dict[str, int] = {}
        self.create_timer(settings.status_seconds, self.report_counts)
        self.create_service(Trigger, "recorder_status", self.handle_status)
        self.get_logger().info(f"recording {len(self.counts)} topics into {self.output_dir} ({settings.storage})")

    def recording_callback(self, topic: str):
        def record(data: bytes) -> None:
            if self.recorder.stopped_reason is not None:
                return
            try:
                self.recorder.write(topic, self.get_clock().now().nanoseconds, data)
            except RecordingStopped as stop:
                self.get_logger().error(str(stop))
                return
            self.counts[topic] += 1
            if self.counts[topic] == 1:
                self.get_logger().info(f"first message on {topic}")
        return record

    def counts_text(self) -> str:
        return ", ".join(f"{topic} {count}" for topic, count in self.counts.items())

    def report_counts(self) -> None:
        """Flush the open file if due; log the messages recorded per topic when they changed."""
        if self.recorder.stopped_reason is None:
            try:
                self.recorder.flush_if_due()
            except RecordingStopped as stop:
                self.get_logger().error(str(stop))
        if self.counts != self.reported_counts:
            self.reported_counts = dict(self.counts)
            self.get_logger().info(f"recorded: {self.counts_text()}")

    def handle_status(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """JSON in ``message``: per topic, messages ``recorded`` so far and the ``publishers``
        this node has discovered (a message published before its publisher is discovered
        here cannot be recorded); ``stopped``: why recording stopped, or null.
        ``success`` is false once recording has stopped."""
        status = {"recorded": self.counts,
                  "publishers": {topic: self.count_publishers(topic) for topic in self.counts},
                  "stopped": self.recorder.stopped_reason}
        response.success, response.message = self.recorder.stopped_reason is None, json.dumps(status)
        return response

    def close(self) -> None:
        """Finish the open file; log what was recorded (and why recording stopped, if finishing failed)."""
        try:
            self.recorder.close()
        except RecordingStopped as stop:
            self.get_logger().error(str(stop))
        self.get_logger().info(f"closed {self.output_dir}: {self.counts_text()}")


def main(args: list[str] | None = None) -> int:
    return run_node("recorder_node", RecorderNode, args, (RecorderError, OSError))


if __name__ == "__main__":
    raise SystemExit(main())
