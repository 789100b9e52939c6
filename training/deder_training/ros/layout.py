"""The three nodes' parameters for one trained policy, for ``deder up`` and the launch files: where kg_node,
reasoner_node and planner_node find their parts (the layouts themselves: deder_training.evaluation.policy_dir)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from deder_training.evaluation.policy_dir import resolve, write_kg_config


def node_overrides(path: Path | str, scratch: Path) -> dict[str, dict[str, Any]]:
    """Node parameters pointing kg_node, reasoner_node and planner_node at the parts under ``path``.

    A pipeline run has no kg_config.json, so one is written into ``scratch`` for kg_node to read.
    """
    parts = resolve(path)
    kg_dir = parts.kg_dir
    if kg_dir is None:
        kg_dir = scratch / "kg"
        write_kg_config(kg_dir, parts.kg_config)
    return {
        "kg_node": {"checkpoint": str(kg_dir)},
        "reasoner_node": {"checkpoint": str(parts.reasoner_dir)},
        "planner_node": {"checkpoint": str(parts.planner_dir)},
    }
