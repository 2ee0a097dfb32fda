"""A recorded bag read back whole, message for message, with rosbags and with mcap + mcap_ros2;
its metadata, channel metadata and type hashes checked against rosbag2's format and rosidl's hashes."""

from __future__ import annotations

import dataclasses
import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader

from heeltoe_recording.bag_metadata import bag_info_text, listed_files, read_metadata
from heeltoe_recording.bag_reader import read_recording, recording_typestore
from heeltoe_recording.bag_recorder import (
    RecorderError,
    SplitBagRecorder,
    jazzy_typestore,
    register_msg_dir,
    unfinished_files,
)

HEELTOE_MSGS = Path(__file__).resolve().parents[2] / "heeltoe_msgs" / "msg"

PROBE_MSG = """\
# A type of the tests' own: constants, nested header, fixed and variable arrays.
uint8 KIND_A=1
std_msgs/Header header
string label
int32 seq
float64[3] point
uint8[] phases
float64[] values
"""

def rosidl_type_hash(msgtype: str) -> str | None:
    """The hash rosidl generated for a message type, from the installed ``share/<pkg>/msg/<Name>.json``
    (None when the package is not installed, e.g. the tests' own probe type)."""
    packages = pytest.importorskip("ament_index_python.packages")
    package, _, name = msgtype.split("/")
    try:
        path = Path(packages.get_package_share_directory(package)) / "msg" / f"{name}.json"
    except packages.PackageNotFoundError:
        return None
    hashes = {e["type_name"]: e["hash_string"] for e in json.loads(path.read_text())["type_hashes"]}
    return hashes[msgtype]


RELIABLE = Qos(
    QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
    QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False,
)


def plain(value):
    """A rosbags message or an mcap_ros2 decoded message as nested builtins, for comparison."""
    if dataclasses.is_dataclass(value):
        return {
            f.name: plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if f.name != "__msgtype__" and not f.name.isupper()  # ROS constants are upper case
        }
    if hasattr(value, "__slots__") and hasattr(value, "_type"):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, np.ndarray):
        return [plain(item) for item in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    if isinstance(value, bytes):
        return list(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


@pytest.fixture
def typestore(tmp_path: Path):
    store = jazzy_typestore()
    probe_dir = tmp_path / "heeltoe_probe_msgs" / "msg"
    probe_dir.mkdir(parents=True)
    (probe_dir / "Probe.msg").write_text(PROBE_MSG)
    assert register_msg_dir(store, probe_dir) == ["heeltoe_probe_msgs/msg/Probe"]
    if list(HEELTOE_MSGS.glob("*.msg")):
        assert "heeltoe_msgs/msg/GaitMetrics" in register_msg_dir(store, HEELTOE_MSGS)
    return store


def sample_messages(typestore, count: int) -> list[tuple[str, str, int, object]]:
    """(topic, msgtype, timestamp ns, message) of several standard types and the custom ones."""
    t = typestore.types
    messages = []
    for i in range(count):
        stamp = t["builtin_interfaces/msg/Time"](sec=1_700_000_000 + i, nanosec=i * 1000)
        header = t["std_msgs/msg/Header"](stamp=stamp, frame_id="base_link")
        ns = 1_700_000_000_000_000_000 + i * 10_000_000
        kind = i % 5
        if kind == 0:
            msg = t["sensor_msgs/msg/JointState"](
                header=header, name=["right_hip_pitch", "right_knee_pitch"],
                position=np.array([0.1 * i, -0.2]), velocity=np.array([1.5, i * 1e-3]), effort=np.array([]),
            )
            messages.append(("/joint_states", "sensor_msgs/msg/JointState", ns, msg))
        elif kind == 1:
            wrench = t["geometry_msgs/msg/Wrench"](
                force=t["geometry_msgs/msg/Vector3"](x=1.0 * i, y=0.0, z=700.5),
                torque=t["geometry_msgs/msg/Vector3"](x=0.0, y=-3.25, z=0.0),
            )
            msg = t["geometry_msgs/msg/WrenchStamped"](header=header, wrench=wrench)
            messages.append(("/right_foot/wrench", "geometry_msgs/msg/WrenchStamped", ns, msg))
        elif kind == 2:
            point = t["trajectory_msgs/msg/JointTrajectoryPoint"](
                positions=np.array([0.1, 0.2]), velocities=np.array([0.0, 0.0]), accelerations=np.array([]),
                effort=np.array([]), time_from_start=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=i),
            )
            msg = t["trajectory_msgs/msg/JointTrajectory"](
                header=header, joint_names=["right_hip_pitch", "right_knee_pitch"], points=[point, point],
            )
            messages.append(("/walking/trajectory", "trajectory_msgs/msg/JointTrajectory", ns, msg))
        elif kind == 3:
            msg = t["heeltoe_probe_msgs/msg/Probe"](
                header=header, label=f"probe {i}", seq=i, point=np.array([1.0, -2.0, float(i)]),
                phases=np.array([0, 1, 2, 3], dtype=np.uint8), values=np.array([np.pi, -0.0, 1e-300]),
            )
            messages.append(("/probe", "heeltoe_probe_msgs/msg/Probe", ns, msg))
        else:
            msg = t["geometry_msgs/msg/PointStamped"](
                header=header, point=t["geometry_msgs/msg/Point"](x=0.01 * i, y=0.0, z=0.0)
            )
            messages.append(("/zmp", "geometry_msgs/msg/PointStamped", ns, msg))
    if "heeltoe_msgs/msg/GaitMetrics" in t:
        msg = t["heeltoe_msgs/msg/GaitMetrics"](
            energy_per_metre=120.5, energy_per_metre_absolute=150.0, net_work_per_metre=0.1,
            stability_margin=0.02, feasible=True, infeasibility_reasons=[], joint_names=["a", "b"],
            peak_torque=np.array([50.0, 60.0]), peak_power=np.array([10.0, 20.0]),
            double_support_split="pseudoinverse", constraints="paper", realisable=False,
            checks_passed=["knee_singularity"], realisability_reasons=["zmp_margin: -146.3 mm at 1.134 s"],
        )
        messages.append(("/gait_metrics", "heeltoe_msgs/msg/GaitMetrics", ns + 1, msg))
    return messages


def record(typestore, out: Path, storage: str, messages, **limits) -> list[tuple[str, int, bytes]]:
    """Record ``messages`` with their rosbags serialization; return what was written."""
    written = []
    with SplitBagRecorder(out, storage=storage, typestore=typestore, **limits) as recorder:
        for topic, msgtype in sorted({(m[0], m[1]) for m in messages}):
            recorder.add_topic(topic, msgtype, [RELIABLE] if topic == "/joint_states" else ())
        for topic, msgtype, ns, msg in messages:
            data = typestore.serialize_cdr(msg, msgtype)
            recorder.write(topic, ns, data)
            written.append((topic, ns, bytes(data)))
    return written


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_recording_is_one_bag_read_back_message_for_message(tmp_path: Path, typestore, storage: str) -> None:
    messages = sample_messages(typestore, 40)
    out = tmp_path / "rec"
    written = record(typestore, out, storage, messages, split_messages=9)
    suffix = "mcap" if storage == "mcap" else "db3"
    files = listed_files(out)
    assert [f.name for f in files] == [f"rec_{i}.{suffix}" for i in range(-(-len(messages) // 9))]
    assert sorted(p.name for p in out.iterdir()) == sorted(["metadata.yaml", *(f.name for f in files)])
    assert unfinished_files(out) == []

    info = read_metadata(out)
    assert info["version"] == 9 and info["ros_distro"] == "jazzy" and info["storage_identifier"] == storage
    assert info["relative_file_paths"] == [f.name for f in files] == [entry["path"] for entry in info["files"]]
    assert [entry["message_count"] for entry in info["files"]] == [9, 9, 9, 9, len(messages) - 36]
    assert info["message_count"] == len(messages)
    stamps = [ns for _, _, ns, _ in messages]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(stamps)
    assert info["duration"]["nanoseconds"] == max(stamps) - min(stamps)
    for entry, chunk in zip(info["files"], [stamps[i:i + 9] for i in range(0, len(stamps), 9)]):
        assert entry["starting_time"]["nanoseconds_since_epoch"] == min(chunk)
        assert entry["duration"]["nanoseconds"] == max(chunk) - min(chunk)
    types = {m[0]: m[1] for m in messages}
    counted = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {name: t["message_count"] for name, t in counted.items()} == \
        {topic: sum(1 for m in messages if m[0] == topic) for topic in types}
    for name, entry in counted.items():
        metadata = entry["topic_metadata"]
        assert metadata["type"] == types[name] and metadata["serialization_format"] == "cdr"
        independent = rosidl_type_hash(types[name])
        assert metadata["type_description_hash"] == (independent or typestore.hash_rihs01(types[name]))
        assert metadata["type_description_hash"].startswith("RIHS01_")
    assert counted["/joint_states"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert rosidl_type_hash("sensor_msgs/msg/JointState") is not None  # the check above was against rosidl

    with Reader(out) as reader:  # the whole bag, every file
        assert reader.message_count == len(messages)
        read_back = [(connection.topic, ns, bytes(data)) for connection, ns, data in reader.messages()]
        joint_states = next(c for c in reader.connections if c.topic == "/joint_states")
        assert joint_states.ext.offered_qos_profiles == [RELIABLE]
    assert sorted(read_back, key=lambda w: w[1]) == sorted(written, key=lambda w: w[1])

    by_key = {(m[0], m[2]): m[3] for m in messages}
    merged = list(read_recording(out))
    assert [(m.topic, m.timestamp_ns, m.data) for m in merged] == sorted(written, key=lambda w: w[1])
    fresh = recording_typestore(out)  # rebuilt from the bag's own definitions
    for message in merged:
        decoded = fresh.deserialize_cdr(message.data, message.msgtype)
        assert plain(decoded) == plain(by_key[(message.topic, message.timestamp_ns)])

    if storage == "mcap":
        decoded_by_mcap = []
        for path in files:
            with open(path, "rb") as stream:
                reader = make_reader(stream, decoder_factories=[DecoderFactory()])
                summary = reader.get_summary()
                assert reader.get_header().profile == "ros2"
                assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
                for channel in summary.channels.values():
                    assert channel.metadata["topic_type_hash"] == counted[channel.topic]["topic_metadata"][
                        "type_description_hash"]
                    assert yaml.safe_load(channel.metadata["offered_qos_profiles"] or "[]") == \
                        counted[channel.topic]["topic_metadata"]["offered_qos_profiles"]
                assert [(m.name, m.metadata) for m in reader.iter_metadata()] == [("rosbag2", {"ROS_DISTRO": "jazzy"})]
                for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                    decoded_by_mcap.append((channel.topic, message.log_time, bytes(message.data)))
                    assert plain(decoded) == plain(by_key[(channel.topic, message.log_time)])
        assert decoded_by_mcap == written
    else:
        for path in files:
            conn = sqlite3.connect(path)
            hashes = dict(conn.execute("SELECT name, type_description_hash FROM topics"))
            (stored,), = conn.execute("SELECT metadata FROM metadata")
            conn.close()
            assert all(hashes[name] == counted[name]["topic_metadata"]["type_description_hash"] for name in hashes)
            assert yaml.safe_load(stored)["ros_distro"] == "jazzy"


def test_files_split_by_time_and_bytes(tmp_path: Path, typestore) -> None:
    messages = sample_messages(typestore, 30)  # 10 ms apart
    by_time = record(typestore, tmp_path / "time", "mcap", messages, split_seconds=0.05)
    entries = read_metadata(tmp_path / "time")["files"]
    counts = [entry["message_count"] for entry in entries]
    assert sum(counts) == len(by_time) and max(counts) <= 6 and len(counts) >= 5
    assert all(entry["duration"]["nanoseconds"] < 50_000_000 for entry in entries)
    written = record(typestore, tmp_path / "bytes", "mcap", messages, split_bytes=500)
    sizes = {ns: len(data) for _, ns, data in written}
    for path in listed_files(tmp_path / "bytes"):
        with open(path, "rb") as stream:
            in_file = [sizes[message.log_time] for _, _, message in make_reader(stream).iter_messages()]
        assert sum(in_file[:-1]) < 500


def test_wire_bytes_are_stored_verbatim(tmp_path: Path) -> None:
    """rclpy's serialization of JointState with effort=[] has 4 trailing bytes; they are kept."""
    serialization = pytest.importorskip("rclpy.serialization")
    sensor_msgs = pytest.importorskip("sensor_msgs.msg")
    message = sensor_msgs.JointState(name=["right_hip_pitch"], position=[0.25], velocity=[1.0], effort=[])
    wire = bytes(serialization.serialize_message(message))
    with SplitBagRecorder(tmp_path / "rec") as recorder:
        recorder.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        recorder.write("/joint_states", 42, wire)
    with Reader(tmp_path / "rec") as reader:
        assert [bytes(data) for _, _, data in reader.messages()] == [wire]
    with open(tmp_path / "rec" / "rec_0.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        (_, _, _, decoded), = reader.iter_decoded_messages()
    assert list(decoded.name) == ["right_hip_pitch"] and list(decoded.position) == [0.25]


def test_recorder_rejects_misuse(tmp_path: Path, typestore) -> None:
    with pytest.raises(RecorderError, match="unknown storage"):
        SplitBagRecorder(tmp_path / "x", storage="rosbag1")
    with pytest.raises(RecorderError, match="positive"):
        SplitBagRecorder(tmp_path / "x", split_seconds=0)
    recorder = SplitBagRecorder(tmp_path / "rec", typestore=typestore)
    with pytest.raises(RecorderError, match="not in the typestore"):
        recorder.add_topic("/x", "heeltoe_msgs/msg/NoSuchThing")
    with pytest.raises(RecorderError, match="was not added"):
        recorder.write("/x", 1, b"\x00\x01\x00\x00")
    recorder.add_topic("/zmp", "geometry_msgs/msg/PointStamped")
    with pytest.raises(RecorderError, match="was added as"):
        recorder.add_topic("/zmp", "sensor_msgs/msg/JointState")
    recorder.close()
    recorder.close()
    with pytest.raises(RecorderError, match="closed"):
        recorder.write("/zmp", 1, b"")
    assert listed_files(tmp_path / "rec") == [] and list((tmp_path / "rec").iterdir()) == []  # no message, no file


def test_new_recorder_continues_the_bag(tmp_path: Path, typestore) -> None:
    messages = sample_messages(typestore, 4)[:4]
    record(typestore, tmp_path / "rec", "mcap", messages, split_messages=2)
    record(typestore, tmp_path / "rec", "mcap", messages[:1])
    assert [p.name for p in listed_files(tmp_path / "rec")] == ["rec_0.mcap", "rec_1.mcap", "rec_2.mcap"]
    with Reader(tmp_path / "rec") as reader:
        assert reader.message_count == 5
    with pytest.raises(RecorderError, match="is a mcap bag, not sqlite3"):
        SplitBagRecorder(tmp_path / "rec", storage="sqlite3")


def test_bag_info_lays_out_the_metadata_as_ros2_bag_info_does(tmp_path: Path, typestore) -> None:
    messages = sample_messages(typestore, 12)  # 10 ms apart from 1.7e9 s, plus one GaitMetrics 1 ns later
    out = tmp_path / "rec"
    record(typestore, out, "mcap", messages, split_messages=5)
    lines = bag_info_text(out).splitlines()
    names = [p.name for p in listed_files(out)]
    assert lines[1] == f"Files:             {names[0]}" and lines[2:1 + len(names)] == [" " * 19 + n for n in names[1:]]
    size = sum((out / n).stat().st_size for n in names)
    stamps = [m[2] for m in messages]
    span_ms = (max(stamps) - min(stamps)) // 1_000_000
    assert lines[len(names) + 1:len(names) + 5] == [
        f"Bag size:          {size / 1024:.1f} KiB", "Storage id:        mcap", "ROS Distro:        jazzy",
        f"Duration:          {span_ms // 1000}.{span_ms % 1000}s"]
    assert lines[len(names) + 5].endswith("(1700000000.0)") and lines[len(names) + 5].startswith("Start:")
    assert f"Messages:          {len(messages)}" in lines
    topic_lines = [line.split("Topic information: ")[-1].strip() for line in lines[len(names) + 8:] if line.strip()]
    counts = {}
    for topic, msgtype, _, _ in messages:
        counts[(topic, msgtype)] = counts.get((topic, msgtype), 0) + 1
    assert sorted(topic_lines) == sorted(f"Topic: {t} | Type: {m} | Count: {n} | Serialization Format: cdr"
                                         for (t, m), n in counts.items())
