"""ros2 launch deder_planner_node deder_stack.launch.py checkpoint:=<DederPolicy dir>: the three nodes.

The same graph ``deder up`` starts on a pip-only install: kg_node, reasoner_node and planner_node, each
with its package's config/<node>.yaml, the checkpoint directories filled in from one DederPolicy dir.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node


def _config(package: str, node: str) -> str:
    return str(Path(get_package_share_directory(package)) / "config" / f"{node}.yaml")


def generate_launch_description() -> LaunchDescription:
    """kg_node -> reasoner_node -> planner_node on one checkpoint."""
    ckpt = LaunchConfiguration("checkpoint")
    return LaunchDescription([
        DeclareLaunchArgument("checkpoint", description="DederPolicy directory: the seed<N>/policy folder that `deder pipeline` writes"),
        Node(package="deder_kg_node", executable="kg_node", name="kg_node", output="screen",
             parameters=[_config("deder_kg_node", "kg_node"), {"checkpoint": ckpt}]),
        Node(package="deder_reasoner_node", executable="reasoner_node", name="reasoner_node", output="screen",
             parameters=[_config("deder_reasoner_node", "reasoner_node"),
                         {"checkpoint": PathJoinSubstitution([ckpt, "reasoner"])}]),
        Node(package="deder_planner_node", executable="planner_node", name="planner_node", output="screen",
             parameters=[_config("deder_planner_node", "planner_node"),
                         {"checkpoint": PathJoinSubstitution([ckpt, "planner"])}]),
    ])
