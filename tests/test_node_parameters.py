"""Every node's parameters the ROS way, through the installed executables over real DDS.

Renamed nodes and two instances of a node in one domain find their YAML defaults
(the ``/**`` section); run-time changes are refused with a reason or applied; a bad
value at start-up ends the process with exit code 2 and a line naming the parameter.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

from heeltoe_bringup.node_table import SUITE
from heeltoe_dynamics.dynamics import compute_dynamics
from heeltoe_msgs.srv import ComputeDynamics, PlanGait
from heeltoe_patterns.pattern_store import PatternStore
from heeltoe_planner.gait import plan_cycle
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model
from heeltoe_planner.ros.messages import cycle_to_sampled_message, parameters_to_message
from heeltoe_ros.node_parameters import yaml_defaults
from heeltoe_ros.node_processes import NodeProcess, wait_for_services


def required_parameters(executable: str, tmp_path, instance: str) -> dict[str, object]:
    """What a node needs beyond its defaults to start here: its own output paths, a store file."""
    if executable == "recorder_node":
        return {"output_dir": str(tmp_path / f"bag_{instance}")}
    if executable == "pattern_server_node":
        store = tmp_path / "patterns.sqlite3"
        if not store.exists():
            PatternStore(store, load_robot_model().fingerprint).close()
        return {"store_path": str(store)}
    if executable == "optimizer_node":
        return {"results_file": str(tmp_path / f"results_{instance}.jsonl"),
                "checkpoint_dir": str(tmp_path / f"checkpoints_{instance}")}
    return {}


def parameter_value(message: ParameterValue) -> object:
    return {ParameterType.PARAMETER_BOOL: message.bool_value, ParameterType.PARAMETER_INTEGER: message.integer_value,
            ParameterType.PARAMETER_DOUBLE: message.double_value,
            ParameterType.PARAMETER_STRING: message.string_value}[message.type]


def value_message(value: object) -> ParameterValue:
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)


def set_parameter(call_service, node_name: str, name: str, value: object):
    """The SetParameters result of one change (setting a value twice is harmless, so it is retried)."""
    request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value_message(value))])
    return call_service(SetParameters, f"/{node_name}/set_parameters", request, timeout=10, retries=2).results[0]


def get_parameter(call_service, node_name: str, name: str) -> object:
    response = call_service(GetParameters, f"/{node_name}/get_parameters", GetParameters.Request(names=[name]),
                            timeout=10, retries=2)
    return parameter_value(response.values[0])


@pytest.mark.parametrize("node", SUITE, ids=[node.name for node in SUITE])
def test_a_node_runs_renamed_and_twice_in_one_domain(node, start_node, ros_node, call_service, spin_until,
                                                     tmp_path):
    defaults = yaml_defaults(node.package, node.parameters_file)
    names = [f"first_{node.name}", f"second_{node.name}"]
    # Both instances start at once; each must then offer its services within 30 s.
    processes = [start_node(node.package, node.executable, arguments=["--ros-args", "-r", f"__node:={name}"],
                            parameters=required_parameters(node.executable, tmp_path, name)) for name in names]
    missing = wait_for_services(ros_node, [*(f"/{name}/get_parameters" for name in names), *node.services], 30.0)
    assert not missing and all(process.running for process in processes), (
        missing, [(process.process.returncode, process.log()) for process in processes])
    for name in names:
        assert spin_until(lambda name=name: name in ros_node.get_node_names(), 10), ros_node.get_node_names()
        # The renamed node found its defaults: a few of its parameters read back as the YAML has them.
        for parameter in sorted(defaults)[:4]:
            if parameter in required_parameters(node.executable, tmp_path, name):
                continue
            assert get_parameter(call_service, name, parameter) == defaults[parameter], (name, parameter)
    assert all(process.running for process in processes)


def test_planner_refuses_a_bad_change_and_applies_a_good_one(start_node, call_service):
    start_node("heeltoe_planner", "planner_node", services=["/plan_gait"],
               arguments=["--ros-args", "-r", "__node:=my_planner"], parameters={"publish_default_plan": False})
    request = PlanGait.Request(parameters=parameters_to_message(GaitParameters()))
    assert call_service(PlanGait, "/plan_gait", request).success

    refused = set_parameter(call_service, "my_planner", "min_knee_angle", -1.0)
    assert not refused.successful and "min_knee_angle" in refused.reason
    assert get_parameter(call_service, "my_planner", "min_knee_angle") == 0.001
    read_only = set_parameter(call_service, "my_planner", "urdf_path", "/tmp/other.urdf")
    assert not read_only.successful and "read-only" in read_only.reason

    # The default gait's knees bend by less than 1 rad somewhere (the library says by how much),
    # so a 1 rad minimum knee angle, once applied, makes it unplannable.
    least_knee = float(np.min(plan_cycle(GaitParameters(), load_robot_model()).q[:, [1, 4]]))
    assert least_knee < 1.0
    accepted = set_parameter(call_service, "my_planner", "min_knee_angle", 1.0)
    assert accepted.successful, accepted.reason
    refused_plan = call_service(PlanGait, "/plan_gait", request)
    assert not refused_plan.success and refused_plan.failure_kind


def test_dynamics_refuses_a_bad_change_and_applies_a_good_one(start_node, call_service):
    start_node("heeltoe_dynamics", "dynamics_node", services=["/compute_dynamics"])
    cycle = plan_cycle(GaitParameters(), load_robot_model())
    request = ComputeDynamics.Request(cycles=[cycle_to_sampled_message(cycle)])
    for name, value, reason in (("friction_coefficient", -3.0, "> 0"), ("minimum_samples", -5, "minimum_samples"),
                                ("double_support_split", "magic", "one of"),
                                ("friction_coefficient", 1, "type")):
        refused = set_parameter(call_service, "dynamics_node", name, value)
        assert not refused.successful and reason in refused.reason, (name, refused.reason)
    assert call_service(ComputeDynamics, "/compute_dynamics", request, timeout=60).results[0].double_support_split == \
        "constrained"  # the YAML default, unchanged by the refused values

    accepted = set_parameter(call_service, "dynamics_node", "double_support_split", "pseudoinverse")
    assert accepted.successful, accepted.reason
    result = call_service(ComputeDynamics, "/compute_dynamics", request, timeout=120).results[0]
    assert result.double_support_split == "pseudoinverse"
    expected = compute_dynamics(cycle, split="pseudoinverse")
    np.testing.assert_allclose(np.reshape(result.effort, (-1, 6)), expected.tau, rtol=1e-9, atol=1e-9)


BAD_START_UPS = [
    ("heeltoe_planner", "planner_node", "min_knee_angle", "-1.0"),
    ("heeltoe_planner", "planner_node", "default_gait.speed", "-0.3"),
    ("heeltoe_dynamics", "dynamics_node", "friction_coefficient", "-3.0"),
    ("heeltoe_dynamics", "dynamics_node", "minimum_samples", "-5"),
    ("heeltoe_dynamics", "dynamics_node", "friction_coefficient", "1"),  # an integer for a double
    ("heeltoe_optimizer", "optimizer_node", "evaluation", "magic"),
    ("heeltoe_optimizer", "optimizer_node", "population_size", "7"),
    ("heeltoe_patterns", "pattern_server_node", "served_cycles", "0"),
    ("heeltoe_recording", "recorder_node", "storage", "zip"),
]


def assert_exits_2_naming(executable: str, name: str, code: int | None, log: str) -> None:
    """Exit code 2, no traceback, and exactly one line ``<executable>: ...`` that names ``name``."""
    assert code == 2, log
    assert "Traceback" not in log, log
    reason = [line for line in log.splitlines() if line.startswith(f"{executable}: ")]
    assert len(reason) == 1 and name in reason[0], log


@pytest.mark.ros
def test_an_installed_executable_given_a_bad_value_exits_2_naming_the_parameter(tmp_path):
    """End to end, once: the installed executable (what ``ros2 run`` starts); every other bad
    value goes through the same ``main`` in one process below."""
    package, executable, name, value = BAD_START_UPS[0]
    process = NodeProcess.start(package, executable, tmp_path / "node.log", ["--ros-args", "-p", f"{name}:={value}"])
    deadline = time.monotonic() + 60
    while process.running and time.monotonic() < deadline:
        time.sleep(0.1)
    assert_exits_2_naming(executable, name, process.stop(), process.log())


START_UPS_IN_ONE_PROCESS = """
import importlib, json, os, signal, sys, threading, traceback
for module, arguments, log in json.loads(sys.argv[1]):
    # A node that accepts the value spins: Ctrl-C it after 60 s (it then exits 0, not 2).
    interrupt = threading.Timer(60.0, os.kill, (os.getpid(), signal.SIGINT))
    interrupt.start()
    saved = os.dup(1), os.dup(2)
    with open(log, "w") as output:  # the case's stdout and stderr, rcl's own output included
        os.dup2(output.fileno(), 1)
        os.dup2(output.fileno(), 2)
        try:
            code = importlib.import_module(module).main(arguments)
        except BaseException:
            traceback.print_exc()
            code = None
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
    interrupt.cancel()
    print(json.dumps(code), flush=True)
"""
"""Runs each node module's ``main(arguments)`` (what its executable runs) in turn, one process for
all: rclpy is initialised and shut down per call, as in a process of its own."""


@pytest.fixture(scope="module")
def bad_start_up_outcomes(tmp_path_factory) -> dict[tuple[str, str, str, str], tuple[int | None, str]]:
    """(exit code, output) of each BAD_START_UPS case's ``main``."""
    folder = tmp_path_factory.mktemp("bad_start_ups")
    modules = {node.executable: node.module for node in SUITE}
    cases = [(modules[executable], ["--ros-args", "-p", f"{name}:={value}"], str(folder / f"{index}.log"))
             for index, (_, executable, name, value) in enumerate(BAD_START_UPS)]
    finished = subprocess.run([sys.executable, "-c", START_UPS_IN_ONE_PROCESS, json.dumps(cases)],
                              capture_output=True, text=True, timeout=300)
    codes = [json.loads(line) for line in finished.stdout.splitlines()]
    assert len(codes) == len(cases), finished.stdout + finished.stderr
    return {case: (code, Path(log).read_text(errors="replace"))
            for case, code, (_, _, log) in zip(BAD_START_UPS, codes, cases)}


@pytest.mark.ros
@pytest.mark.parametrize("package, executable, name, value", BAD_START_UPS,
                         ids=[f"{case[1]}-{case[2]}={case[3]}" for case in BAD_START_UPS])
def test_a_bad_value_at_start_up_exits_2_naming_the_parameter(package, executable, name, value,
                                                              bad_start_up_outcomes):
    code, log = bad_start_up_outcomes[(package, executable, name, value)]
    assert_exits_2_naming(executable, name, code, log)


def test_the_yaml_defaults_are_under_the_wildcard_key_and_valid():
    """Each package's defaults file matches any node name and passes its own declared checks."""
    import importlib

    for node in SUITE:
        specs = {spec.name: spec for spec in importlib.import_module(node.module).PARAMETERS}
        defaults = yaml_defaults(node.package, node.parameters_file)
        assert set(defaults) == set(specs), node.name
        for name, value in defaults.items():
            assert specs[name].problem(value) == "", (node.name, name)
            assert specs[name].description, (node.name, name)
    assert math.isfinite(yaml_defaults("heeltoe_dynamics", "dynamics.yaml")["playback_rate"])
