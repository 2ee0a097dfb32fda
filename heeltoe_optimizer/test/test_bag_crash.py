"""A recorder process killed (SIGKILL) or stopped (SIGTERM, SIGINT), and salvage of what it left.

Run as a script, this file is the recorder child: ``recorder OUT STORAGE`` records
JointState messages numbered 0, 1, ... (position[0] = number) until stopped, printing
each number after its write returned.
"""

from __future__ import annotations

import os
import random
import struct
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from heeltoe_optimizer.bag_recorder import (
    SegmentedBagRecorder,
    finished_segments,
    install_close_on_signals,
    jazzy_typestore,
    unfinished_segments,
)
from heeltoe_optimizer.bag_salvage import UNRECOVERED_DIR, salvage_segment
from heeltoe_optimizer.bag_salvage import main as salvage_main

TOPIC = "/joint_states"
MSGTYPE = "sensor_msgs/msg/JointState"
SEGMENT_MESSAGES = 15


def numbered_state(typestore, number: int):
    """The JointState numbered ``number`` (its position[0])."""
    t = typestore.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=number, nanosec=0),
                                      frame_id="base_link")
    return t[MSGTYPE](header=header, name=["right_hip_pitch"], position=np.array([float(number)]),
                      velocity=np.array([0.5]), effort=np.array([]))


def run_recorder(out: str, storage: str) -> None:
    typestore = jazzy_typestore()
    recorder = SegmentedBagRecorder(
        out, storage=storage, segment_messages=SEGMENT_MESSAGES, flush_seconds=0.0, typestore=typestore
    )
    install_close_on_signals(recorder)
    recorder.add_topic(TOPIC, MSGTYPE)
    print("ready", flush=True)
    number = 0
    try:
        while True:
            recorder.write_message(TOPIC, 1_000_000_000 + number * 1_000_000, numbered_state(typestore, number))
            print(number, flush=True)
            number += 1
            time.sleep(0.001)
    except KeyboardInterrupt:
        sys.exit(130)


def start_recorder(out: Path, storage: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    process = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "recorder", str(out), storage],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    return process


def wait_ready(process: subprocess.Popen) -> None:
    line = process.stdout.readline().strip()
    assert line == "ready", process.stderr.read()


def finish(process: subprocess.Popen) -> tuple[str, str]:
    """Wait for the child; all it printed after "ready" (communicate() would skip buffered lines)."""
    output = process.stdout.read()
    errors = process.stderr.read()
    process.wait(timeout=20)
    return output, errors


def printed_numbers(output: str) -> int:
    """How many consecutive numbers the child printed whole."""
    count = 0
    for line in output.splitlines():
        if line.strip() == str(count):
            count += 1
    return count


def numbers_in(segment: Path, check_with_mcap: bool) -> list[int]:
    typestore = jazzy_typestore()
    with Reader(segment) as reader:
        numbers = [
            int(typestore.deserialize_cdr(data, MSGTYPE).position[0]) for _, _, data in reader.messages()
        ]
    if check_with_mcap:
        with open(segment / f"{segment.name}.mcap", "rb") as stream:
            decoded = [
                int(d.position[0])
                for *_, d in make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
            ]
        assert decoded == numbers
    return numbers


def check_killed_recording(out: Path, storage: str, printed: int) -> None:
    """Finished segments hold 0..k-1; salvage adds a continuation; nothing printed is lost."""
    partial = unfinished_segments(out)
    assert len(partial) <= 1, "more than the open segment was left unfinished"
    recovered: list[int] = []
    for segment in finished_segments(out):
        recovered += numbers_in(segment, storage == "mcap")
    assert recovered == list(range(len(recovered)))
    if partial:
        report = salvage_segment(partial[0])
        assert not partial[0].exists()
        if report.destination is not None:
            salvaged = numbers_in(report.destination, storage == "mcap")
            assert salvaged == list(range(len(recovered), len(recovered) + len(salvaged)))
            recovered += salvaged
    assert unfinished_segments(out) == []
    assert printed <= len(recovered) <= printed + 1


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_at_random_moments_loses_at_most_the_unflushed_write(tmp_path: Path, storage: str) -> None:
    rng = random.Random(f"heeltoe-{storage}")
    trials = 10
    for batch in range(0, trials, 5):
        runs = []
        for trial in range(batch, batch + 5):
            out = tmp_path / f"trial{trial}"
            runs.append((out, start_recorder(out, storage)))
        for out, process in runs:
            wait_ready(process)
        time.sleep(0.05)
        for out, process in runs:
            time.sleep(rng.uniform(0.0, 0.25))
            process.send_signal(signal.SIGKILL)
        for out, process in runs:
            output, errors = finish(process)
            assert process.returncode == -signal.SIGKILL, errors
            check_killed_recording(out, storage, printed_numbers(output))


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_close_the_open_segment(tmp_path: Path, signum: int) -> None:
    out = tmp_path / "rec"
    process = start_recorder(out, "mcap")
    wait_ready(process)
    time.sleep(0.2)
    process.send_signal(signum)
    output, errors = finish(process)
    assert process.returncode == (130 if signum == signal.SIGINT else -signal.SIGTERM), errors
    assert unfinished_segments(out) == []
    numbers: list[int] = []
    for segment in finished_segments(out):
        numbers += numbers_in(segment, True)
    printed = printed_numbers(output)
    assert numbers == list(range(len(numbers)))
    assert printed > 0 and printed <= len(numbers) <= printed + 1


def test_salvage_cli_reports_and_refuses_bad_paths(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rec"
    process = start_recorder(out, "mcap")
    wait_ready(process)
    time.sleep(0.1)
    process.send_signal(signal.SIGKILL)
    finish(process)
    unfinished = unfinished_segments(out)
    assert salvage_main([str(out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    if unfinished:
        assert [line.split(":")[0] for line in lines] == [str(p) for p in unfinished]
        assert "salvaged" in lines[0]
    else:
        assert lines == [f"{out}: no unfinished segments"]
    assert unfinished_segments(out) == []
    assert salvage_main([str(tmp_path / "missing")]) == 1
    assert "no such folder" in capsys.readouterr().err
    assert salvage_main([str(tmp_path / "segment_000123")]) == 1
    assert "not a recording segment folder" in capsys.readouterr().err


def closed_mcap_segment(out: Path, count: int) -> Path:
    """A closed mcap segment of ``count`` numbered JointStates (one chunk each), recorded in-process."""
    typestore = jazzy_typestore()
    with SegmentedBagRecorder(out, storage="mcap", segment_messages=10 * count, flush_seconds=0.0,
                              typestore=typestore) as recorder:
        recorder.add_topic(TOPIC, MSGTYPE)
        for number in range(count):
            recorder.write_message(TOPIC, 1_000_000_000 + number, numbered_state(typestore, number))
    (segment,) = finished_segments(out)
    return segment


def chunk_offsets(mcap_file: Path) -> list[int]:
    """Byte offset of each Chunk record, from mcap's own stream reader."""
    offsets, start = [], 8  # after the magic
    with mcap_file.open("rb") as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                offsets.append(start)
            start = stream.tell()
    return offsets


def as_unfinished(recording: Path, content: bytes) -> Path:
    """``content`` as the storage file of the unfinished segment 0 of ``recording``."""
    segment = recording / ".partial" / "segment_000000"
    segment.mkdir(parents=True)
    (segment / "segment_000000.mcap").write_bytes(content)
    return segment


@pytest.mark.parametrize("damage", ["cut inside a chunk", "chunk size field", "record kind byte"])
def test_salvage_keeps_a_segment_it_could_not_read_to_its_end(tmp_path: Path, damage: str) -> None:
    """A cut-off last record is what a kill leaves: the unfinished segment goes once its
    messages are safe.  A damaged record with intact ones after it stops the reading too,
    but then the segment is kept, byte for byte, where the recording no longer counts it
    as unfinished; what came before the damage is salvaged either way."""
    closed = closed_mcap_segment(tmp_path / "closed", 30)
    original = (closed / f"{closed.name}.mcap").read_bytes()
    offsets = chunk_offsets(closed / f"{closed.name}.mcap")
    assert len(offsets) == 30
    damaged_at = offsets[15]
    if damage == "cut inside a chunk":
        content = original[:damaged_at + 40]
    elif damage == "chunk size field":  # uncompressed_size, after the opcode, length and two times
        size_at = damaged_at + 9 + 16
        (size,) = struct.unpack_from("<Q", original, size_at)
        content = original[:size_at] + struct.pack("<Q", size + 1) + original[size_at + 8:]
    else:  # the chunk's opcode turned into a footer's (0x02): mcap then expects the closing magic
        content = original[:damaged_at] + b"\x02" + original[damaged_at + 1:]
    recording = tmp_path / "recording"
    unfinished = as_unfinished(recording, content)
    report = salvage_segment(unfinished)
    assert report.messages == 15 and numbers_in(report.destination, True) == list(range(15))
    assert unfinished_segments(recording) == [] and not unfinished.exists()
    if damage == "cut inside a chunk":
        assert report.kept_at is None and not (recording / UNRECOVERED_DIR).exists()
    else:
        assert report.kept_at == recording / UNRECOVERED_DIR / "segment_000000"
        assert (report.kept_at / "segment_000000.mcap").read_bytes() == content
        assert f"kept at {report.kept_at}" in report.line()


def test_salvage_keeps_an_unreadable_sqlite_segment(tmp_path: Path) -> None:
    recording = tmp_path / "recording"
    segment = recording / ".partial" / "segment_000000"
    segment.mkdir(parents=True)
    garbage = b"not a database " * 100
    (segment / "segment_000000.db3").write_bytes(garbage)
    report = salvage_segment(segment)
    assert report.destination is None and report.messages == 0
    assert (report.kept_at / "segment_000000.db3").read_bytes() == garbage
    assert unfinished_segments(recording) == []
    # A recorder restarted in the recording reuses the number; a second damaged segment is kept beside the first.
    segment.mkdir()
    (segment / "segment_000000.db3").write_bytes(garbage[::-1])
    second = salvage_segment(segment)
    assert second.kept_at == report.kept_at.with_name("segment_000000.1")
    assert (second.kept_at / "segment_000000.db3").read_bytes() == garbage[::-1]
    assert (report.kept_at / "segment_000000.db3").read_bytes() == garbage


if __name__ == "__main__":
    if sys.argv[1] == "recorder":
        run_recorder(sys.argv[2], sys.argv[3])
