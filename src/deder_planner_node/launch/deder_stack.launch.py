"""ros2 launch deder_planner_node deder_stack.launch.py checkpoint:=<DederPolicy dir> [respawn:=true]

The same graph ``deder up`` starts on a pip-only install: kg_node, reasoner_node and planner_node, each
with its package's config/<node>.yaml, the checkpoint directories filled in from one DederPolicy dir.

reasoner_node and planner_node are managed (lifecycle) nodes started with ``autostart:=false``: launch
asks each to configure once its process has started, and to activate once it reaches ``inactive``. A
configure that fails (a missing or corrupt checkpoint) is logged and shuts the launch down: the stack
would never serve.

As with ``deder up``, the stack lives or dies as one: when any node exits, launch shuts the other two
down (a planner without a reasoner would wait forever). With ``respawn:=true`` a node that dies is
started again 2 s later instead, and the others keep running; the managed nodes then run with
``autostart:=true`` (they configure and activate themselves, and a bad checkpoint exits 1 and is
respawned, like kg_node). Launch cannot re-drive a respawned node reliably: the dead process's
``change_state`` service stays in the ROS graph until its DDS lease expires, so launch_ros's
``wait_for_service`` passes at once, the request goes to the dead server, and launch_ros waits for its
answer without a timeout (seen with launch_ros 0.26, Jazzy: the respawned node stayed unconfigured).

The lifecycle pattern is launch_ros's own (Jazzy): ``launch_ros.actions.LifecycleNode``, a
``launch_ros.events.lifecycle.ChangeState`` event emitted for it, and ``launch_ros.event_handlers.
OnStateTransition`` to react to its transitions -- launch_ros@jazzy ``examples/lifecycle_pub_sub_launch.py``;
https://docs.ros.org/en/jazzy/p/launch_ros/launch_ros.events.lifecycle.html and
https://docs.ros.org/en/jazzy/p/launch_ros/launch_ros.actions.lifecycle_transition.html (which lists the
configure transition as configuring -> inactive, so a failed one is configuring -> unconfigured).
"""

from pathlib import Path

import lifecycle_msgs.msg
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, RegisterEventHandler
from launch.conditions import UnlessCondition
from launch.event_handlers import OnProcessExit, OnProcessStart
from launch.events import Shutdown, matches_action
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState

NODES = (  # (package, executable, checkpoint sub-directory or None for the policy directory itself)
    ("deder_kg_node", "kg_node", None),
    ("deder_reasoner_node", "reasoner_node", "reasoner"),
    ("deder_planner_node", "planner_node", "planner"),
)
MANAGED = {"reasoner_node", "planner_node"}  # lifecycle nodes: configured, then activated, by launch

RESPAWN_DELAY_S = 2.0  # launch takes a float here, not a substitution


def _config(package: str, node: str) -> str:
    return str(Path(get_package_share_directory(package)) / "config" / f"{node}.yaml")


def lifecycle_handlers(node: LifecycleNode, executable: str, condition: UnlessCondition) -> list:
    """Configure ``node`` once its process has started, activate it on reaching inactive, and shut the
    launch down when its configure fails (the node logs why, then stays unconfigured)."""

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


def generate_launch_description() -> LaunchDescription:
    """kg_node -> reasoner_node -> planner_node on one checkpoint, stopped together unless respawned."""
    ckpt = LaunchConfiguration("checkpoint")
    respawn = LaunchConfiguration("respawn")
    entities = [
        DeclareLaunchArgument("checkpoint", description="DederPolicy directory: the seed<N>/policy folder that `deder pipeline` writes"),
        DeclareLaunchArgument("respawn", default_value="false", choices=["true", "false"],
                              description="restart a node that dies instead of shutting the stack down"),
    ]
    for package, executable, sub in NODES:
        params = [_config(package, executable), {"checkpoint": ckpt if sub is None else PathJoinSubstitution([ckpt, sub])}]
        common = dict(package=package, executable=executable, name=executable, output="screen",
                      respawn=respawn, respawn_delay=RESPAWN_DELAY_S)
        if executable in MANAGED:  # launch drives the transitions unless respawn:=true (see above)
            node = LifecycleNode(namespace="", parameters=params + [{"autostart": respawn}], **common)
            entities += lifecycle_handlers(node, executable, UnlessCondition(respawn))
        else:
            node = Node(parameters=params, **common)
        entities.append(node)
        entities.append(RegisterEventHandler(
            OnProcessExit(target_action=node,
                          on_exit=[EmitEvent(event=Shutdown(reason=f"{executable} exited"))]),
            condition=UnlessCondition(respawn),
        ))
    return LaunchDescription(entities)
