"""Start the whole heeltoe node suite: ``ros2 launch heeltoe_bringup heeltoe.launch.py``.

A thin declarative description of heeltoe_bringup.node_table (the table the main
job starts the suite from): one launch argument per suite setting, one node per
table entry with its package's defaults file and the settings wired to its
parameters.  Example:
``ros2 launch heeltoe_bringup heeltoe.launch.py store_path:=/data/patterns.sqlite3 split:=constrained``;
with ``speeds_kmh:="0.5 1 1.5"`` it also sends the optimisation goals of those speeds.
"""

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, LaunchConfigurationNotEquals
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from heeltoe_bringup.node_table import GOAL_CLIENT, SUITE, SUITE_SETTINGS
from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    arguments = [DeclareLaunchArgument(setting.name, default_value=setting.default, description=setting.description)
                 for setting in SUITE_SETTINGS]
    nodes = [
        Node(package=node.package, executable=node.executable, name=node.name, output="screen",
             parameters=[f"{get_package_share_directory(node.package)}/config/{node.parameters_file}",
                         {parameter: LaunchConfiguration(setting) for parameter, setting in node.wiring.items()}],
             condition=IfCondition(LaunchConfiguration(node.started_if)) if node.started_if else None)
        for node in SUITE]
    package, executable = GOAL_CLIENT
    goals = Node(package=package, executable=executable, output="screen",
                 arguments=["--speeds-kmh", LaunchConfiguration("speeds_kmh"), "--split", LaunchConfiguration("split")],
                 condition=LaunchConfigurationNotEquals("speeds_kmh", ""))
    return LaunchDescription([*arguments, *nodes, goals])
