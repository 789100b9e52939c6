"""ros2 launch deder_reasoner_node reasoner_node.launch.py [params_file:=...]: one reasoner_node with its shipped parameters."""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """The node, reading config/reasoner_node.yaml unless another params file is given."""
    default = str(Path(get_package_share_directory("deder_reasoner_node")) / "config" / "reasoner_node.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default, description="ROS params file for reasoner_node"),
        Node(package="deder_reasoner_node", executable="reasoner_node", name="reasoner_node", output="screen",
             parameters=[LaunchConfiguration("params_file")]),
    ])
