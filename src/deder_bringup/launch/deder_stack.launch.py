"""ros2 launch deder_bringup deder_stack.launch.py checkpoint:=<DederPolicy dir> [respawn:=true]

The same graph ``deder up`` starts on a pip-only install: kg_node, reasoner_node and planner_node, each
with its package's config/<node>.yaml, the checkpoint directories filled in from one DederPolicy dir
(``deder_ros_common.serving_params.NODE_CHECKPOINTS``, as ``deder up`` does). Each node takes its serving
defaults from the policy's serving.json (how it was scored); launch logs the one line of what is served.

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

The lifecycle pattern is launch_ros's own (Jazzy), shared with the per-node launch files:
``deder_ros_common.launch_files.lifecycle_handlers``, whose docstring names the references.
"""

from deder_ros_common.launch_files import lifecycle_handlers, shipped_params
from deder_ros_common.serving_params import NODE_CHECKPOINTS, load_serving, serving_line
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.conditions import UnlessCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode, Node

NODES = tuple((f"deder_{name}", name, sub) for name, sub in NODE_CHECKPOINTS.items())  # (package, executable, sub-dir)
MANAGED = {"reasoner_node", "planner_node"}  # lifecycle nodes: configured, then activated, by launch

RESPAWN_DELAY_S = 2.0  # launch takes a float here, not a substitution


def _log_serving(context) -> list:
    """The one line of what the stack serves (the policy's serving.json; the nodes log their overrides)."""
    policy = LaunchConfiguration("checkpoint").perform(context)
    serving, source = load_serving(policy)
    return [LogInfo(msg=serving_line("deder_stack.launch.py", source, serving, {}))]


def generate_launch_description() -> LaunchDescription:
    """kg_node -> reasoner_node -> planner_node on one checkpoint, stopped together unless respawned."""
    ckpt = LaunchConfiguration("checkpoint")
    respawn = LaunchConfiguration("respawn")
    entities = [
        DeclareLaunchArgument("checkpoint", description="DederPolicy directory: the seed<N>/policy folder that `deder pipeline` writes"),
        DeclareLaunchArgument("respawn", default_value="false", choices=["true", "false"],
                              description="restart a node that dies instead of shutting the stack down"),
        OpaqueFunction(function=_log_serving),
    ]
    for package, executable, sub in NODES:
        params = [shipped_params(package, executable), {"checkpoint": ckpt if sub is None else PathJoinSubstitution([ckpt, sub])}]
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
