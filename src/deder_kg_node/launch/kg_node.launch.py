"""ros2 launch deder_kg_node kg_node.launch.py [params_file:=...]: one kg_node with its shipped parameters."""

from deder_ros_common.launch_files import node_launch_description
from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    """The node, reading config/kg_node.yaml unless another params file is given."""
    return node_launch_description("deder_kg_node", "kg_node", managed=False)
