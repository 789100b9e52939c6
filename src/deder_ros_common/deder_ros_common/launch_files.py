"""What the DeDer launch files share: a node package's shipped params file, the launch_ros lifecycle pattern
that drives a managed node to active, and the one-node launch description of ``<node>.launch.py``.

A managed node (reasoner_node, planner_node) is started with ``autostart:=false``: launch asks it to
configure once its process has started and to activate once it reaches ``inactive``; a configure that
fails (a missing or corrupt checkpoint) is logged and shuts the launch down. The pattern is launch_ros's
own (Jazzy): ``launch_ros.actions.LifecycleNode``, a ``launch_ros.events.lifecycle.ChangeState`` event
emitted for it, and ``launch_ros.event_handlers.OnStateTransition`` to react to its transitions --
launch_ros@jazzy ``examples/lifecycle_pub_sub_launch.py``;
https://docs.ros.org/en/jazzy/p/launch_ros/launch_ros.events.lifecycle.html and
https://docs.ros.org/en/jazzy/p/launch_ros/launch_ros.actions.lifecycle_transition.html (which lists the
configure transition as configuring -> inactive, so a failed one is configuring -> unconfigured).

Imported by launch files only: ``launch`` and ``launch_ros`` come with a ROS install, not from PyPI.
"""

from __future__ import annotations

from pathlib import Path

import lifecycle_msgs.msg
from ament_index_python.packages import get_package_share_directory
from launch import Condition, LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, RegisterEventHandler
from launch.event_handlers import OnProcessStart
from launch.events import Shutdown, matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState


def shipped_params(package: str, node: str) -> str:
    """``<share>/<package>/config/<node>.yaml``, the params file a node package ships."""
    return str(Path(get_package_share_directory(package)) / "config" / f"{node}.yaml")


def lifecycle_handlers(node: LifecycleNode, executable: str, condition: Condition | None = None) -> list[RegisterEventHandler]:
    """Configure ``node`` once its process has started, activate it on reaching inactive, and shut the
    launch down when its configure fails (the node logs why, then stays unconfigured); each handler only
    when ``condition`` holds (None: always)."""

    def change(transition_id: int) -> EmitEvent:
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node), transition_id=transition_id))

    return [
        # On the process start, not at launch start: the ChangeState then waits for a process that exists.
        RegisterEventHandler(OnProcessStart(
            target_action=node, on_start=[change(lifecycle_msgs.msg.Transition.TRANSITION_CONFIGURE)]),
            condition=condition),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=node, start_state="configuring", goal_state="inactive",
            entities=[change(lifecycle_msgs.msg.Transition.TRANSITION_ACTIVATE)]), condition=condition),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=node, start_state="configuring", goal_state="unconfigured",
            entities=[LogInfo(msg=f"{executable} failed to configure (its log says why); shutting down"),
                      EmitEvent(event=Shutdown(reason=f"{executable} failed to configure"))]), condition=condition),
    ]


def node_launch_description(package: str, executable: str, managed: bool) -> LaunchDescription:
    """One node named ``executable``, reading its package's ``config/<executable>.yaml`` unless
    ``params_file:=`` names another; a managed node is driven to active (see the module docstring)."""
    default = shipped_params(package, executable)
    params = [LaunchConfiguration("params_file")]
    common = dict(package=package, executable=executable, name=executable, output="screen")
    if managed:
        node = LifecycleNode(namespace="", parameters=params + [{"autostart": False}], **common)
        handlers = lifecycle_handlers(node, executable)
    else:
        node = Node(parameters=params, **common)
        handlers = []
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default, description=f"ROS params file for {executable}"),
        *handlers,
        node,
    ])
