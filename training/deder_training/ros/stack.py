"""Single-process bring-up: the same KgNode, ReasonerNode and PlannerNode on one MultiThreadedExecutor,
so torch and the Python runtime are loaded once (the paper targets capacity-limited devices), and each
stage hands its payload to the next in this process without a trip through DDS
(``deder_ros_common.local_handoff``; every topic is still published for its other readers).

Usage: ``python -m deder_training.ros.stack --ros-args --params-file kg.yaml --params-file ...``.

ReasonerNode and PlannerNode are lifecycle nodes: with ``autostart`` true they come up active in the
constructor (a bad checkpoint exits 1); ``Bringup`` passes ``autostart: false`` and drives their
``/reasoner_node/change_state`` and ``/planner_node/change_state`` services, served by this process's
executor like any other callback (one checkpoint load at a time: ``deder_ros_common.lifecycle.CHECKPOINT_LOAD_LOCK``).
"""

from __future__ import annotations

import sys

from deder_kg_node.kg_node import KgNode
from deder_planner_node.planner_node import PlannerNode
from deder_reasoner_node.reasoner_node import ReasonerNode
from deder_ros_common.entry import exit_with, run_nodes
from deder_ros_common.local_handoff import HANDOFF


def main(args: list[str] | None = None) -> None:
    """Spin the three nodes in this process; exits non-zero when any of them cannot start."""
    # Each node's inference has its own callback group, so three threads let the stages overlap; each
    # stage hands its payload to the next directly (deder_ros_common.local_handoff) and still publishes it.
    HANDOFF.enable()
    code = run_nodes([KgNode, ReasonerNode, PlannerNode], args if args is not None else sys.argv, threads=4)
    exit_with(code)


if __name__ == "__main__":
    main()
