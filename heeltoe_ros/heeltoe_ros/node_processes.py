"""Start installed heeltoe node executables as processes and stop them cleanly.

ros2cli and launch are not available from PyPI, so the run command and the tests
start the files `ros2 run` would start (``<prefix>/lib/<package>/<executable>``)
themselves.  Each process gets its own session, so a signal meant for it never
reaches its siblings, and is stopped as Ctrl-C would stop it: SIGINT, then SIGTERM,
then SIGKILL if it does not exit in time.

A node process dies with the process that started it: its own session keeps the signals a
terminal or ``timeout`` sends to the owner's group from reaching it, so when the owner ends
without stopping it (SIGKILL, a crash, a SIGTERM to pytest) nothing else would.  Linux's parent
death signal does: the child asks, before it runs the executable, for SIGTERM on its parent's
death, which rclpy handles like Ctrl-C (``heeltoe_ros.node_main``: the node closes, then exits).
The kernel sends it when the *thread* that started the child ends, not the process; every owner
(the main job, the test fixtures, the benchmarks) starts nodes from its main thread, which lives as
long as the process (Python's main thread waits for the other threads before it ends), so start a
node from the main thread, or from a thread that outlives the node.
"""

from __future__ import annotations

import ctypes
import os
import resource
import signal
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

_PR_SET_PDEATHSIG = 1
"""prctl option: the signal this process gets when its parent thread ends (linux/prctl.h)."""
_prctl = ctypes.CDLL(None, use_errno=True).prctl
"""libc's prctl, looked up here: the child between fork and exec must not load or import anything."""


def installed_executable(package: str, executable: str) -> Path:
    """The file `ros2 run <package> <executable>` would start."""
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError as error:
        raise FileNotFoundError(f"package {package} is not installed: run scripts/setup.sh") from error
    path = prefix / "lib" / package / executable
    if not path.exists():
        raise FileNotFoundError(f"{path} is not installed: run scripts/setup.sh")
    return path


@dataclass
class NodeProcess:
    """One node executable running as a child process; its output goes to ``log_path``."""

    name: str
    process: subprocess.Popen
    log_path: Path

    @classmethod
    def start(cls, package: str, executable: str, log_path: Path, arguments: Sequence[str] = (),
              environment: dict[str, str] | None = None, memory_limit: int | None = None) -> NodeProcess:
        """Start the installed executable; ``memory_limit`` (bytes) caps its address space (RLIMIT_AS),
        so that a request exhausting memory fails fast in the node instead of eating the machine."""
        return cls.start_command(executable, [str(installed_executable(package, executable)), *arguments],
                                 log_path, environment, memory_limit)

    @classmethod
    def start_command(cls, name: str, command: Sequence[str], log_path: Path,
                      environment: dict[str, str] | None = None, memory_limit: int | None = None) -> NodeProcess:
        """Start ``command`` as ``start`` starts an executable: own session, output to ``log_path``,
        SIGTERM when the calling thread ends (see the module's note), ``memory_limit`` as there."""
        log_path.parent.mkdir(parents=True, exist_ok=True)
        owner = os.getpid()

        def in_child() -> None:
            if _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
                raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
            if os.getppid() != owner:  # the owner died before the request: no signal will come
                raise ChildProcessError("the process starting this node has ended")
            if memory_limit is not None:
                resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))

        with open(log_path, "w") as log:
            process = subprocess.Popen(list(command), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                       env=dict(os.environ if environment is None else environment),
                                       start_new_session=True, preexec_fn=in_child)
        return cls(name, process, log_path)

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, as Ctrl-C would; escalate to SIGTERM then SIGKILL. Returns the exit code."""
        stop_together([self], timeout)
        return self.process.wait()


def stop_together(processes: Sequence[NodeProcess], timeout: float = 10.0) -> None:
    """Stop ``processes`` as ``NodeProcess.stop`` stops one, all at once: SIGINT to each, then
    SIGTERM and SIGKILL to those still running ``timeout`` s after the signal before; returns
    once all have exited.  Each stops in parallel with the others, not after them."""
    for stop_signal in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        running = [process for process in processes if process.running]
        if not running:
            break
        for process in running:
            process.process.send_signal(stop_signal)
        deadline = time.monotonic() + timeout
        for process in running:
            try:
                process.process.wait(max(deadline - time.monotonic(), 0.0))
            except subprocess.TimeoutExpired:
                continue
    for process in processes:
        process.process.wait()


def wait_for_services(node, names: list[str], timeout: float, spin: bool = True) -> list[str]:
    """Wait until every service in ``names`` is visible to ``node``; returns the missing ones.

    With ``spin`` the caller's node is spun here (it must not be spun elsewhere).
    """
    import rclpy

    deadline = time.monotonic() + timeout
    missing = list(names)
    while missing and time.monotonic() < deadline:
        if spin:
            rclpy.spin_once(node, timeout_sec=0.1)
        else:
            time.sleep(0.1)
        available = {name for name, _ in node.get_service_names_and_types()}
        missing = [name for name in names if name not in available]
    return missing
