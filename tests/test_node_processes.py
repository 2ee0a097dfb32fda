"""A node process started through heeltoe_ros.node_processes dies with the process that started it.

An owner process (a stand-in for the main job or a test session) starts a child through the
launcher, prints the child's pid and sleeps; the test SIGKILLs the owner, which can run no clean-up,
and watches the child in /proc.  The child runs in a session of its own, so only the parent death
signal the launcher asks for can end it.  While the owner lives the child keeps running.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

OWNER = """
import sys, time
from pathlib import Path
from heeltoe_ros.node_processes import NodeProcess
log = Path(sys.argv[1])
if sys.argv[2] == "stand-in":
    child = NodeProcess.start_command("stand-in", [sys.executable, "-c", "import time; time.sleep(120)"], log)
else:  # a real node, up and spinning (it logs this line at the end of its start-up)
    child = NodeProcess.start("heeltoe_planner", "planner_node", log)
    deadline = time.monotonic() + 60
    while "planning for robot" not in child.log() and child.running and time.monotonic() < deadline:
        time.sleep(0.1)
print(child.process.pid, flush=True)
time.sleep(120)
"""

GONE_WITHIN = 10.0
"""s for the child to end after its owner's death (SIGTERM to a sleeping process or a spinning node)."""


def start_time(pid: int) -> str | None:
    """The process's start time (/proc/<pid>/stat field 22), None if it has ended or is a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return None
    state, *fields = stat.rsplit(")", 1)[1].split()
    return None if state in ("Z", "X") else fields[18]


def running(pid: int, started: str) -> bool:
    """Whether the process ``pid`` that started at ``started`` still runs (not a reused pid)."""
    return start_time(pid) == started


@pytest.mark.parametrize("child", ["stand-in", pytest.param("planner_node", marks=pytest.mark.ros)])
def test_child_dies_with_its_killed_owner(child: str, tmp_path: Path) -> None:
    owner = subprocess.Popen([sys.executable, "-c", OWNER, str(tmp_path / "child.log"), child],
                             stdout=subprocess.PIPE, text=True, cwd=REPO)
    pid, started = None, None
    try:
        assert owner.stdout is not None
        pid = int(owner.stdout.readline())
        started = start_time(pid)
        assert started is not None, f"the child did not start: {(tmp_path / 'child.log').read_text()}"
        time.sleep(1.0)
        assert running(pid, started), f"the child ended while its owner lived: {(tmp_path / 'child.log').read_text()}"
        os.kill(owner.pid, signal.SIGKILL)
        owner.wait()
        deadline = time.monotonic() + GONE_WITHIN
        while running(pid, started) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not running(pid, started), f"the child {pid} outlived its owner by {GONE_WITHIN} s"
    finally:
        owner.kill()
        owner.wait()
        if pid is not None and started is not None and running(pid, started):
            os.kill(pid, signal.SIGKILL)  # only after a failure: do not leave the orphan behind
