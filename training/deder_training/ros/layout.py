"""The three nodes' parameters for one trained policy, for ``deder up``: where kg_node, reasoner_node and
planner_node find their parts (deder_ros_common.serving_params.node_checkpoints, which the launch file uses
too) in the one DederPolicy layout (deder_training.evaluation.policy_dir)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from deder_ros_common.serving_params import node_checkpoints

from deder_training.evaluation.policy_dir import PolicyDir, resolve


def node_overrides(path: Path | str) -> tuple[PolicyDir, dict[str, dict[str, Any]]]:
    """The policy at ``path`` and the node parameters pointing kg_node, reasoner_node and planner_node at
    its parts (FileNotFoundError / ValueError: as ``resolve``)."""
    parts = resolve(path)
    return parts, {node: {"checkpoint": checkpoint} for node, checkpoint in node_checkpoints(parts.root).items()}
