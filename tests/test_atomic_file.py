"""heeltoe_ros.atomic_file's guarantee, observed: a temporary file of its own in the target's
folder, fsynced before the rename, the folder fsynced after it; on an error the old file is
untouched and nothing is left behind.  And the pure helpers of heeltoe_ros bring no ROS into
the numerical packages that use them."""

from __future__ import annotations

import errno
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from heeltoe_ros import atomic_file
from heeltoe_ros.atomic_file import write_atomically


@pytest.fixture()
def events(monkeypatch):
    """The fsyncs (of a 'file' or a 'folder') and renames the helper makes, in order."""
    seen: list[tuple[str, str]] = []
    real_fsync, real_replace, real_mkstemp = os.fsync, os.replace, atomic_file.tempfile.mkstemp

    def fsync(descriptor: int) -> None:
        seen.append(("fsync", "folder" if stat.S_ISDIR(os.fstat(descriptor).st_mode) else "file"))
        real_fsync(descriptor)

    def replace(source, destination) -> None:
        seen.append(("replace", f"{Path(source).name} -> {Path(destination).name}"))
        real_replace(source, destination)

    def mkstemp(**options):
        descriptor, name = real_mkstemp(**options)
        seen.append(("temporary", str(Path(name).parent)))
        return descriptor, name

    monkeypatch.setattr(atomic_file.os, "fsync", fsync)
    monkeypatch.setattr(atomic_file.os, "replace", replace)
    monkeypatch.setattr(atomic_file.tempfile, "mkstemp", mkstemp)
    return seen


def test_a_write_is_fsynced_renamed_in_its_folder_and_the_folder_fsynced(tmp_path, events):
    target = tmp_path / "result.json"
    target.write_text("old")
    write_atomically(target, '{"new": true}\n', mode=0o640)
    assert json.loads(target.read_text()) == {"new": True}
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert [kind for kind, _ in events] == ["temporary", "fsync", "replace", "fsync"]
    assert events[0][1] == str(tmp_path) and events[1][1] == "file" and events[3][1] == "folder"
    assert events[2][1].startswith(".result.json.") and events[2][1].endswith(".tmp -> result.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_the_former_file_is_kept_when_asked(tmp_path):
    target = tmp_path / "ga.json"
    write_atomically(target, b"first")
    write_atomically(target, b"second", keep_previous=tmp_path / "ga.json.prev")
    assert target.read_bytes() == b"second" and (tmp_path / "ga.json.prev").read_bytes() == b"first"
    write_atomically(tmp_path / "fresh.json", b"x", keep_previous=tmp_path / "fresh.json.prev")  # nothing to keep yet
    assert not (tmp_path / "fresh.json.prev").exists()


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "metadata.yaml"
    target.write_text("old: true\n")

    def full_disk(descriptor: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic_file.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left"):
        write_atomically(target, "new: true\n")
    assert target.read_text() == "old: true\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metadata.yaml"]


def test_the_pure_helpers_and_the_cores_using_them_import_without_ros():
    modules = ["heeltoe_ros.atomic_file", "heeltoe_ros.choices", "heeltoe_ros.closing", "heeltoe_dynamics.dynamics",
               "heeltoe_recording.bag_metadata", "heeltoe_optimizer.evaluation", "heeltoe_optimizer.genetic"]
    probe = ("import importlib, json, sys\n"
             f"for name in {modules!r}: importlib.import_module(name)\n"
             "print(json.dumps(sorted(n for n in sys.modules if n.split('.')[0] in ('rclpy', 'rosidl_parser'))))\n")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []


def test_the_probe_would_see_rclpy():
    """The same probe on a module that imports rclpy reports it (the check above can fail)."""
    probe = ("import importlib, sys\nimportlib.import_module('heeltoe_ros.node_parameters')\n"
             "print('rclpy' in sys.modules)\n")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "True"
