"""Where the stack's three parts come from on disk, for ``deder up``, ``deder bag`` and the tests.

Three layouts are accepted:
  * a DederPolicy directory: ``kg_config.json`` (KGConfig fields), ``reasoner/``, ``planner/``;
  * a ``deder pipeline`` output folder (``--out``): the DederPolicy it exported for its first training
    seed, ``seed<N>/policy``;
  * one seed of a ``deder pipeline`` run: ``reasoner/final``, ``planner/final``, and the KG config the
    reasoner stage was trained with (``reasoner/stage.json`` -> ``config.kg``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from deder_kg_node.graph import KG_CONFIG_FILE


@dataclass(frozen=True)
class StackCheckpoint:
    """The KG config and the Φ_R / Φ_P checkpoint directories of one trained policy."""

    kg_config: dict[str, Any]
    reasoner_dir: Path
    planner_dir: Path
    kg_dir: Path | None  # a directory holding kg_config.json, when the layout has one


def resolve(path: Path | str) -> StackCheckpoint:
    """Find the three parts under ``path``.

    Raises:
        FileNotFoundError: neither layout is there (the message lists what was looked for).
    """
    root = Path(path).resolve()
    exported = sorted((int(p.parent.name[4:]), p) for p in root.glob("seed*/policy")
                      if p.parent.name[4:].isdigit() and (p / KG_CONFIG_FILE).is_file())
    if exported and not (root / KG_CONFIG_FILE).is_file():
        root = exported[0][1]  # a pipeline output folder: its first seed's exported policy
    if (root / KG_CONFIG_FILE).is_file() and (root / "reasoner").is_dir():
        kg = json.loads((root / KG_CONFIG_FILE).read_text())
        return StackCheckpoint(kg, root / "reasoner", root / "planner", root)
    if (root / "reasoner" / "final").is_dir():
        kg: dict[str, Any] = {}
        stage = root / "reasoner" / "stage.json"
        if stage.is_file():
            kg = json.loads(stage.read_text()).get("config", {}).get("kg", {}) or {}
        return StackCheckpoint(kg, root / "reasoner" / "final", root / "planner" / "final", None)
    raise FileNotFoundError(
        f"{root}: not a DederPolicy directory ({KG_CONFIG_FILE} + reasoner/ + planner/), a pipeline output "
        "folder (seed<N>/policy) nor one seed of a pipeline run (reasoner/final + planner/final)"
    )


def node_overrides(path: Path | str, scratch: Path) -> dict[str, dict[str, Any]]:
    """Node parameters pointing kg_node, reasoner_node and planner_node at the parts under ``path``.

    A pipeline run has no kg_config.json, so one is written into ``scratch`` for kg_node to read.
    """
    ckpt = resolve(path)
    kg_dir = ckpt.kg_dir
    if kg_dir is None:
        kg_dir = scratch / "kg"
        kg_dir.mkdir(parents=True, exist_ok=True)
        (kg_dir / KG_CONFIG_FILE).write_text(json.dumps(ckpt.kg_config))
    return {
        "kg_node": {"checkpoint": str(kg_dir)},
        "reasoner_node": {"checkpoint": str(ckpt.reasoner_dir)},
        "planner_node": {"checkpoint": str(ckpt.planner_dir)},
    }


def load_policy(path: Path | str, constrained: bool = False) -> Any:
    """The in-process DederPolicy over the same parts the nodes load (the reference for graph tests)."""
    from deder_kg_node.graph import KGConfig
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.deder_policy import DederPolicy, deder_kg_factory

    ckpt = resolve(path)
    kg = dict(ckpt.kg_config)
    if "pinned" in kg:
        kg["pinned"] = tuple(kg["pinned"])
    return DederPolicy(ReasoningPolicy.from_pretrained(ckpt.reasoner_dir),
                       PlanningPolicy.from_pretrained(ckpt.planner_dir),
                       deder_kg_factory(KGConfig(**kg)), constrained=constrained)


def write_policy_dir(root: Path, reasoner: Any, planner: Any, kg_config: Any) -> Path:
    """Save a DederPolicy directory: both save_pretrained checkpoints and the KGConfig as JSON."""
    root.mkdir(parents=True, exist_ok=True)
    reasoner.save_pretrained(root / "reasoner")
    planner.save_pretrained(root / "planner")
    (root / KG_CONFIG_FILE).write_text(json.dumps(asdict(kg_config), indent=2, sort_keys=True))
    return root
