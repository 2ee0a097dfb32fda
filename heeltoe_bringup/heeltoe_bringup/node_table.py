"""The node suite in one table: which nodes run, from which package, with which defaults and wiring.

The main job (``heeltoe_bringup.main_job``) and the launch file
(``heeltoe_bringup/launch/heeltoe.launch.py``) both start the suite from this table;
it imports neither rclpy nor launch.  ``wiring`` maps a node parameter to the suite
setting (launch argument) that sets it, so a path shared by two nodes (the pattern
store of the optimiser and of the server) is named once.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from heeltoe_dynamics.contacts import SPLITS, Split


@dataclass(frozen=True)
class SuiteSetting:
    """A setting of the whole suite (a launch argument): name, default text and what it sets."""

    name: str
    default: str
    description: str


SUITE_SETTINGS: tuple[SuiteSetting, ...] = (
    SuiteSetting("store_path", "output/patterns.sqlite3", "SQLite pattern store the optimiser fills and the "
                 "pattern server serves"),
    SuiteSetting("bag_dir", "output/bags/launch", "folder of the recorder's rosbag2 recording"),
    SuiteSetting("split", Split.PSEUDOINVERSE.value, "double-support force split of the dynamics and the optimiser "
                 f"({' or '.join(SPLITS)})"),
    SuiteSetting("results_file", "output/optimisation_results.jsonl", "JSON-lines file of every optimisation result"),
    SuiteSetting("checkpoint_dir", "output/checkpoints", "folder of the optimisation checkpoints"),
    SuiteSetting("serve", "true", "start the pattern server (it exits at once while the store file does not exist)"),
    SuiteSetting("speeds_kmh", "", "walking speeds (km/h, e.g. '0.5 1 1.5') to optimise both objectives at, one goal "
                 "after the other, through GOAL_CLIENT; empty: send no goals"),
)


@dataclass(frozen=True)
class SuiteNode:
    """One node of the suite.

    ``module``/``node_class`` build it in-process (the class takes the node name);
    ``parameters_file`` is its package's ``config/`` defaults; ``services`` are what it
    offers once it is up; ``wiring`` maps its parameter names to SUITE_SETTINGS names;
    ``started_if`` names a true/false SUITE_SETTING that must be true for it to start.
    """

    name: str
    package: str
    executable: str
    module: str
    node_class: str
    parameters_file: str
    services: tuple[str, ...]
    wiring: Mapping[str, str] = field(default_factory=dict)
    started_if: str = ""


SUITE: tuple[SuiteNode, ...] = (
    SuiteNode("planner_node", "heeltoe_planner", "planner_node", "heeltoe_planner.ros.planner_node", "PlannerNode",
              "planner.yaml", ("/plan_gait", "/plan_gaits")),
    SuiteNode("dynamics_node", "heeltoe_dynamics", "dynamics_node", "heeltoe_dynamics.ros.dynamics_node", "DynamicsNode",
              "dynamics.yaml", ("/compute_dynamics",), {"double_support_split": "split"}),
    SuiteNode("recorder_node", "heeltoe_recording", "recorder_node", "heeltoe_recording.ros.recorder_node",
              "RecorderNode", "recorder.yaml", ("/recorder_status",), {"output_dir": "bag_dir"}),
    SuiteNode("optimizer_node", "heeltoe_optimizer", "optimizer_node", "heeltoe_optimizer.ros.optimizer_node",
              "OptimizerNode", "optimizer.yaml", ("/evaluate_gaits",),
              {"pattern_store": "store_path", "double_support_split": "split", "results_file": "results_file",
               "checkpoint_dir": "checkpoint_dir"}),
    SuiteNode("pattern_server_node", "heeltoe_patterns", "pattern_server_node",
              "heeltoe_patterns.ros.pattern_server_node", "PatternServerNode", "pattern_server.yaml",
              ("/get_pattern", "/list_patterns"), {"store_path": "store_path"}, started_if="serve"),
)
"""In data-flow order: the order the main job starts them in (the server once the store is filled)."""

NODES: dict[str, SuiteNode] = {node.name: node for node in SUITE}

GOAL_CLIENT = ("heeltoe_bringup", "heeltoe_optimise")
"""(package, executable) of the client the launch file starts with ``speeds_kmh`` set; it is
given ``--speeds-kmh <speeds_kmh> --split <split>``."""


def wired_parameters(values: Mapping[str, str]) -> dict[str, dict[str, str]]:
    """{node name: {parameter: value}} for suite setting ``values`` (defaults where not given)."""
    settings = {setting.name: setting.default for setting in SUITE_SETTINGS} | dict(values)
    return {node.name: {parameter: settings[setting] for parameter, setting in node.wiring.items()} for node in SUITE}
