"""The main job's launcher: the run's node parameters, the nodes started as processes or composed
in this process, and the client node the job talks through."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

from heeltoe_bringup.node_table import NODES, wired_parameters
from heeltoe_bringup.run_settings import SERVED_CYCLES, SERVICE_WAIT, RunSettings, say
from heeltoe_optimizer.evaluators import EvaluationMode
from heeltoe_optimizer.optimum_pattern import PhysicsCheck


def node_parameters(settings: RunSettings) -> dict:
    """The run's parameter overrides, one section per node (a ROS --params-file): the suite's
    wiring (node_table) of this run's paths and split, and the job's own choices."""
    wired = wired_parameters({"store_path": str(settings.store_path), "bag_dir": str(settings.bag_dir),
                              "split": str(settings.double_support_split), "results_file": str(settings.results_file),
                              "checkpoint_dir": str(settings.output / "checkpoints")})
    own: dict[str, dict[str, Any]] = {
        "planner_node": {"publish_default_plan": False},
        "optimizer_node": {"evaluation": EvaluationMode.SERVICE_LOOP.value, "in_process_workers": 1,
                           "constraints": str(settings.constraints),
                           "feedback_subscribers": 2,  # the recorder and this job's action client
                           "physics_check": str(PhysicsCheck.ALL), "physics_check_cycles": SERVED_CYCLES},
        "pattern_server_node": {"controller_output": "once", "served_cycles": SERVED_CYCLES},
    }
    return {name: {"ros__parameters": {**wired[name], **own.get(name, {})}} for name in NODES}


class ProcessSuite:
    """The nodes as separate processes, started in data-flow order, stopped in reverse."""

    def __init__(self, settings: RunSettings, parameters_file: Path, client) -> None:
        self.settings, self.parameters_file, self.client = settings, parameters_file, client
        self.processes: list = []

    def start(self, package: str, executable: str, services: list[str]) -> None:
        from heeltoe_ros.node_processes import NodeProcess, wait_for_services

        process = NodeProcess.start(package, executable, self.settings.output / "logs" / f"{executable}.log",
                                    ["--ros-args", "--params-file", str(self.parameters_file)])
        self.processes.append(process)
        missing = wait_for_services(self.client, services, SERVICE_WAIT, spin=False)
        deadline = time.monotonic() + SERVICE_WAIT
        while executable not in self.client.get_node_names() and time.monotonic() < deadline and process.running:
            time.sleep(0.1)
        if missing or not process.running or executable not in self.client.get_node_names():
            raise RuntimeError(f"{executable} did not start (missing {missing}); see {process.log_path}")
        say(f"started {executable} (pid {process.process.pid})")

    def stop(self, executable: str | None = None) -> None:
        for process in reversed(self.processes):
            if executable in (None, process.name) and process.running:
                code = process.stop()
                say(f"stopped {process.name} (exit code {code})")

    def leftovers(self) -> list[str]:
        return [process.name for process in self.processes if process.running]


class InProcessSuite:
    """The same nodes composed in this process's executor (--single-process)."""

    def __init__(self, executor) -> None:
        self.executor = executor
        self.nodes: dict[str, Any] = {}  # rclpy Nodes (rclpy has no type information)

    def start(self, package: str, executable: str, services: list[str]) -> None:
        import importlib

        entry = NODES[executable]
        node = getattr(importlib.import_module(entry.module), entry.node_class)(entry.name)
        self.executor.add_node(node)
        self.nodes[executable] = node
        say(f"composed {executable}")

    def stop(self, executable: str | None = None) -> None:
        for name in reversed(list(self.nodes)):
            if executable in (None, name):
                node = self.nodes.pop(name)
                self.executor.remove_node(node)
                if hasattr(node, "close"):
                    node.close()
                node.destroy_node()
                say(f"stopped {name}")

    def leftovers(self) -> list[str]:
        return list(self.nodes)


@contextmanager
def ros_client(settings: RunSettings) -> Iterator[tuple[object, object]]:
    """rclpy started with the run's parameters file; a client node spun by a background executor."""
    from heeltoe_ros.node_main import background_node

    parameters_file = settings.output / "parameters.yaml"
    parameters_file.write_text(yaml.safe_dump(node_parameters(settings)))
    with background_node("heeltoe_main_job", ["--ros-args", "--params-file", str(parameters_file)],
                         threads=6) as (client_node, executor):
        yield client_node, executor
