"""ros2 launch deder_planner_node planner_node.launch.py [params_file:=...]: one planner_node with its shipped parameters.

A managed (lifecycle) node started with ``autostart:=false``: launch configures it once its process has
started and activates it on reaching ``inactive``; a failed configure (bad checkpoint) is logged and shuts
the launch down (``deder_ros_common.launch_files``, which names the launch_ros references).
"""

from deder_ros_common.launch_files import node_launch_description
from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    """The node, reading config/planner_node.yaml unless another params file is given, driven to active."""
    return node_launch_description("deder_planner_node", "planner_node", managed=True)
