"""A recorder process killed (SIGKILL), stopped (SIGTERM, SIGINT) or out of disk, and salvage of what it left.

Run as a script, this file is the recorder child: ``recorder BAG STORAGE [growing]`` records
JointState messages numbered 0, 1, ... (position[0] = number; ``growing``: number + 1
velocities, so later files are larger) until stopped, printing each number after its
write returned; when writing fails (a file size limit) it prints ``stopped <reason>`` and
stays alive until signalled, as the recorder node does.
"""

from __future__ import annotations

import errno
import io
import os
import random
import resource
import signal
import struct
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

from heeltoe_recording.bag_metadata import file_summary, listed_files, read_metadata, storage_files
from heeltoe_recording.bag_recorder import (
    RecordingStopped,
    SplitBagRecorder,
    jazzy_typestore,
    unfinished_files,
)
from heeltoe_recording.bag_salvage import SALVAGED_DIR, UNRECOVERED_DIR, salvage_bag
from heeltoe_recording.bag_salvage import main as salvage_main
from heeltoe_testing.recorder_support import install_close_on_signals

TOPIC = "/joint_states"
MSGTYPE = "sensor_msgs/msg/JointState"
FILE_MESSAGES = 15
FILE_SIZE_LIMITS = {"mcap": 16_000, "sqlite3": 40_000}
"""bytes: RLIMIT_FSIZE of the growing child: its first few files fit (mcap 6, sqlite3 4), then one does not."""


def numbered_state(typestore, number: int, growing: bool = False):
    """The JointState numbered ``number`` (its position[0]); ``growing``: with number + 1 velocities."""
    t = typestore.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=number, nanosec=0),
                                      frame_id="base_link")
    return t[MSGTYPE](header=header, name=["right_hip_pitch"], position=np.array([float(number)]),
                      velocity=np.full(number + 1 if growing else 1, 0.5), effort=np.array([]))


def record_state(recorder: SplitBagRecorder, timestamp_ns: int, state) -> None:
    """Serialize a JointState of the recorder's typestore and record it on TOPIC."""
    recorder.write(TOPIC, timestamp_ns, recorder.typestore.serialize_cdr(state, MSGTYPE))


def run_recorder(out: str, storage: str, growing: bool) -> None:
    typestore = jazzy_typestore()
    recorder = SplitBagRecorder(
        out, storage=storage, split_messages=FILE_MESSAGES, flush_seconds=0.0, typestore=typestore
    )
    install_close_on_signals(recorder)
    recorder.add_topic(TOPIC, MSGTYPE)
    print("ready", flush=True)
    number = 0
    try:
        while True:
            try:
                record_state(recorder, 1_000_000_000 + number * 1_000_000, numbered_state(typestore, number, growing))
            except RecordingStopped as stop:
                print(f"stopped {stop}", flush=True)
                while True:
                    time.sleep(0.05)
            print(number, flush=True)
            number += 1
            time.sleep(0.001)
    except KeyboardInterrupt:
        sys.exit(130)


def start_recorder(out: Path, storage: str, file_size_limit: int | None = None) -> subprocess.Popen:
    """The recorder child; with ``file_size_limit`` (bytes) it records growing messages under that RLIMIT_FSIZE."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))

    def limit_file_size() -> None:
        # A file may not grow past the limit: writes fail with EFBIG (SIGXFSZ ignored), as on a full disk.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))

    return subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "recorder", str(out), storage,
         *(["growing"] if file_size_limit else [])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        preexec_fn=limit_file_size if file_size_limit else None,
    )


def wait_ready(process: subprocess.Popen) -> None:
    line = process.stdout.readline().strip()
    assert line == "ready", process.stderr.read()


def read_until_printed(process: subprocess.Popen, number: int) -> str:
    """What the child prints up to and including ``number``: one finished file and part of the next."""
    lines = []
    while not lines or lines[-1].strip() != str(number):
        lines.append(process.stdout.readline())
        assert lines[-1] and process.poll() is None, process.stderr.read()
    return "".join(lines)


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


def numbers_in_bag(bag: Path) -> list[int]:
    """The numbers of the whole bag as rosbags reads it; each MCAP file also decoded by mcap_ros2."""
    typestore = jazzy_typestore()
    with Reader(bag) as reader:
        numbers = [int(typestore.deserialize_cdr(data, MSGTYPE).position[0]) for _, _, data in reader.messages()]
    by_mcap = []
    for path in listed_files(bag):
        if path.suffix == ".mcap":
            with open(path, "rb") as stream:
                by_mcap += [int(d.position[0]) for *_, d in
                            make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    if by_mcap:
        assert by_mcap == numbers
    return numbers


def check_killed_recording(out: Path, printed: int) -> None:
    """The metadata lists only finished files holding 0..k-1; salvage lists the rest; nothing printed is lost."""
    partial = unfinished_files(out)
    assert len(partial) <= 1, "more than the open file was left unfinished"
    listed = listed_files(out)
    in_bag = storage_files(out)
    assert listed == in_bag[:len(listed)] and len(in_bag) - len(listed) <= 1  # one may be moved but not yet listed
    before = numbers_in_bag(out) if listed else []
    assert before == list(range(len(before)))
    reports = salvage_bag(out)
    assert unfinished_files(out) == [] and listed_files(out) == storage_files(out)
    after = numbers_in_bag(out) if listed_files(out) else []
    assert after == list(range(len(after))) and len(after) >= len(before)
    assert printed <= len(after) <= printed + 1
    for report in reports:
        assert report.read_whole  # a kill cuts the file's end, nothing before it
        if report.messages:
            assert report.kept_at == out / SALVAGED_DIR / report.source.name and report.kept_at.is_dir()


@pytest.mark.slow  # ten recorder processes per storage
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_at_random_moments_loses_at_most_the_unflushed_write(tmp_path: Path, storage: str) -> None:
    rng = random.Random(f"heeltoe-{storage}")
    trials = 10
    for batch in range(0, trials, 5):
        runs = []
        for trial in range(batch, batch + 5):
            out = tmp_path / f"trial{trial}"
            runs.append((out, start_recorder(out, storage)))
        for _out, process in runs:
            wait_ready(process)
        time.sleep(0.05)
        for _out, process in runs:
            time.sleep(rng.uniform(0.0, 0.25))
            process.send_signal(signal.SIGKILL)
        for out, process in runs:
            output, errors = finish(process)
            assert process.returncode == -signal.SIGKILL, errors
            check_killed_recording(out, printed_numbers(output))


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_finish_the_open_file(tmp_path: Path, signum: int) -> None:
    out = tmp_path / "rec"
    process = start_recorder(out, "mcap")
    wait_ready(process)
    before = read_until_printed(process, FILE_MESSAGES + 3)
    process.send_signal(signum)
    output, errors = finish(process)
    output = before + output
    assert process.returncode == (130 if signum == signal.SIGINT else -signal.SIGTERM), errors
    assert unfinished_files(out) == [] and not (out / ".partial").exists()
    assert listed_files(out) == storage_files(out) and len(listed_files(out)) >= 2
    numbers = numbers_in_bag(out)
    printed = printed_numbers(output)
    assert numbers == list(range(len(numbers)))
    assert printed > 0 and printed <= len(numbers) <= printed + 1


@pytest.mark.slow  # a recorder process filling files to its limit
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_file_size_limit_stops_recording_keeps_the_process_and_every_finished_file(tmp_path: Path, storage) -> None:
    """RLIMIT_FSIZE makes the kernel refuse to grow a file (EFBIG), as a full disk refuses (ENOSPC)."""
    out = tmp_path / "rec"
    process = start_recorder(out, storage, FILE_SIZE_LIMITS[storage])
    wait_ready(process)
    lines: list[str] = []
    while not (lines and lines[-1].startswith("stopped")):
        line = process.stdout.readline()
        assert line, process.stderr.read()
        lines.append(line.strip())
    time.sleep(0.3)
    assert process.poll() is None, "the recorder process died"
    reason = lines[-1]
    assert "recording stopped" in reason and "finished file(s) kept" in reason
    assert ("File too large" in reason) if storage == "mcap" else ("OperationalError" in reason)
    listed = listed_files(out)
    assert len(listed) == {"mcap": 6, "sqlite3": 4}[storage]
    assert all(file_summary(p).message_count == FILE_MESSAGES for p in listed)
    assert f"{len(listed)} finished file(s) kept" in reason
    numbers = numbers_in_bag(out)
    assert numbers == list(range(FILE_MESSAGES * len(listed)))
    process.send_signal(signal.SIGTERM)
    finish(process)
    written = printed_numbers("\n".join(lines))
    salvage_bag(out)
    after = numbers_in_bag(out)
    assert after == list(range(len(after))) and len(numbers) <= len(after) <= written + 1  # + the one in writing


class FullDisk:
    """A disk of ``budget`` bytes for MCAP files: a write takes what still fits, then fails with ENOSPC."""

    def __init__(self, budget: int) -> None:
        self.left = budget

    def __call__(self, path: Path) -> io.BufferedWriter:
        return io.BufferedWriter(_BudgetedFile(path, self))


class _BudgetedFile(io.RawIOBase):
    def __init__(self, path: Path, disk: FullDisk) -> None:
        self._file = path.open("xb", buffering=0)
        self._disk = disk

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        taken = min(len(data), self._disk.left)
        if taken == 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._disk.left -= taken
        return self._file.write(bytes(data[:taken]))

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        return self._file.seek(offset, whence)

    def tell(self) -> int:
        return self._file.tell()

    def fileno(self) -> int:
        return self._file.fileno()

    def close(self) -> None:
        self._file.close()
        super().close()


def test_full_disk_stops_recording_keeps_finished_files_and_salvage_keeps_the_cut_file(tmp_path: Path) -> None:
    typestore = jazzy_typestore()
    out = tmp_path / "bag"
    messages = {n: bytes(typestore.serialize_cdr(numbered_state(typestore, n), MSGTYPE)) for n in range(200)}
    first = SplitBagRecorder(tmp_path / "probe", split_messages=FILE_MESSAGES, flush_seconds=1e9,
                             typestore=typestore)
    first.add_topic(TOPIC, MSGTYPE)
    for n in range(FILE_MESSAGES):
        first.write(TOPIC, n, messages[n])
    first.close()
    file_size = listed_files(tmp_path / "probe")[0].stat().st_size
    # Two files fit, the third (one chunk held in memory until it is finished) is cut in the middle.
    disk = FullDisk(2 * file_size + file_size // 2)
    recorder = SplitBagRecorder(out, split_messages=FILE_MESSAGES, flush_seconds=1e9, typestore=typestore,
                                open_stream=disk)
    recorder.add_topic(TOPIC, MSGTYPE)
    for n in range(3 * FILE_MESSAGES - 1):
        recorder.write(TOPIC, n, messages[n])
    with pytest.raises(RecordingStopped, match=r"No space left on device.*2 finished file"):
        recorder.write(TOPIC, 3 * FILE_MESSAGES - 1, messages[3 * FILE_MESSAGES - 1])  # finishes the third file
    with pytest.raises(RecordingStopped):
        recorder.write(TOPIC, 99, messages[99])
    recorder.close()
    assert numbers_in_bag(out) == list(range(2 * FILE_MESSAGES))
    (partial,) = unfinished_files(out)
    content = (partial / f"{partial.name}.mcap").read_bytes()
    # Independent truth: a message is complete in the cut file iff its serialized bytes are there whole.
    complete = [n for n in range(2 * FILE_MESSAGES, 3 * FILE_MESSAGES) if messages[n] in content]
    assert 0 < len(complete) < FILE_MESSAGES
    (report,) = salvage_bag(out)
    assert report.messages == len(complete) and "taken from the cut-off chunk" in report.stopped_by
    assert numbers_in_bag(out) == list(range(2 * FILE_MESSAGES)) + complete
    assert (report.kept_at / f"{partial.name}.mcap").read_bytes() == content
    assert report.kept_at.parent == out / SALVAGED_DIR and f"kept at {report.kept_at}" in report.line()


def test_salvage_refuses_to_write_on_a_full_disk_and_changes_nothing(tmp_path: Path, monkeypatch) -> None:
    typestore = jazzy_typestore()
    out = tmp_path / "bag"
    recorder = SplitBagRecorder(out, split_messages=1000, flush_seconds=0.0, typestore=typestore)
    recorder.add_topic(TOPIC, MSGTYPE)
    for n in range(20):
        record_state(recorder, n, numbered_state(typestore, n))
    (partial,) = unfinished_files(out)  # as a kill leaves it
    content = (partial / f"{partial.name}.mcap").read_bytes()

    def no_space(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("heeltoe_recording.bag_salvage.publish_file", no_space)
    assert salvage_main([str(out)]) == 1
    assert unfinished_files(out) == [partial] and (partial / f"{partial.name}.mcap").read_bytes() == content
    assert storage_files(out) == [] and not (out / SALVAGED_DIR).exists()
    assert [p.name for p in out.iterdir() if p.name.startswith(".salvage-")] == []
    monkeypatch.undo()
    assert salvage_main([str(out)]) == 0
    assert numbers_in_bag(out) == list(range(20))


def test_salvage_cli_reports_and_refuses_bad_paths(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rec"
    process = start_recorder(out, "mcap")
    wait_ready(process)
    read_until_printed(process, FILE_MESSAGES + 3)
    process.send_signal(signal.SIGKILL)
    finish(process)
    unfinished = unfinished_files(out)
    assert len(listed_files(out)) >= 1 and len(unfinished) <= 1
    assert salvage_main([str(out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    if unfinished:  # (none if the kill fell between finishing a file and opening the next)
        assert [line.split(":")[0] for line in lines] == [str(p) for p in unfinished]
        assert "salvaged" in lines[0]
    assert unfinished_files(out) == []
    assert read_metadata(out)["relative_file_paths"] == [p.name for p in storage_files(out)]
    assert salvage_main([str(out)]) == 0
    assert capsys.readouterr().out.startswith(f"{out}: no unfinished files; metadata.yaml lists")
    assert salvage_main([str(tmp_path / "missing")]) == 1
    assert "no such bag folder" in capsys.readouterr().err


def closed_mcap_file(out: Path, count: int, flush_seconds: float = 0.0) -> Path:
    """A finished MCAP file of ``count`` numbered JointStates, recorded in-process (flush 0: one chunk each)."""
    typestore = jazzy_typestore()
    with SplitBagRecorder(out, split_messages=10 * count, flush_seconds=flush_seconds,
                          typestore=typestore) as recorder:
        recorder.add_topic(TOPIC, MSGTYPE)
        for number in range(count):
            record_state(recorder, 1_000_000_000 + number, numbered_state(typestore, number))
    (path,) = listed_files(out)
    return path


def chunk_offsets(mcap_file: Path) -> list[int]:
    """Byte offset of each Chunk record, from mcap's own stream reader."""
    offsets, start = [], 8  # after the magic
    with mcap_file.open("rb") as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                offsets.append(start)
            start = stream.tell()
    return offsets


def as_unfinished(bag: Path, content: bytes) -> Path:
    """``content`` as the unfinished file 0 of ``bag``."""
    folder = bag / ".partial" / f"{bag.name}_0"
    folder.mkdir(parents=True)
    (folder / f"{bag.name}_0.mcap").write_bytes(content)
    return folder


@pytest.mark.parametrize("damage", ["cut inside a chunk", "chunk size field", "record kind byte"])
def test_salvage_keeps_every_file_it_read_from(tmp_path: Path, damage: str) -> None:
    """A cut-off last record is what a kill leaves: the original goes to .salvaged/ once its messages are
    safe.  A damaged record with intact ones after it stops the reading too, and the original goes,
    byte for byte, to .unrecovered/; what came before the damage is salvaged either way."""
    closed = closed_mcap_file(tmp_path / "closed", 30)
    original = closed.read_bytes()
    offsets = chunk_offsets(closed)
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
    bag = tmp_path / "bag"
    unfinished = as_unfinished(bag, content)
    (report,) = salvage_bag(bag)
    assert report.messages == 15 and numbers_in_bag(bag) == list(range(15))
    assert unfinished_files(bag) == [] and not unfinished.exists()
    kept_in = SALVAGED_DIR if damage == "cut inside a chunk" else UNRECOVERED_DIR
    assert report.kept_at == bag / kept_in / unfinished.name and report.read_whole == (kept_in == SALVAGED_DIR)
    assert (report.kept_at / f"{unfinished.name}.mcap").read_bytes() == content
    assert f"kept at {report.kept_at}" in report.line()


@pytest.mark.parametrize("seed", range(4))
def test_salvage_takes_the_complete_messages_of_a_cut_off_chunk(tmp_path: Path, seed: int) -> None:
    """56 messages in one chunk, the file cut at a random byte of it: every message whose bytes are
    there whole is recovered (the case of issue 16, where salvage deleted such a file)."""
    typestore = jazzy_typestore()
    closed = closed_mcap_file(tmp_path / "closed", 56, flush_seconds=1e9)
    original = closed.read_bytes()
    (chunk_at,) = chunk_offsets(closed)
    (length,) = struct.unpack_from("<Q", original, chunk_at + 1)
    serialized = [bytes(typestore.serialize_cdr(numbered_state(typestore, n), MSGTYPE)) for n in range(56)]
    first_end = original.index(serialized[0]) + len(serialized[0])
    cut = random.Random(seed).randrange(first_end, chunk_at + 9 + length)
    content = original[:cut]
    expected = [n for n in range(56) if serialized[n] in content]
    assert 0 < len(expected) < 56 and expected == list(range(len(expected)))
    bag = tmp_path / "bag"
    as_unfinished(bag, content)
    (report,) = salvage_bag(bag)
    assert report.messages == len(expected) and numbers_in_bag(bag) == expected
    assert (report.kept_at / "bag_0.mcap").read_bytes() == content


def test_salvage_keeps_an_unreadable_sqlite_file_and_lists_an_unlisted_finished_one(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    closed_mcap = closed_mcap_file(tmp_path / "closed", 3)
    folder = bag / ".partial" / "bag_1"
    folder.mkdir(parents=True)
    garbage = b"not a database " * 100
    (folder / "bag_1.db3").write_bytes(garbage)
    (report,) = salvage_bag(bag)
    assert report.destination is None and report.messages == 0 and not report.read_whole
    assert (report.kept_at / "bag_1.db3").read_bytes() == garbage
    assert unfinished_files(bag) == []
    # A finished file moved into the bag just before a kill, not yet listed: salvage lists it.
    os.replace(closed_mcap, bag / "bag_0.mcap")
    assert read_metadata(bag) is None
    assert salvage_bag(bag) == []
    assert [p.name for p in listed_files(bag)] == ["bag_0.mcap"] and numbers_in_bag(bag) == [0, 1, 2]


if __name__ == "__main__":
    if sys.argv[1] == "recorder":
        run_recorder(sys.argv[2], sys.argv[3], sys.argv[4:] == ["growing"])
