"""ros2 launch deder_reasoner_node reasoner_node.launch.py [params_file:=...]: one reasoner_node with its shipped parameters.

A managed (lifecycle) node started with ``autostart:=false``: launch configures it once its process has
started and activates it on reaching ``inactive``; a failed configure (bad checkpoint) is logged and shuts
the launch down. The pattern of launch_ros@jazzy ``examples/lifecycle_pub_sub_launch.py`` (see
deder_planner_node's deder_stack.launch.py for the references).
"""

from pathlib import Path

import lifecycle_msgs.msg
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, RegisterEventHandler
from launch.event_handlers import OnProcessStart
from launch.events import Shutdown, matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState


def generate_launch_description() -> LaunchDescription:
    """The node, reading config/reasoner_node.yaml unless another params file is given, driven to active."""
    default = str(Path(get_package_share_directory("deder_reasoner_node")) / "config" / "reasoner_node.yaml")
    node = LifecycleNode(package="deder_reasoner_node", executable="reasoner_node", name="reasoner_node", namespace="",
                         output="screen", parameters=[LaunchConfiguration("params_file"), {"autostart": False}])

    def change(transition_id: int) -> EmitEvent:
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node), transition_id=transition_id))

    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default, description="ROS params file for reasoner_node"),
        RegisterEventHandler(OnProcessStart(
            target_action=node, on_start=[change(lifecycle_msgs.msg.Transition.TRANSITION_CONFIGURE)])),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=node, start_state="configuring", goal_state="inactive",
            entities=[change(lifecycle_msgs.msg.Transition.TRANSITION_ACTIVATE)])),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=node, start_state="configuring", goal_state="unconfigured",
            entities=[LogInfo(msg="reasoner_node failed to configure (its log says why); shutting down"),
                      EmitEvent(event=Shutdown(reason="reasoner_node failed to configure"))])),
        node,
    ])
