"""ros2 launch deder_planner_node deder_stack.launch.py checkpoint:=<DederPolicy dir> [respawn:=true]

The same graph ``deder up`` starts on a pip-only install: kg_node, reasoner_node and planner_node, each
with its package's config/<node>.yaml, the checkpoint directories filled in from one DederPolicy dir.

As with ``deder up``, the stack lives or dies as one: when any node exits, launch shuts the other two
down (a planner without a reasoner would wait forever). With ``respawn:=true`` a node that dies is
started again 2 s later instead, and the others keep running.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import UnlessCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node

NODES = (  # (package, executable, checkpoint sub-directory or None for the policy directory itself)
    ("deder_kg_node", "kg_node", None),
    ("deder_reasoner_node", "reasoner_node", "reasoner"),
    ("deder_planner_node", "planner_node", "planner"),
)

RESPAWN_DELAY_S = 2.0  # launch takes a float here, not a substitution


def _config(package: str, node: str) -> str:
    return str(Path(get_package_share_directory(package)) / "config" / f"{node}.yaml")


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
        node = Node(package=package, executable=executable, name=executable, output="screen",
                    parameters=[_config(package, executable),
                                {"checkpoint": ckpt if sub is None else PathJoinSubstitution([ckpt, sub])}],
                    respawn=respawn, respawn_delay=RESPAWN_DELAY_S)
        entities.append(node)
        entities.append(RegisterEventHandler(
            OnProcessExit(target_action=node,
                          on_exit=[EmitEvent(event=Shutdown(reason=f"{executable} exited"))]),
            condition=UnlessCondition(respawn),
        ))
    return LaunchDescription(entities)
