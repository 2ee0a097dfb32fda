"""The node table the launch file and the main job start the suite from, and the launch file itself.

launch and launch_ros are not installable here (not on PyPI), so the launch file is run
against recording stand-ins of the few launch classes it uses: that checks it builds one
node per table entry with the package's defaults file and the wired settings, not how
launch then runs them.
"""

from __future__ import annotations

import importlib
import sys
import types
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory

from heeltoe_bringup.node_suite import node_parameters
from heeltoe_bringup.node_table import GOAL_CLIENT, NODES, SUITE, SUITE_SETTINGS, wired_parameters
from heeltoe_bringup.optimise_client import speeds_in_kmh
from heeltoe_bringup.run_settings import RunSettings
from heeltoe_ros.node_parameters import WILDCARD, flatten
from heeltoe_ros.node_processes import installed_executable

SETTINGS = {setting.name: setting for setting in SUITE_SETTINGS}


def declared(node) -> dict:
    return {spec.name: spec for spec in importlib.import_module(node.module).PARAMETERS}


@pytest.mark.parametrize("node", SUITE, ids=[node.name for node in SUITE])
def test_each_entry_is_an_installed_node_with_its_defaults_file(node):
    assert installed_executable(node.package, node.executable).is_file()
    module = importlib.import_module(node.module)
    assert callable(getattr(module, node.node_class))
    defaults_file = Path(get_package_share_directory(node.package)) / "config" / node.parameters_file
    document = yaml.safe_load(defaults_file.read_text())
    assert list(document) == [WILDCARD], "defaults must match any node name"
    assert set(flatten(document[WILDCARD]["ros__parameters"])) == set(declared(node))


@pytest.mark.parametrize("node", SUITE, ids=[node.name for node in SUITE])
def test_the_wiring_sets_declared_parameters_with_valid_defaults(node):
    specs = declared(node)
    for parameter, setting in node.wiring.items():
        assert parameter in specs and setting in SETTINGS, (parameter, setting)
        assert specs[parameter].problem(SETTINGS[setting].default) == "", (parameter, setting)
    if node.started_if:
        assert SETTINGS[node.started_if].default in ("true", "false")


def test_one_store_path_reaches_the_optimiser_and_the_server():
    wired = wired_parameters({"store_path": "/data/p.sqlite3", "split": "constrained"})
    assert wired["optimizer_node"]["pattern_store"] == wired["pattern_server_node"]["store_path"] == "/data/p.sqlite3"
    assert wired["dynamics_node"]["double_support_split"] == wired["optimizer_node"]["double_support_split"]
    assert wired["recorder_node"]["output_dir"] == SETTINGS["bag_dir"].default


def test_the_main_job_wires_its_run_through_the_table(tmp_path):
    settings = RunSettings(output=tmp_path, speeds=(0.3,), double_support_split="constrained")
    parameters = node_parameters(settings)
    assert set(parameters) == set(NODES)
    for node in SUITE:
        values = parameters[node.name]["ros__parameters"]
        assert set(values) <= set(declared(node))
    assert parameters["optimizer_node"]["ros__parameters"]["pattern_store"] == str(settings.store_path)
    assert parameters["pattern_server_node"]["ros__parameters"]["store_path"] == str(settings.store_path)
    assert parameters["recorder_node"]["ros__parameters"]["output_dir"] == str(settings.bag_dir)
    assert parameters["dynamics_node"]["ros__parameters"]["double_support_split"] == "constrained"


class Recorded:
    """A stand-in launch class: keeps its arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


@pytest.fixture
def launch_stand_ins(monkeypatch):
    modules = {name: types.ModuleType(name) for name in
               ("launch", "launch.actions", "launch.conditions", "launch.substitutions", "launch_ros",
                "launch_ros.actions")}
    modules["launch"].LaunchDescription = type("LaunchDescription", (Recorded,), {})
    modules["launch.actions"].DeclareLaunchArgument = type("DeclareLaunchArgument", (Recorded,), {})
    modules["launch.conditions"].IfCondition = type("IfCondition", (Recorded,), {})
    modules["launch.conditions"].LaunchConfigurationNotEquals = type("LaunchConfigurationNotEquals", (Recorded,), {})
    modules["launch.substitutions"].LaunchConfiguration = type("LaunchConfiguration", (Recorded,), {})
    modules["launch_ros.actions"].Node = type("Node", (Recorded,), {})
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    return modules


def test_the_launch_file_starts_every_table_node_with_its_defaults(launch_stand_ins):
    path = Path(get_package_share_directory("heeltoe_bringup")) / "launch" / "heeltoe.launch.py"
    namespace: dict = {}
    exec(compile(path.read_text(), str(path), "exec"), namespace)
    description = namespace["generate_launch_description"]()
    entities = description.args[0]
    arguments = [e for e in entities if type(e).__name__ == "DeclareLaunchArgument"]
    *nodes, goals = [e for e in entities if type(e).__name__ == "Node"]
    assert [(a.args[0], a.kwargs["default_value"]) for a in arguments] == [(s.name, s.default) for s in SUITE_SETTINGS]
    assert (goals.kwargs["package"], goals.kwargs["executable"]) == GOAL_CLIENT
    assert installed_executable(*GOAL_CLIENT).is_file()
    assert goals.kwargs["condition"].args == ("speeds_kmh", "")
    assert [getattr(a, "args", (a,))[0] for a in goals.kwargs["arguments"]] == \
        ["--speeds-kmh", "speeds_kmh", "--split", "split"]
    assert [(n.kwargs["package"], n.kwargs["executable"], n.kwargs["name"]) for n in nodes] == \
        [(node.package, node.executable, node.name) for node in SUITE]
    for launched, node in zip(nodes, SUITE):
        defaults_file, wired = launched.kwargs["parameters"]
        assert Path(defaults_file).is_file()
        assert {name: value.args[0] for name, value in wired.items()} == dict(node.wiring)
        condition = launched.kwargs["condition"]
        assert (condition is None) == (not node.started_if)
        if condition is not None:
            assert condition.args[0].args[0] == node.started_if


def test_the_goal_client_reads_speeds_as_one_launch_argument_or_several():
    assert speeds_in_kmh(["0.5 1, 1.5"]) == speeds_in_kmh(["0.5", "1", "1.5"]) == (0.5, 1.0, 1.5)
    for bad in ([""], ["0"], ["-1"], ["fast"]):
        with pytest.raises(ValueError):
            speeds_in_kmh(bad)
